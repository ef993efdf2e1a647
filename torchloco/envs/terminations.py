"""Termination rules as a registry: ``name -> function(ctx, cfg) -> [N] bool``, as :mod:`rewards` holds
the reward terms.

The env reports why a world terminated as a bitmask, one bit per rule in the order of
``keys.TERMINATION_CAUSES`` (``("log", "termination_cause")``, 0 while the robot stands), so every rule
named there must be registered. Thresholds come from :class:`~torchloco.envs.config.TerminationConfig`
(the released rules, per terrain family).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from torchloco import keys
from torchloco.envs.config import TerminationConfig


@dataclass
class TerminationContext:
    """What termination rules may read, all ``[N, ...]`` tensors on the env's device."""

    rpy: torch.Tensor  # [N, 3] trunk roll, pitch, yaw [rad]
    trunk_height: torch.Tensor  # [N] trunk above the terrain under it [m]
    on_stairs: torch.Tensor  # [N] bool (stairs or incline)
    exploded: torch.Tensor  # [N] bool: non-finite or too fast state
    body_contact: torch.Tensor | None  # [N] bool: a link that is not a foot touches something (None: no sensors)


TerminationFn = Callable[[TerminationContext, TerminationConfig], torch.Tensor]
TERMINATION_RULES: dict[str, TerminationFn] = {}


def termination_rule(name: str):
    """Register a termination rule under ``name`` (one of ``keys.TERMINATION_CAUSES``)."""

    def wrap(fn: TerminationFn) -> TerminationFn:
        if name in TERMINATION_RULES:
            raise ValueError(f"termination rule {name!r} registered twice")
        if name not in keys.TERMINATION_CAUSES:
            raise ValueError(
                f"termination rule {name!r} has no bit in keys.TERMINATION_CAUSES "
                f"{keys.TERMINATION_CAUSES}; add it there first"
            )
        TERMINATION_RULES[name] = fn
        return fn

    return wrap


@termination_rule("roll")
def roll(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """|roll| > ``max_roll``."""
    return ctx.rpy[:, 0].abs() > t.max_roll


@termination_rule("pitch")
def pitch(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """|pitch| above the terrain family's limit (stairs allow more)."""
    return ctx.rpy[:, 1].abs() > torch.where(ctx.on_stairs, t.max_pitch_stairs, t.max_pitch_flat)


@termination_rule("height")
def height(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """Trunk lower above the terrain than the family's limit."""
    return ctx.trunk_height < torch.where(ctx.on_stairs, t.min_height_stairs, t.min_height_flat)


@termination_rule("yaw")
def yaw(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """On stairs only: |yaw| > ``max_yaw_stairs`` (the robot turned away from the staircase)."""
    return ctx.on_stairs & (ctx.rpy[:, 2].abs() > t.max_yaw_stairs)


@termination_rule("body_contact")
def body_contact(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """A link that is not a foot touches something (needs contact sensors; off with ``body_contact=False``)."""
    if not t.body_contact or ctx.body_contact is None:
        return torch.zeros_like(ctx.exploded)
    return ctx.body_contact


@termination_rule("exploded")
def exploded(ctx: TerminationContext, t: TerminationConfig) -> torch.Tensor:
    """The simulation of this world went non-finite or too fast."""
    return ctx.exploded


class Terminations:
    """Every rule of ``keys.TERMINATION_CAUSES`` as one bitmask per world, 0 where none fired."""

    def __init__(self, cfg: TerminationConfig, device: torch.device):
        missing = [name for name in keys.TERMINATION_CAUSES if name not in TERMINATION_RULES]
        if missing:
            raise ValueError(f"termination causes {missing} have no registered rule")
        self.cfg = cfg
        self.rules = [TERMINATION_RULES[name] for name in keys.TERMINATION_CAUSES]
        self._shift = torch.arange(len(self.rules), device=device)

    def __call__(self, ctx: TerminationContext) -> torch.Tensor:
        """``[N]`` int64: bit ``i`` set where rule ``keys.TERMINATION_CAUSES[i]`` fired."""
        bits = torch.stack([rule(ctx, self.cfg) for rule in self.rules], -1).long() << self._shift
        return bits.sum(-1)
