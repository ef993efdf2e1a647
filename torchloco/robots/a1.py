"""Unitree A1: joint order, feet, standing pose, gains and limits (figures from ``a1.md``)."""

from __future__ import annotations

from torchloco.robots.base import RobotSpec

LEGS = ("FR", "FL", "RR", "RL")
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf"))
FOOT_LINKS = tuple(f"{leg}_foot" for leg in LEGS)
DEFAULT_JOINT_Q = (0.0, 0.8, -1.5) * 4  # [rad] hip, thigh, calf per leg
TORQUE_LIMITS = (20.0, 55.0, 55.0) * 4  # [N m] the URDF's effort limits (Unitree later quotes 33.5)

A1 = RobotSpec(
    name="a1",
    urdf="a1.urdf",
    joint_names=JOINT_NAMES,
    foot_links=FOOT_LINKS,
    trunk_link="trunk",
    default_joint_q=DEFAULT_JOINT_Q,
    kp=45.0,
    kd=0.6,
    armature=0.01,
    torque_limits=TORQUE_LIMITS,
    foot_radius=0.02,
    start_height=0.31,
    nominal_trunk_height=(0.24, 0.34),
    # The calf box (a1.md) runs down to the foot centre, so its lower end brushes the ground in a
    # normal gait; counting that as a fall ended 24 of 26 upright episodes of a trained policy.
    contact_bodies_allowed=tuple(f"{leg}_calf" for leg in LEGS),
)
