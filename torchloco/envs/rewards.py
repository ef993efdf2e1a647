"""Reward terms as a registry: ``name -> function(ctx) -> [N]``, scaled from config.

Each term returns its *unscaled* value; the preset gives the scale, which config can override
(0 disables a term). The env logs every scaled term per step under ``("log", "reward_terms", name)``
so a user sees what drives learning. Presets follow ``cms_method.md``: ``released`` (the authors'
code, the default) and ``paper``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import torch


@dataclass
class RewardContext:
    """What reward terms may read, all ``[N, ...]`` tensors on the env's device."""

    command: torch.Tensor  # [N, 4] (vx, vy, wz, -)
    lin_vel: torch.Tensor  # [N, 3] body frame [m/s]
    ang_vel: torch.Tensor  # [N, 3] body frame [rad/s]
    joint_q: torch.Tensor  # [N, J]
    prev_joint_q: torch.Tensor  # [N, J]
    joint_qd: torch.Tensor  # [N, J]
    default_joint_q: torch.Tensor  # [J]
    torque: torch.Tensor  # [N, J]
    foot_vel: torch.Tensor  # [N, 4, 3] world frame
    foot_contact: torch.Tensor  # [N, 4] bool
    on_stairs: torch.Tensor  # [N] bool (stairs or incline)
    downstairs: torch.Tensor  # [N] bool
    roll_pitch: torch.Tensor  # [N, 2] trunk roll and pitch [rad]
    trunk_height: torch.Tensor  # [N] trunk above the terrain under it [m]
    # Joints 0, 3, 6, 9; a slice, so that no index tensor is copied to the GPU.
    hip_ids: slice = field(default_factory=lambda: slice(0, None, 3))


RewardFn = Callable[[RewardContext], torch.Tensor]
REWARD_TERMS: dict[str, RewardFn] = {}


def reward_term(name: str):
    """Register a reward term under ``name``."""

    def wrap(fn: RewardFn) -> RewardFn:
        if name in REWARD_TERMS:
            raise ValueError(f"reward term {name!r} registered twice")
        REWARD_TERMS[name] = fn
        return fn

    return wrap


@reward_term("forward")
def forward(ctx: RewardContext) -> torch.Tensor:
    """min(vx_cmd, vx): no gain from running faster than asked [m/s]."""
    return torch.minimum(ctx.command[:, 0], ctx.lin_vel[:, 0])


@reward_term("forward_overshoot")
def forward_overshoot(ctx: RewardContext) -> torch.Tensor:
    """max(0, vx - vx_cmd) [m/s] (ours, off in both presets; scale negative). At -1x the forward
    scale it turns min(vx_cmd, vx) into vx_cmd - |vx_cmd - vx|, which also pays for not overshooting."""
    return (ctx.lin_vel[:, 0] - ctx.command[:, 0]).clamp(min=0.0)


@reward_term("lateral")
def lateral(ctx: RewardContext) -> torch.Tensor:
    """|vy| [m/s] (scale negative)."""
    return ctx.lin_vel[:, 1].abs()


@reward_term("angular_error")
def angular_error(ctx: RewardContext) -> torch.Tensor:
    """|wz_cmd - wz| [rad/s] (paper; scale negative)."""
    return (ctx.command[:, 2] - ctx.ang_vel[:, 2]).abs()


@reward_term("angular_tracking")
def angular_tracking(ctx: RewardContext) -> torch.Tensor:
    """|wz_cmd| - |wz_cmd - wz| [rad/s] (released)."""
    wz_cmd = ctx.command[:, 2]
    return wz_cmd.abs() - (wz_cmd - ctx.ang_vel[:, 2]).abs()


@reward_term("work")
def work(ctx: RewardContext) -> torch.Tensor:
    """|tau . (q_t - q_{t-1})| [J] (paper; scale negative)."""
    return (ctx.torque * (ctx.joint_q - ctx.prev_joint_q)).sum(-1).abs()


@reward_term("power")
def power(ctx: RewardContext) -> torch.Tensor:
    """sum |qd * tau| [W] (released; scale negative)."""
    return (ctx.joint_qd * ctx.torque).abs().sum(-1)


@reward_term("foot_slip")
def foot_slip(ctx: RewardContext) -> torch.Tensor:
    """|diag(contact) v_foot| (paper; scale negative) [m/s]."""
    v = ctx.foot_vel[..., :2] * ctx.foot_contact[..., None]
    return v.norm(dim=-1).sum(-1)


@reward_term("foot_slip_sq")
def foot_slip_sq(ctx: RewardContext) -> torch.Tensor:
    """sum contact |v_foot|^2, x4 downstairs (released; scale negative) [m^2/s^2]."""
    v2 = (ctx.foot_vel[..., :2] ** 2).sum(-1) * ctx.foot_contact
    return v2.sum(-1) * torch.where(ctx.downstairs, 4.0, 1.0)


