"""Build one Newton model holding N worlds: a robot plus that world's terrain shapes each."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

import newton
from torchloco.robots.base import RobotSpec
from torchloco.sim.config import SimConfig
from torchloco.sim.terrain import BoxLayout, TerrainParams, num_boxes

RIGID_GAP = 0.01  # [m] Newton's 0.1 default turns every pair within 0.2 m into a contact


@dataclass
class RobotIndices:
    """Per-world index maps from names to Newton's coordinate / DOF / body layout."""

    coords_per_world: int
    dofs_per_world: int
    bodies_per_world: int
    shapes_per_robot: int
    q_idx: list[int]  # coordinate index (within a world) of each actuated joint, policy order
    qd_idx: list[int]  # DOF index (within a world)
    foot_bodies: list[int]  # body index (within a world), FR FL RR RL
    trunk_body: int
    foot_shapes: list[int]  # shape index (within the robot), any order
    torque_limits: list[float]
    body_names: list[str]
    position_limits: list[tuple[float, float]]  # [rad] (lower, upper) of each actuated joint, from the URDF


@dataclass
class Scene:
    model: newton.Model
    robot: RobotIndices
    box_shapes: torch.Tensor  # [N, K] global shape index of each world's boxes
    hfield_shapes: torch.Tensor | None  # [N] global shape index of each world's heightfield
    hfield: np.ndarray | None
    robot_shape_start: list[int]  # global index of each world's first robot shape


def _short(label: str) -> str:
    return label.rsplit("/", 1)[-1]


def build_robot(spec: RobotSpec) -> tuple[newton.ModelBuilder, RobotIndices]:
    """Import the URDF and resolve joint / foot names, with clear errors when they don't match."""
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.rigid_gap = RIGID_GAP
    builder.default_shape_cfg.mu = 1.0
    builder.add_urdf(
        str(spec.urdf_path()),
        xform=wp.transform((0.0, 0.0, spec.start_height), wp.quat_identity()),
        floating=True,
        enable_self_collisions=False,
        joint_damping_mode="passive",
    )
    joint_names = [_short(j) for j in builder.joint_label]
    missing = [j for j in spec.joint_names if j not in joint_names]
    if missing:
        available = [n for n, t in zip(joint_names, builder.joint_type) if int(t) == int(newton.JointType.REVOLUTE)]
        raise ValueError(
            f"robot {spec.name!r}: joint(s) {missing} not in {spec.urdf}; its revolute joints are {available}"
        )
    body_names = [_short(b) for b in builder.body_label]
    missing = [b for b in (*spec.foot_links, spec.trunk_link) if b not in body_names]
    if missing:
        raise ValueError(f"robot {spec.name!r}: link(s) {missing} not in {spec.urdf}; its links are {body_names}")
    q_idx, qd_idx, limits = [], [], []
    for k, name in enumerate(spec.joint_names):
        j = joint_names.index(name)
        q_idx.append(int(builder.joint_q_start[j]))
        qd_idx.append(int(builder.joint_qd_start[j]))
        urdf_limit = float(builder.joint_effort_limit[builder.joint_qd_start[j]])
        limits.append(float(spec.torque_limits[k]) if spec.torque_limits else urdf_limit)
        builder.joint_q[q_idx[-1]] = float(spec.default_joint_q[k])
    # Explicit PD (torchloco.sim.simulator) drives the joints through joint_f: no MuJoCo actuators.
    for d in range(len(builder.joint_target_ke)):
        builder.joint_target_ke[d] = 0.0
        builder.joint_target_kd[d] = 0.0
        builder.joint_armature[d] = spec.armature if d >= 6 else 0.0
    foot_bodies = [body_names.index(f) for f in spec.foot_links]
    foot_shapes = [s for s, b in enumerate(builder.shape_body) if b in foot_bodies]
    indices = RobotIndices(
        coords_per_world=len(builder.joint_q),
        dofs_per_world=len(builder.joint_qd),
        bodies_per_world=builder.body_count,
        shapes_per_robot=builder.shape_count,
        q_idx=q_idx,
        qd_idx=qd_idx,
        foot_bodies=foot_bodies,
        trunk_body=body_names.index(spec.trunk_link),
        foot_shapes=foot_shapes,
        torque_limits=limits,
        body_names=body_names,
        position_limits=[(float(builder.joint_limit_lower[d]), float(builder.joint_limit_upper[d])) for d in qd_idx],
    )
    return builder, indices


def box_xform(center: torch.Tensor, pitch: float) -> wp.transform:
    half = 0.5 * pitch
    return wp.transform(tuple(float(v) for v in center), (0.0, math.sin(half), 0.0, math.cos(half)))


