"""Evaluation: metrics over rollouts (``metrics``); the evaluate recipe drives the env."""
