"""Robot descriptions. ``get_robot(name_or_cfg)`` returns a :class:`RobotSpec`."""

from __future__ import annotations

from typing import Any, Mapping

from torchloco.robots.a1 import A1
from torchloco.robots.base import RobotSpec

ROBOTS: dict[str, RobotSpec] = {"a1": A1}


def get_robot(cfg: str | Mapping[str, Any] | RobotSpec) -> RobotSpec:
    """Build a robot from a registered name, a spec, or a mapping of :class:`RobotSpec` fields.

    A mapping with ``base: a1`` starts from the registered robot and overrides the given fields,
    e.g. a different URDF with the same joint names.
    """
    if isinstance(cfg, RobotSpec):
        return cfg
    if isinstance(cfg, str):
        if cfg not in ROBOTS:
            raise ValueError(
                f"unknown robot {cfg!r}; expected one of {sorted(ROBOTS)} or a mapping of RobotSpec fields"
            )
        return ROBOTS[cfg]
    fields = dict(cfg)
    base = fields.pop("base", None)
    tuples = (
        "joint_names",
        "foot_links",
        "default_joint_q",
        "torque_limits",
        "nominal_trunk_height",
        "contact_bodies_allowed",
    )
    for key in tuples:
        if key in fields and fields[key] is not None:
            fields[key] = tuple(fields[key])
    if base is not None:
        from dataclasses import replace

        return replace(get_robot(base), **fields)
    return RobotSpec(**fields)


__all__ = ["A1", "ROBOTS", "RobotSpec", "get_robot"]
