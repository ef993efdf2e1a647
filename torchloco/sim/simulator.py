"""The simulation core: N robots in one Newton model, stepped by MuJoCo Warp, read through torch views.

Knows nothing of RL: joint-position targets in, state out. The same code runs on ``cpu`` (the
default; Warp runs CPU kernels on one thread, so run one process per core) and on ``cuda:K``,
where the substeps are replayed as a captured CUDA graph.

:class:`Simulator` builds the model and steps it; its parts, one job each, are mixed in:
:mod:`~torchloco.sim.contacts` (contact sensors, dropped-contact count), :mod:`~torchloco.sim.resets`
(standing starts by ids or a device mask), :mod:`~torchloco.sim.domain` (gains, friction, masses).
"""

from __future__ import annotations

import logging
import time

import torch
import warp as wp

import newton
from torchloco.robots import get_robot
from torchloco.sim.config import SimConfig
from torchloco.sim.contacts import CAPACITY_OVERFLOW_BITS, SimContacts, count_overflow_kernel
from torchloco.sim.domain import SimDomain
from torchloco.sim.math import quat_rotate_inverse, quat_to_rpy
from torchloco.sim.randomization import nominal_domain
from torchloco.sim.resets import SimResets
from torchloco.sim.scene import build_scene, place_terrain_shapes
from torchloco.sim.terrain import (
    KIND_INDEX,
    PARK_Z,
    HeightMap,
    TerrainParams,
    box_layout,
    fractal_heightfield,
    sample_terrain,
)
from torchloco.sim.world_ids import as_ids, slice_or_index

log = logging.getLogger(__name__)
wp.config.quiet = True
if hasattr(wp.config, "log_level"):  # Warp 1.19 prints a line per loaded module otherwise
    wp.config.log_level = 30


@wp.kernel
def _pd_kernel(
    joint_q: wp.array(dtype=float),
    joint_qd: wp.array(dtype=float),
    target: wp.array2d(dtype=float),
    kp: wp.array2d(dtype=float),
    kd: wp.array2d(dtype=float),
    strength: wp.array2d(dtype=float),
    limit: wp.array(dtype=float),
    q_idx: wp.array(dtype=int),
    qd_idx: wp.array(dtype=int),
    coords_per_world: int,
    dofs_per_world: int,
    joint_f: wp.array(dtype=float),
    torque: wp.array2d(dtype=float),
):
    w, j = wp.tid()
    q = joint_q[w * coords_per_world + q_idx[j]]
    qd = joint_qd[w * dofs_per_world + qd_idx[j]]
    # A weaker motor scales the PD torque; no motor exceeds the joint's torque limit.
    tau = strength[w, j] * (kp[w, j] * (target[w, j] - q) - kd[w, j] * qd)
    tau = wp.clamp(tau, -limit[j], limit[j])
    joint_f[w * dofs_per_world + qd_idx[j]] = tau
    torque[w, j] = tau


