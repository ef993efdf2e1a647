"""TorchRL environments: :class:`LocomotionEnv` and :func:`make_env`."""

from torchloco.envs.config import CommandConfig, CurriculumConfig, EnvConfig, TerminationConfig
from torchloco.envs.make import (
    curriculum_state,
    curriculum_update,
    load_curriculum_state,
    make_env,
    physics_overflow,
    set_reward_scales,
)


def __getattr__(name):
    if name == "LocomotionEnv":
        from torchloco.envs.locomotion import LocomotionEnv

        return LocomotionEnv
    raise AttributeError(name)


__all__ = [
    "CommandConfig",
    "CurriculumConfig",
    "EnvConfig",
    "LocomotionEnv",
    "TerminationConfig",
    "curriculum_state",
    "curriculum_update",
    "load_curriculum_state",
    "make_env",
    "physics_overflow",
    "set_reward_scales",
]
