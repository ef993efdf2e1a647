"""The env contract: what the PPO trainer calls on an environment module (``train.env_module``), the
check that an env's observations fit the networks, and how the curriculum states of several envs
(remote collectors) make one."""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from typing import Any, Callable

from torchloco import keys
from torchloco.modules import model_config


@dataclass
class EnvFns:
    """The env contract: what the trainer calls on the environment module."""

    make_env: Callable[..., Any]
    curriculum_update: Callable[[Any, int], None]
    curriculum_state: Callable[[Any], dict]
    load_curriculum_state: Callable[[Any, dict], None]
    physics_overflow: Callable[[Any], float] | None = None
    """Optional: share of robot-substeps since the last call in which the simulator dropped contacts."""
    set_reward_scales: Callable[[Any, dict], dict] | None = None
    """Optional (needed by ``train.reward_schedule``): set reward-term scales in every worker; returns the
    scales in force (``{}``: change none)."""
    env_state: Callable[[Any], dict | None] | None = None
    """Optional (an exact resume): the robots' state, a dict whose ``"seed"`` is the seed the env was
    built with; ``None`` where it would not restore exactly."""
    env_state_mismatch: Callable[..., str | None] | None = None
    """Optional, with ``env_state``: ``(env_cfg, state, device=, num_workers=)`` -> why ``make_env`` of
    these could not load ``state`` (``None``: it can, built with ``state["seed"]``)."""
    load_env_state: Callable[[Any, dict], None] | None = None
    """Optional, with ``env_state``: continue the env's robots from a state it returned."""

    @classmethod
    def from_module(cls, name: str) -> "EnvFns":
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as err:
            raise RuntimeError(f"cannot import the environment module {name!r} (train.env_module): {err}") from err
        required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        missing = [n for n in required if not hasattr(mod, n)]
        if missing:
            raise RuntimeError(f"environment module {name!r} lacks {missing} (the PPO trainer's env contract)")
        return cls(**{f.name: getattr(mod, f.name) for f in dataclasses.fields(cls) if hasattr(mod, f.name)})


def _obs_dims(c) -> dict:
    return {
        keys.PROPRIO: c.proprio_dim,
        keys.EXTRINSICS: c.extrinsics_dim,
        keys.TERRAIN_NOW: c.terrain_dim,
        keys.TERRAIN_AHEAD: c.terrain_dim,
        keys.COMMAND: 4,
        keys.BASE_LIN_VEL: 3,
    }


def check_env_against_models(env: Any, models: Any, model_cfg: Any) -> None:
    """Raise a ValueError naming the key if the env lacks an input the networks read, or its size differs."""
    c = model_config(model_cfg)
    spec = env.observation_spec
    present = set(spec.keys(include_nested=True, leaves_only=True))
    expected = _obs_dims(c)
    needed = [k for k in dict.fromkeys([*models.policy.in_keys, *models.value.in_keys]) if k in expected]
    for k in needed:
        if k not in present:
            raise ValueError(
                f"the env's observation spec has no {k!r}, which the networks read; it has {sorted(map(str, present))}"
            )
        d = spec[k].shape[-1]
        if d != expected[k]:
            raise ValueError(f"env observation {k!r} has size {d}, the model config expects {expected[k]}")
    a = env.action_spec.shape[-1]
    if a != c.action_dim:
        raise ValueError(f"env action size is {a}, model.action_dim is {c.action_dim}")


PER_WORLD_KEYS = ("world_levels", "world_kinds")
"""Curriculum-state entries with one value per world (concatenated over collectors)."""


def merge_curriculum_states(states: list[dict]) -> dict:
    """One curriculum state from every collector's: the global part must agree; per-world lists are
    concatenated in collector order."""
    first = dict(states[0] or {})
    for i, state in enumerate(states[1:], start=1):
        for key in sorted(set(state or {}) | set(first)):
            if key not in PER_WORLD_KEYS and (state or {}).get(key) != first.get(key):
                raise RuntimeError(
                    f"Ray collectors disagree on the curriculum's {key!r}: collector 0 has "
                    f"{first.get(key)!r}, collector {i} has {(state or {}).get(key)!r}; expected one "
                    "curriculum (every collector is told the same frame count)"
                )
    for key in PER_WORLD_KEYS:
        if key in first:
            first[key] = [v for state in states for v in state[key]]
    return first


def split_curriculum_state(state: dict, per_collector: int, num_collectors: int) -> list[dict]:
    """Each collector's part of a curriculum state: the global part, and its slice of the per-world lists."""
    total = per_collector * num_collectors
    for key in PER_WORLD_KEYS:
        if key in state and len(state[key]) != total:
            raise ValueError(
                f"curriculum state has {len(state[key])} {key} but this run has {total} worlds "
                f"({num_collectors} Ray collectors x {per_collector}); expected one per world "
                "(was the checkpoint trained with another env.num_envs?)"
            )
    return [
        {
            k: (list(v)[c * per_collector : (c + 1) * per_collector] if k in PER_WORLD_KEYS else v)
            for k, v in state.items()
        }
        for c in range(num_collectors)
    ]