class Simulator(SimContacts, SimResets, SimDomain):
    """N worlds of one robot on per-world terrain.

    Torch views (zero-copy where the layout allows; refreshed in place by :meth:`step`):
    ``base_pos``, ``base_quat`` (xyzw), ``base_lin_vel_w``, ``base_ang_vel_w``, ``joint_q``, ``joint_qd``,
    ``joint_torque``. Derived quantities are properties computed on access (``base_lin_vel_b``,
    ``rpy``, ``foot_pos``, ``foot_vel``, ``foot_contact``, ``foot_force``, ``body_contact``).
    """

    def __init__(self, cfg: SimConfig, terrain: TerrainParams | None = None):
        self.cfg = cfg
        self.spec = get_robot(cfg.robot)
        self.num_worlds = n = cfg.num_worlds
        self.device = torch.device(cfg.device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {cfg.device!r} requested but CUDA is not available; use device='cpu'")
        wp.init()
        self.wp_device = wp.get_device(str(cfg.device))
        self.generator = torch.Generator().manual_seed(cfg.seed)
        t0 = time.perf_counter()

        # Terrain: per-world parameters -> shapes; the heightfield data is shared by all worlds.
        self.terrain = terrain if terrain is not None else sample_terrain(cfg.terrain, n, self.generator)
        if len(self.terrain) != n:
            raise ValueError(f"terrain has {len(self.terrain)} worlds; expected num_worlds = {n}")
        self.hfield = fractal_heightfield(cfg.terrain, seed=cfg.seed) if cfg.terrain.needs_heightfield else None
        layout = box_layout(self.terrain, cfg.terrain)
        origin = self._hfield_origin(self.terrain) if self.hfield is not None else None
        self.scene = build_scene(cfg, self.spec, self.terrain, layout, self.hfield, origin)
        self.model = self.scene.model
        idx = self.scene.robot
        self.idx = idx
        self.num_joints = len(idx.q_idx)
        self.heights = HeightMap(cfg.terrain, self.hfield, self.device)
        self.heights.set_layout(layout, origin)
        self._start_above_terrain()

        self.solver = newton.solvers.SolverMuJoCo(
            self.model, njmax=cfg.njmax, nconmax=cfg.nconmax, iterations=cfg.solver_iterations
        )
        self.state = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)

        # Zero-copy torch views of Newton's arrays.
        self._q_all = wp.to_torch(self.state.joint_q).view(n, idx.coords_per_world)
        self._qd_all = wp.to_torch(self.state.joint_qd).view(n, idx.dofs_per_world)
        self._body_q = wp.to_torch(self.state.body_q).view(n, idx.bodies_per_world, 7)
        self._body_qd = wp.to_torch(self.state.body_qd).view(n, idx.bodies_per_world, 6)
        self._joint_f = wp.to_torch(self.control.joint_f)
        self.base_pos = self._q_all[:, 0:3]
        self.base_quat = self._q_all[:, 3:7]
        self.base_lin_vel_w = self._qd_all[:, 0:3]
        self.base_ang_vel_w = self._qd_all[:, 3:6]
        # Slices or device index tensors: reading a view then needs no host-to-device copy (graph capture).
        self._q_sel = slice_or_index(idx.q_idx, self.device)
        self._qd_sel = slice_or_index(idx.qd_idx, self.device)
        self._foot_sel = slice_or_index(idx.foot_bodies, self.device)
        self.default_joint_q = torch.tensor(self.spec.default_joint_q, device=self.device, dtype=torch.float32)
        self.torque_limits = torch.tensor(idx.torque_limits, device=self.device, dtype=torch.float32)
        # [2, J]: lower and upper position limit of each actuated joint [rad] (the URDF's)
        self.joint_limits = torch.tensor(idx.position_limits, device=self.device, dtype=torch.float32).T.contiguous()

        # Per-world PD inputs, written by the env and read by the PD kernel inside every substep.
        J = self.num_joints
        self.joint_targets = self.default_joint_q.repeat(n, 1).contiguous()
        self.joint_torque = torch.zeros(n, J, device=self.device)
        self.kp = torch.full((n, J), self.spec.kp, device=self.device)
        self.kd = torch.full((n, J), self.spec.kd, device=self.device)
        self.motor_strength = torch.ones(n, J, device=self.device)
        self.domain = nominal_domain(n, J, self.spec.kp, self.spec.kd)
        self._base_mass = self.model.body_mass.numpy().copy()  # unrandomised values, for payload and COM
        self._base_inertia = self.model.body_inertia.numpy().copy()
        self._base_com = self.model.body_com.numpy().copy()
        self._wp_pd_inputs = [
            self.state.joint_q,
            self.state.joint_qd,
            wp.from_torch(self.joint_targets),
            wp.from_torch(self.kp),
            wp.from_torch(self.kd),
            wp.from_torch(self.motor_strength),
            wp.array(idx.torque_limits, dtype=float, device=self.wp_device),
            wp.array(idx.q_idx, dtype=int, device=self.wp_device),
            wp.array(idx.qd_idx, dtype=int, device=self.wp_device),
            idx.coords_per_world,
            idx.dofs_per_world,
        ]
        self._wp_pd_outputs = [self.control.joint_f, wp.from_torch(self.joint_torque)]

        # Contacts: foot forces, and any touch of a body that is not a foot (a fall, for the env).
        self.contacts = None
        self._foot_sensor = self._body_sensor = self._observables = None
        self.contact_link_names: tuple[str, ...] = ()  # the non-foot links the body-contact sensor watches
        if cfg.contact_sensors:
            self._setup_contact_sensors()
        self._setup_overflow_count()

        self._world_mask = wp.zeros(n + 1, dtype=wp.bool, device=self.wp_device)
        self._articulation_mask = wp.zeros(n, dtype=wp.bool, device=self.wp_device)
        self._world_mask_t = wp.to_torch(self._world_mask)
        self._articulation_mask_t = wp.to_torch(self._articulation_mask)
        self._all_worlds = torch.arange(n, device=self.device)
        self._identity_quat = torch.tensor([0.0, 0.0, 0.0, 1.0], device=self.device)
        self._start_cache: tuple[int, torch.Tensor, torch.Tensor] | None = (
            None  # (terrain_version, start coords, columns)
        )
        self.camera = None
        if cfg.camera is not None:
            from torchloco.sim.camera import EgocentricCamera

            self.camera = EgocentricCamera(self, cfg.camera)
        self._graph = None
        # Bumped whenever terrain or friction/masses change, so users of cached copies can refresh.
        self.terrain_version = 0
        self.domain_version = 0
        self.time_steps = False
        """When true, :meth:`step` waits for the device and adds its wall time to ``step_seconds``."""
        self.step_seconds = 0.0
        self.setup_seconds = time.perf_counter() - t0
        log.info("built %d worlds in %.1f s on %s", n, self.setup_seconds, cfg.device)

    # ------------------------------------------------------------------------------------------
    # set-up helpers
    # ------------------------------------------------------------------------------------------
    def _hfield_origin(self, params: TerrainParams) -> torch.Tensor:
        rough = params.kind == KIND_INDEX["rough"]
        z = torch.where(rough, torch.zeros(len(params)), torch.full((len(params),), PARK_Z))
        return torch.cat([params.rough_offset, z[:, None]], dim=-1)

    def _start_above_terrain(self) -> None:
        """Lift each world's robot in the model's initial state to its start pose over its own terrain.
        The builder puts every robot at ``(0, 0, start_height)``, inside the flight of a down-stairs world
        (its top step is at the origin): the solver then sizes ``njmax``/``nconmax`` for the hundreds of
        contacts of that start (measured: 64 -> 2896 rows, 24 -> 740 contacts per world; 3-4x slower)."""
        n = self.num_worlds
        ids = torch.arange(n, device=self.device)
        z = self.height(ids, torch.zeros(n, 2, device=self.device)) + self.spec.start_height
        q0 = wp.to_torch(self.model.joint_q).view(n, self.idx.coords_per_world)
        q0[:, 2] = z.to(q0.dtype)

    # ------------------------------------------------------------------------------------------
    # stepping
    # ------------------------------------------------------------------------------------------
    @property
    def control_dt(self) -> float:
        return self.cfg.control_dt

    def _substeps(self) -> None:
        n, J = self.num_worlds, self.num_joints
        for s in range(self.cfg.substeps):
            wp.launch(
                _pd_kernel, dim=(n, J), inputs=self._wp_pd_inputs, outputs=self._wp_pd_outputs, device=self.wp_device
            )
            obs = self._observables if s == self.cfg.substeps - 1 else self._overflow_only
            self.solver.step(self.state, self.state, self.control, self.contacts, self.cfg.physics_dt, observables=obs)
            wp.launch(
                count_overflow_kernel,
                dim=n,
                inputs=[obs.overflow, CAPACITY_OVERFLOW_BITS],
                outputs=[self._overflow_bits, self._overflow_substeps],
                device=self.wp_device,
            )
        if self._foot_sensor is not None:
            self._foot_sensor.update(self.state, self.contacts, observables=self._observables)
            self._body_sensor.update(self.state, self.contacts, observables=self._observables)

    def _capture(self) -> None:
        """Record the substeps as a graph. Kernels must be loaded before a capture, so one step runs
        first and its effect is undone: the graph's first replay is then the first real step."""
        saved = [t.clone() for t in (self._q_all, self._qd_all, self.joint_torque, self._joint_f)]
        self._substeps()
        for t, v in zip((self._q_all, self._qd_all, self.joint_torque, self._joint_f), saved):
            t.copy_(v)
        self.solver.reset(self.state, flags=0)
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)
        self.clear_overflow()
        with wp.ScopedCapture(device=self.wp_device) as capture:
            self._substeps()
        self._graph = capture.graph

    def step(self, joint_targets: torch.Tensor | None = None) -> None:
        """Advance one control step (``substeps`` physics steps) tracking ``joint_targets`` [rad], ``[N, J]``."""
        if joint_targets is not None:
            if joint_targets.shape != self.joint_targets.shape:
                raise ValueError(
                    f"joint targets have shape {tuple(joint_targets.shape)}; expected {tuple(self.joint_targets.shape)}"
                )
            self.joint_targets.copy_(joint_targets)
        t0 = time.perf_counter() if self.time_steps else 0.0
        self._advance()
        if self.time_steps:
            if self.wp_device.is_cuda:
                wp.synchronize_device(self.wp_device)
            self.step_seconds += time.perf_counter() - t0

    def _advance(self) -> None:
        if self.cfg.use_cuda_graph and (self.wp_device.is_cuda or self.cfg.cpu_graph):
            if self._graph is None:
                self._capture()
            wp.capture_launch(self._graph)
        else:
            self._substeps()
        self.substeps_counted += self.cfg.substeps

    # ------------------------------------------------------------------------------------------
    # state views
    # ------------------------------------------------------------------------------------------
    @property
    def joint_q(self) -> torch.Tensor:
        return self._q_all[:, self._q_sel]

    @property
    def joint_qd(self) -> torch.Tensor:
        return self._qd_all[:, self._qd_sel]

    @property
    def rpy(self) -> torch.Tensor:
        return quat_to_rpy(self.base_quat)

    @property
    def base_lin_vel_b(self) -> torch.Tensor:
        return quat_rotate_inverse(self.base_quat, self.base_lin_vel_w)

    @property
    def base_ang_vel_b(self) -> torch.Tensor:
        return quat_rotate_inverse(self.base_quat, self.base_ang_vel_w)

    @property
    def foot_pos(self) -> torch.Tensor:
        """Foot centres in the world frame [m], ``[N, 4, 3]`` (FR, FL, RR, RL)."""
        return self._body_q[:, self._foot_sel, 0:3]

    @property
    def foot_vel(self) -> torch.Tensor:
        return self._body_qd[:, self._foot_sel, 0:3]

    def height(self, world_ids, xy: torch.Tensor) -> torch.Tensor:
        """Terrain height [m] at ``xy`` of the given worlds (see :class:`HeightMap`)."""
        return self.heights.height(world_ids, xy)

    @property
    def all_worlds(self) -> torch.Tensor:
        return torch.arange(self.num_worlds, device=self.device)

    def exploded(self) -> torch.Tensor:
        """Worlds whose state is non-finite or beyond physical bounds, ``[N]`` bool."""
        finite = torch.isfinite(self._q_all).all(-1) & torch.isfinite(self._qd_all).all(-1)
        lim = self.cfg.max_speed
        fast = (self.base_lin_vel_w.abs() > lim).any(-1) | (self.joint_qd.abs() > 5 * lim).any(-1)
        fell_through = self.base_pos[:, 2] < -1.0
        return ~finite | fast | fell_through

    # ------------------------------------------------------------------------------------------
    # terrain and randomisation after the model is built
    # ------------------------------------------------------------------------------------------
    def set_terrain(self, world_ids, params: TerrainParams) -> None:
        """Give some worlds new terrain (a curriculum step) without rebuilding the model.

        Boxes move and resize; the heightfield can only be raised (rough) or parked (other kinds).
        Reset those worlds afterwards so their robots start on the new ground.
        """
        ids = as_ids(world_ids, self.num_worlds)
        if len(params) != len(ids):
            raise ValueError(f"terrain for {len(params)} worlds given for {len(ids)} world ids")
        if params.kind.eq(KIND_INDEX["rough"]).any() and self.hfield is None:
            raise ValueError(
                "rough terrain requested, but the model was built without a heightfield: "
                "include 'rough' in terrain.mix at construction"
            )
        needs_boxes = ~params.kind.eq(KIND_INDEX["flat"]) & ~params.kind.eq(KIND_INDEX["rough"])
        if needs_boxes.any() and self.scene.box_shapes.shape[1] == 0:
            raise ValueError(
                "stairs/incline terrain requested, but the model was built without terrain boxes: "
                "include that kind in terrain.mix at construction"
            )
        self.terrain.assign(ids, params)
        layout = box_layout(params, self.cfg.terrain)
        origin = self._hfield_origin(params) if self.hfield is not None else None
        place_terrain_shapes(self.model, self.scene.box_shapes, layout, self.scene.hfield_shapes, origin, world_ids=ids)
        self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)
        self.heights.update_worlds(ids, layout, origin)
        self.terrain_version += 1
