"""Evaluation: the ``eval`` stage (``run``: load a policy, count exactly N episodes, summarise) and the
parts it is made of: ``config`` (the ``eval:`` node and the env it sets up), ``policy`` and ``system``
(every kind of policy file as a TensorDict module), ``rollout`` (the episodes, one robot recorded),
``metrics`` and ``report`` (per-episode metrics and their summary), ``render`` (side / top views, video,
strip) and ``table1`` (the paper's Table I sweep)."""
