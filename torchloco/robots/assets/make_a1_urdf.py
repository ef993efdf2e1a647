"""Write ``a1.urdf`` from the published Unitree A1 figures (see ``shared/reference/a1.md``).

Primitive collision shapes only (box trunk, cylinder hips and shoulders, box thighs and calves,
sphere feet), no meshes, so the description loads anywhere without assets. Run it to regenerate:

    python torchloco/robots/assets/make_a1_urdf.py
"""

from __future__ import annotations

from pathlib import Path

LEGS = {  # name: (hip origin from trunk [m], side sign: -1 right, +1 left, front/rear sign)
    "FR": ((0.183, -0.047, 0.0), -1, 1),
    "FL": ((0.183, 0.047, 0.0), 1, 1),
    "RR": ((-0.183, -0.047, 0.0), -1, -1),
    "RL": ((-0.183, 0.047, 0.0), 1, -1),
}
HIP_LIMIT = 0.802851455917  # [rad]
THIGH_LIMITS = (-1.0471975512, 4.18879020479)  # [rad]
CALF_LIMITS = (-2.69653369433, -0.916297857297)  # [rad]
EFFORT = {"hip": 20.0, "thigh": 55.0, "calf": 55.0}  # [N m]
VELOCITY = {"hip": 52.4, "thigh": 28.6, "calf": 28.6}  # [rad/s]


def _inertial(mass, com, inertia):
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (
        f'    <inertial>\n      <origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass}"/>\n'
        f'      <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>\n'
        f"    </inertial>\n"
    )


def _collision(geometry, xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return (
        f'    <collision>\n      <origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>\n'
        f"      <geometry>{geometry}</geometry>\n    </collision>\n"
    )


def _link(name, inertial, collisions=""):
    return f'  <link name="{name}">\n{inertial}{collisions}  </link>\n'


def _joint(name, kind, parent, child, xyz, axis=None, limits=None, effort=None, velocity=None):
    out = f'  <joint name="{name}" type="{kind}">\n    <origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="0 0 0"/>\n'
    out += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    if axis is not None:
        out += f'    <axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>\n'
        out += f'    <dynamics damping="0" friction="0"/>\n'
        out += f'    <limit lower="{limits[0]}" upper="{limits[1]}" effort="{effort}" velocity="{velocity}"/>\n'
    return out + "  </joint>\n"


def a1_urdf() -> str:
    half_pi = 1.5707963267948966
    parts = ['<?xml version="1.0"?>\n<robot name="a1">\n']
    parts.append(
        _link(
            "trunk",
            _inertial(4.713, (0.012731, 0.002186, 0.000515),
                      (0.01683993, 8.3902e-05, 0.000597679, 0.056579028, 2.5134e-05, 0.064713601)),
            _collision('<box size="0.267 0.194 0.114"/>'),
        )
    )
    for leg, (origin, side, front) in LEGS.items():
        # Hip inertia: signs of the products of inertia and COM follow the mirror symmetry.
        ixy = 9.409e-06 * (-side) * front
        ixz = -3.42e-07 * front
        iyz = 4.66e-07 * (-side)
        parts.append(
            _link(
                f"{leg}_hip",
                _inertial(0.696, (-0.003311 * front, 0.000635 * side, 3.1e-05),
                          (0.000469246, ixy, ixz, 0.00080749, iyz, 0.000552929)),
                _collision('<cylinder radius="0.046" length="0.04"/>', rpy=(half_pi, 0, 0))
                + _collision('<cylinder radius="0.041" length="0.032"/>', xyz=(0, 0.081 * side, 0), rpy=(half_pi, 0, 0)),
            )
        )
        parts.append(_joint(f"{leg}_hip_joint", "revolute", "trunk", f"{leg}_hip", origin, (1, 0, 0),
                            (-HIP_LIMIT, HIP_LIMIT), EFFORT["hip"], VELOCITY["hip"]))
        parts.append(
            _link(
                f"{leg}_thigh",
                _inertial(1.013, (-0.003237, -0.022327 * side, -0.027326),
                          (0.005529065, 4.825e-06 * side, 0.000343869, 0.005139339, 2.2448e-05 * side, 0.001367788)),
                _collision('<box size="0.2 0.0245 0.034"/>', xyz=(0, 0, -0.1), rpy=(0, half_pi, 0)),
            )
        )
        parts.append(_joint(f"{leg}_thigh_joint", "revolute", f"{leg}_hip", f"{leg}_thigh", (0, 0.08505 * side, 0),
                            (0, 1, 0), THIGH_LIMITS, EFFORT["thigh"], VELOCITY["thigh"]))
        parts.append(
            _link(
                f"{leg}_calf",
                _inertial(0.166, (0.006435, 0.0, -0.107388),
                          (0.002997972, 0.0, -0.000141163, 0.003014022, 0.0, 3.2426e-05)),
                _collision('<box size="0.2 0.016 0.016"/>', xyz=(0, 0, -0.1), rpy=(0, half_pi, 0)),
            )
        )
        parts.append(_joint(f"{leg}_calf_joint", "revolute", f"{leg}_thigh", f"{leg}_calf", (0, 0, -0.2),
                            (0, 1, 0), CALF_LIMITS, EFFORT["calf"], VELOCITY["calf"]))
        parts.append(
            _link(f"{leg}_foot", _inertial(0.06, (0, 0, 0), (9.6e-06, 0, 0, 9.6e-06, 0, 9.6e-06)),
                  _collision('<sphere radius="0.02"/>'))
        )
        parts.append(_joint(f"{leg}_foot_fixed", "fixed", f"{leg}_calf", f"{leg}_foot", (0, 0, -0.2)))
    parts.append("</robot>\n")
    return "".join(parts)


if __name__ == "__main__":
    out = Path(__file__).with_name("a1.urdf")
    out.write_text(a1_urdf())
    print(f"wrote {out}")
