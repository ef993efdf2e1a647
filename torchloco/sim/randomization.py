"""Domain randomisation as pure functions over per-world arrays (sampling is separate from applying).

Ranges follow the released CMS code (``cms_method.md``); ``RandomizationConfig.rma()`` gives RMA's.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

FRICTIONS_RELEASED = (0.5, 0.7, 0.9, 1.2, 1.5, 1.8)


@dataclass
class RandomizationConfig:
    enabled: bool = True
    friction_choices: tuple[float, ...] = FRICTIONS_RELEASED
    """Foot friction drawn from these values (empty: use ``friction_range``)."""
    friction_range: tuple[float, float] = (0.5, 1.8)
    payload: tuple[float, float] = (-0.5, 2.0)
    """Mass added to the trunk [kg] (the released RaiSim trunk is 6-8 kg in all; ours is 4.7 kg bare)."""
    com_x: tuple[float, float] = (-0.1, 0.1)  # [m]
    com_y: tuple[float, float] = (-0.05, 0.05)  # [m]
    motor_strength: tuple[float, float] = (0.9, 1.1)
    kp: tuple[float, float] = (40.0, 50.0)  # [N m / rad]
    kd: tuple[float, float] = (0.4, 0.8)  # [N m s / rad]

    def __post_init__(self) -> None:
        for name in ("friction_range", "payload", "com_x", "com_y", "motor_strength", "kp", "kd"):
            lo, hi = (float(v) for v in getattr(self, name))
            if lo > hi:
                raise ValueError(f"randomization.{name} = {(lo, hi)}; expected low <= high")
            setattr(self, name, (lo, hi))
        if any(f < 0 for f in self.friction_choices) or self.friction_range[0] < 0:
            raise ValueError(
                f"randomization friction must be >= 0, got {self.friction_choices} / {self.friction_range}"
            )
        if self.kp[0] <= 0 or self.kd[0] < 0 or self.motor_strength[0] <= 0:
            raise ValueError(
                f"randomization: expected kp > 0, kd >= 0, motor_strength > 0; got {self.kp}, {self.kd}, {self.motor_strength}"
            )

    @classmethod
    def rma(cls) -> "RandomizationConfig":
        return cls(friction_choices=(), friction_range=(0.05, 4.5), payload=(0.0, 6.0), kp=(50.0, 60.0), kd=(0.4, 0.8))


@dataclass
class DomainParams:
    """Per-world physical parameters. Shapes: ``[N]`` or ``[N, 3]`` / ``[N, J]``."""

    friction: torch.Tensor
    payload: torch.Tensor  # [kg]
    com_offset: torch.Tensor  # [N, 3] [m]
    motor_strength: torch.Tensor  # [N, J]
    kp: torch.Tensor  # [N, J]
    kd: torch.Tensor  # [N, J]

    def select(self, idx: torch.Tensor) -> "DomainParams":
        return DomainParams(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    def assign(self, idx: torch.Tensor, other: "DomainParams") -> None:
        for f in self.__dataclass_fields__:
            getattr(self, f)[idx] = getattr(other, f).to(getattr(self, f).dtype)


def nominal_domain(n: int, num_joints: int, kp: float, kd: float, friction: float = 1.0) -> DomainParams:
    """The unrandomised robot: nominal gains, no payload, full motor strength."""
    return DomainParams(
        friction=torch.full((n,), friction),
        payload=torch.zeros(n),
        com_offset=torch.zeros(n, 3),
        motor_strength=torch.ones(n, num_joints),
        kp=torch.full((n, num_joints), kp),
        kd=torch.full((n, num_joints), kd),
    )


def _uniform(lo_hi: tuple[float, float], shape, g: torch.Generator) -> torch.Tensor:
    lo, hi = lo_hi
    return lo + (hi - lo) * torch.rand(shape, generator=g)


def sample_domain(
    cfg: RandomizationConfig,
    n: int,
    num_joints: int,
    generator: torch.Generator,
    nominal_kp: float = 45.0,
    nominal_kd: float = 0.6,
) -> DomainParams:
    """Draw physical parameters for ``n`` worlds (nominal ones when ``cfg.enabled`` is false)."""
    if not cfg.enabled:
        return nominal_domain(n, num_joints, nominal_kp, nominal_kd)
    if cfg.friction_choices:
        choices = torch.tensor(cfg.friction_choices)
        friction = choices[torch.randint(len(choices), (n,), generator=generator)]
    else:
        friction = _uniform(cfg.friction_range, (n,), generator)
    com = torch.zeros(n, 3)
    com[:, 0] = _uniform(cfg.com_x, (n,), generator)
    com[:, 1] = _uniform(cfg.com_y, (n,), generator)
    # Gains are drawn per world (one motor model per robot), strength per joint.
    kp = _uniform(cfg.kp, (n, 1), generator).expand(n, num_joints).clone()
    kd = _uniform(cfg.kd, (n, 1), generator).expand(n, num_joints).clone()
    return DomainParams(
        friction=friction,
        payload=_uniform(cfg.payload, (n,), generator),
        com_offset=com,
        motor_strength=_uniform(cfg.motor_strength, (n, num_joints), generator),
        kp=kp,
        kd=kd,
    )
