"""What the simulator and the env need to know about a legged robot, independent of its file format."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class RobotSpec:
    """A quadruped described by a URDF plus the conventions a locomotion policy needs.

    Any URDF can be used: give its joint and foot link names in the policy's order.
    """

    name: str
    urdf: str
    """Path to the URDF (absolute, or relative to ``torchloco/robots/assets``)."""
    joint_names: tuple[str, ...]
    """Actuated joints in the policy's order (12 for a quadruped)."""
    foot_links: tuple[str, ...]
    """Foot links in the order FR, FL, RR, RL (policy order of the legs)."""
    trunk_link: str
    default_joint_q: tuple[float, ...]
    """Standing pose [rad], one per joint in ``joint_names``."""
    kp: float = 45.0
    """PD stiffness [N m / rad] (the authors randomise 45 +- 5)."""
    kd: float = 0.6
    """PD damping [N m s / rad] (the authors randomise 0.6 +- 0.2)."""
    armature: float = 0.01
    """Reflected rotor inertia per joint [kg m^2]; URDF carries none."""
    torque_limits: tuple[float, ...] = ()
    """Per-joint torque limit [N m]; empty means: take the URDF's effort limits."""
    foot_radius: float = 0.02
    """Foot sphere radius [m] (contact detection and heights)."""
    start_height: float = 0.30
    """Trunk height above the terrain at reset [m]."""
    nominal_trunk_height: tuple[float, float] = (0.24, 0.34)
    """Range of trunk heights [m] in which the robot counts as standing."""
    contact_bodies_allowed: tuple[str, ...] = field(default=())
    """Links besides the feet allowed to touch the ground without counting as a fall (the A1 allows its calves)."""

    def urdf_path(self) -> Path:
        path = Path(self.urdf)
        if not path.is_absolute():
            path = Path(__file__).parent / "assets" / path
        if not path.is_file():
            raise FileNotFoundError(f"robot {self.name!r}: URDF not found at {path}")
        return path

    def __post_init__(self) -> None:
        if len(self.default_joint_q) != len(self.joint_names):
            raise ValueError(
                f"robot {self.name!r}: default_joint_q has {len(self.default_joint_q)} values, "
                f"expected one per joint ({len(self.joint_names)})"
            )
        if len(self.foot_links) != 4:
            raise ValueError(f"robot {self.name!r}: expected 4 foot links (FR, FL, RR, RL), got {self.foot_links}")
        if self.torque_limits and len(self.torque_limits) != len(self.joint_names):
            raise ValueError(
                f"robot {self.name!r}: torque_limits has {len(self.torque_limits)} values, expected {len(self.joint_names)}"
            )
        if self.kp <= 0 or self.kd < 0:
            raise ValueError(f"robot {self.name!r}: expected kp > 0 and kd >= 0, got kp={self.kp}, kd={self.kd}")
