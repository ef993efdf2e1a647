"""Evaluation: metrics over rollouts (``metrics``), the ``eval`` stage (``run``: load a policy, count
exactly N episodes, summarise), and pictures of one robot (``render``: side / top views, video, strip)."""
