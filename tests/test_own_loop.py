"""Runs the code written in docs/own_loop.md (extracted from the page): both blocks on the real
LocomotionEnv exactly as written, and the loop on the stand-in env long enough to see it learn."""

import math
import re
from pathlib import Path

import torch

from helpers.point_env import make_env

DOC = Path(__file__).resolve().parents[1] / "docs" / "own_loop.md"


def doc_blocks():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 2, (
        f"expected two python blocks in {DOC} (the loop, then its run on the real env), found {len(blocks)}"
    )
    return blocks


def load_loop():
    namespace: dict = {}
    exec(compile(doc_blocks()[0], str(DOC), "exec"), namespace)
    return namespace["train_own_loop"]


def test_own_loop_runs_on_the_real_env(capsys):
    loop, run = doc_blocks()
    assert "from torchloco.envs import EnvConfig, make_env" in run
    torch.manual_seed(0)
    namespace: dict = {}
    exec(compile(loop + "\n" + run, str(DOC), "exec"), namespace)
    history = namespace["history"]
    assert len(history) == 2
    for it in history:
        assert set(it) == {"reward", "loss_objective", "loss_critic"}
        assert all(math.isfinite(v) for v in it.values()), it
    assert namespace["env"].is_closed
    assert "loss_objective" in capsys.readouterr().out


def test_own_loop_learns_on_the_stand_in_env():
    train_own_loop = load_loop()
    torch.manual_seed(0)
    env = make_env({"num_envs": 32, "max_steps": 20, "frames_per_level": 10**9, "start_level": 3}, seed=0)
    small = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [64, 64], "critic_hidden": [64, 64]}
    history = train_own_loop(env, iterations=25, steps_per_env=20, lr=3e-3, model_cfg=small)
    rewards = [h["reward"] for h in history]
    assert len(rewards) == 25
    assert all(math.isfinite(h["loss_objective"]) and math.isfinite(h["loss_critic"]) for h in history)
    first, last = sum(rewards[:3]) / 3, sum(rewards[-5:]) / 5
    assert last > first + 0.02, f"reward per step did not improve: {first:.3f} -> {last:.3f}"
