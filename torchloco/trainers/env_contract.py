"""The env contract: what the PPO trainer calls on an environment module (``train.env_module``), and the
check that an env's observations fit the networks."""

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
            raise ValueError(f"the env's observation spec has no {k!r}, which the networks read; it has {sorted(map(str, present))}")
        d = spec[k].shape[-1]
        if d != expected[k]:
            raise ValueError(f"env observation {k!r} has size {d}, the model config expects {expected[k]}")
    a = env.action_spec.shape[-1]
    if a != c.action_dim:
        raise ValueError(f"env action size is {a}, model.action_dim is {c.action_dim}")
