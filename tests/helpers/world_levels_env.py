"""The point stand-in env with per-world curriculum state, as LocomotionEnv's performance mode has.
TEST FIXTURE ONLY (the Ray collection tests; nothing in ``torchloco/`` imports it).

Each world's level starts at ``100 * seed + i`` (so a gathered state shows which env built which
worlds) and every world climbs one level per ``curriculum_update``.
"""

from __future__ import annotations

from typing import Any

from helpers import point_env
from helpers.point_env import set_reward_scales  # noqa: F401  (part of the contract)


def make_env(cfg_env: Any = None, device: str = "cpu", num_workers: int = 1, seed: int = 0):
    env = point_env.make_env(cfg_env, device=device, num_workers=num_workers, seed=seed)
    env.world_levels = [100 * seed + i for i in range(env.num_envs)]
    return env


def curriculum_update(env, frames_collected: int) -> bool:
    point_env.curriculum_update(env, frames_collected)
    env.world_levels = [level + 1 for level in env.world_levels]
    return False


def curriculum_state(env) -> dict:
    return {**point_env.curriculum_state(env), "world_levels": list(env.world_levels)}


def load_curriculum_state(env, state: dict) -> None:
    if len(state["world_levels"]) != env.num_envs:
        raise ValueError(f"{len(state['world_levels'])} world levels for {env.num_envs} worlds")
    point_env.load_curriculum_state(env, state)
    env.world_levels = list(state["world_levels"])


def physics_overflow(env) -> float:
    return 0.0