def build_scene(
    cfg: SimConfig,
    spec: RobotSpec,
    params: TerrainParams,
    layout: BoxLayout,
    hfield: np.ndarray | None,
    hfield_origin: torch.Tensor | None,
) -> Scene:
    """N copies of one world (the robot, ``K`` terrain boxes, the shared heightfield), merged by
    ``ModelBuilder.replicate`` in one pass; then each world's boxes and heightfield are placed in the
    builder's shape lists before ``finalize``, so that what Newton derives from them (bounds, radii)
    is theirs. Built world by world instead (``add_builder`` and ``add_shape_box`` per world), the
    builder's Python takes most of the 44 s that 8192 stairs worlds take to build on one CPU core; the
    model is the same (``tests/sim/test_scene.py``)."""
    robot_builder, indices = build_robot(spec)
    terrain_cfg = newton.ModelBuilder.ShapeConfig(mu=cfg.terrain.friction)
    terrain_cfg.gap = RIGID_GAP
    k = num_boxes(cfg.terrain)
    n = cfg.num_worlds
    world = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(world)
    world.rigid_gap = RIGID_GAP
    world.add_builder(robot_builder)
    robot_shapes = world.shape_count
    for _ in range(k):  # placeholders: each world's own boxes are written into the lists below
        world.add_shape_box(-1, xform=wp.transform_identity(), hx=0.5, hy=0.5, hz=0.5, cfg=terrain_cfg)
    if hfield is not None:
        half = cfg.terrain.rough_size / 2
        hf = newton.Heightfield(
            data=hfield,
            nrow=hfield.shape[0],
            ncol=hfield.shape[1],
            hx=half,
            hy=half,
            min_z=0.0,
            max_z=float(max(hfield.max(), 1e-3)),
        )
        world.add_shape_heightfield(
            xform=wp.transform_identity(),
            heightfield=hf,
            cfg=terrain_cfg,
            # MuJoCo's tiny default base lets feet tunnel through thin heightfield prisms.
            custom_attributes={"mujoco:hfield_base": 0.5},
        )
    shapes_per_world = world.shape_count
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = RIGID_GAP
    scene.replicate(world, n)
    first = torch.arange(n, dtype=torch.long) * shapes_per_world  # each world's first shape
    box_shapes = first[:, None] + robot_shapes + torch.arange(k, dtype=torch.long)[None, :]
    hfield_shapes = first + robot_shapes + k if hfield is not None else None
    if k > 0:
        pose, half, radius = box_poses(layout)
        _assign(scene.shape_transform, box_shapes.flatten(), pose.tolist())
        _assign(scene.shape_scale, box_shapes.flatten(), [tuple(h) for h in half.tolist()])
        _assign(scene.shape_collision_radius, box_shapes.flatten(), radius.tolist())
    if hfield_shapes is not None:
        _assign(
            scene.shape_transform,
            hfield_shapes,
            [[*o, 0.0, 0.0, 0.0, 1.0] for o in hfield_origin.to(torch.float32).tolist()],
        )
    scene.add_ground_plane(cfg=terrain_cfg)
    model = scene.finalize(device=cfg.device)
    return Scene(
        model=model,
        robot=indices,
        box_shapes=box_shapes,
        hfield_shapes=hfield_shapes,
        hfield=hfield,
        robot_shape_start=first.tolist(),
    )


def box_poses(layout: BoxLayout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every box of ``layout`` as a pose ``[M, 7]`` (centre; pitch about y as a quaternion xyzw), half
    extents ``[M, 3]`` and collision radius ``[M]`` (Newton's for a box: the half-diagonal), float32,
    in the layout's world-major order: what both the scene build and ``place_terrain_shapes`` write."""
    half_angle = 0.5 * layout.pitch.flatten().to(torch.float32)
    zero = torch.zeros_like(half_angle)
    quat = torch.stack([zero, torch.sin(half_angle), zero, torch.cos(half_angle)], dim=-1)
    pose = torch.cat([layout.center.reshape(-1, 3).to(torch.float32), quat], dim=-1)
    half = layout.half.reshape(-1, 3).to(torch.float32)
    return pose, half, half.norm(dim=-1)


def _assign(values: list, index: torch.Tensor, items: list) -> None:
    for i, item in zip(index.tolist(), items):
        values[i] = item


def place_terrain_shapes(
    model: newton.Model,
    box_shapes: torch.Tensor,
    layout: BoxLayout,
    hfield_shapes: torch.Tensor | None,
    hfield_origin: torch.Tensor | None,
    world_ids: torch.Tensor,
) -> None:
    """Write the boxes and heightfield origins of some worlds (``layout`` and ``hfield_origin`` in the
    order of ``world_ids``) into a built model's shape arrays; the solver then needs
    ``notify_model_changed(SHAPE_PROPERTIES)`` (:meth:`Simulator.set_terrain`)."""
    xf = wp.to_torch(model.shape_transform)
    if box_shapes.shape[1] > 0:
        sc = wp.to_torch(model.shape_scale)
        radius = wp.to_torch(model.shape_collision_radius)
        shapes = box_shapes[world_ids].flatten().to(xf.device)
        pose, half, box_radius = box_poses(layout)
        xf[shapes] = pose.to(xf.device, xf.dtype)
        sc[shapes] = half.to(sc.device, sc.dtype)
        radius[shapes] = box_radius.to(radius.device, radius.dtype)
    if hfield_shapes is not None and hfield_origin is not None:
        xf[hfield_shapes[world_ids].to(xf.device), 0:3] = hfield_origin.to(xf.device, xf.dtype)
