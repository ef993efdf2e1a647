"""Runs the loop written in docs/own_loop.md (extracted from the page) on the stand-in env."""

import re
from pathlib import Path

import torch

from helpers.point_env import make_env

DOC = Path(__file__).resolve().parents[1] / "docs" / "own_loop.md"


def load_loop():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1, f"expected one python block in {DOC}, found {len(blocks)}"
    namespace: dict = {}
    exec(compile(blocks[0], str(DOC), "exec"), namespace)
    return namespace["train_own_loop"]


def test_own_loop_runs_and_learns():
    train_own_loop = load_loop()
    torch.manual_seed(0)
    env = make_env({"num_envs": 32, "max_steps": 20, "frames_per_level": 10**9, "start_level": 3}, seed=0)
    small = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [64, 64], "critic_hidden": [64, 64]}
    rewards = train_own_loop(env, iterations=25, steps_per_env=20, lr=3e-3, model_cfg=small)
    assert len(rewards) == 25
    first, last = sum(rewards[:3]) / 3, sum(rewards[-5:]) / 5
    assert last > first + 0.02, f"reward per step did not improve: {first:.3f} -> {last:.3f}"