@reward_term("hip")
def hip(ctx: RewardContext) -> torch.Tensor:
    """sum (q_hip - q_hip_default)^2 [rad^2] (released; scale negative)."""
    ids = ctx.hip_ids
    return ((ctx.joint_q[:, ids] - ctx.default_joint_q[ids]) ** 2).sum(-1)


@reward_term("joint_speed")
def joint_speed(ctx: RewardContext) -> torch.Tensor:
    """sum qd^2 [rad^2/s^2] (released; scale negative)."""
    return (ctx.joint_qd**2).sum(-1)


@reward_term("flat_tilt")
def flat_tilt(ctx: RewardContext) -> torch.Tensor:
    """roll^2 + pitch^2 off stairs, 0 on stairs [rad^2] (not released; scale negative).

    Off stairs an episode ends at |pitch| > 0.2 rad; a gait that rocks near that bound (thighs and
    calves at 0.8 rad per unit action) gets a dense signal before the rule cuts the episode."""
    return torch.where(ctx.on_stairs, 0.0, (ctx.roll_pitch**2).sum(-1))


# The flat-ground height rule ends an episode below 0.24 m; a trunk that stays above 0.27 m has
# 3 cm of margin (a stairs policy trained with 20% flat ground walked flat ground at 0.293 m on
# average and at its lowest 0.25-0.26 m, with randomised dynamics).
FLAT_TRUNK_TARGET = 0.27  # [m]


@reward_term("flat_low_trunk")
def flat_low_trunk(ctx: RewardContext) -> torch.Tensor:
    """max(0, 0.27 m - trunk height) off stairs, 0 on stairs [m] (not released; scale negative).

    With 10% flat ground a stairs policy's trunk sags on flat ground into the 0.24 m height rule,
    most in robots with weak motors; this gives the gait a gradient before the rule cuts the
    episode. On stairs the height rule is 0.10 m and a climbing trunk dips by design."""
    return torch.where(ctx.on_stairs, 0.0, (FLAT_TRUNK_TARGET - ctx.trunk_height).clamp(min=0.0))


@reward_term("survival")
def survival(ctx: RewardContext) -> torch.Tensor:
    """1 on flat ground, 2 on stairs and inclines (the scale is the flat value)."""
    return torch.where(ctx.on_stairs, 2.0, 1.0)


PRESETS: dict[str, dict[str, float]] = {
    "released": {
        "forward": 60.0,
        "lateral": -1.0,
        "angular_tracking": 35.0,
        "power": -0.05,
        "foot_slip_sq": -0.2,
        "hip": -0.03,
        "joint_speed": -0.0007,
        "survival": 9.0,
    },
    "paper": {
        "forward": 65.0,
        "lateral": -1.0,
        "angular_error": -40.0,
        "work": -0.05,
        "foot_slip": -0.2,
        "survival": 9.0,
    },
}


class RewardFunction:
    """Sum of registered terms with scales: ``preset`` overridden by ``overrides``, times ``total_scale``."""

    def __init__(self, preset: str = "released", overrides: dict[str, float] | None = None, total_scale: float = 0.01):
        if preset not in PRESETS:
            raise ValueError(f"unknown reward preset {preset!r}; expected one of {sorted(PRESETS)}")
        scales = dict(PRESETS[preset])
        for name, value in (overrides or {}).items():
            if name not in REWARD_TERMS:
                raise ValueError(f"unknown reward term {name!r}; registered terms are {sorted(REWARD_TERMS)}")
            scales[name] = float(value)
        self.scales = {k: v for k, v in scales.items() if v != 0.0}
        self.total_scale = float(total_scale)

    @property
    def names(self) -> list[str]:
        return list(self.scales)

    def set_scales(self, scales: dict[str, float]) -> None:
        """Change the scales of terms this function already computes (a reward schedule mid-run).

        The set of terms stays fixed, a term set to 0 included, because the env's spec logs each one;
        a term that is off from the start has to be given a scale when the function is built.
        Every entry is checked before any is applied.
        """
        new = {}
        for name, value in scales.items():
            if name not in self.scales:
                raise ValueError(f"reward term {name!r} is not computed here; its terms are {self.names}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"reward scale {name}={value!r} is not a number")
            new[name] = float(value)
        self.scales.update(new)

    def __call__(self, ctx: RewardContext) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Total reward ``[N]`` and each scaled term ``[N]`` (already multiplied by ``total_scale``)."""
        terms = {name: REWARD_TERMS[name](ctx) * (scale * self.total_scale) for name, scale in self.scales.items()}
        total = torch.stack(list(terms.values()), 0).sum(0) if terms else torch.zeros_like(ctx.command[:, 0])
        return total, terms
