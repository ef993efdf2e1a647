"""The simulation core: N robots in one Newton model, stepped by MuJoCo Warp, read through torch views.

Knows nothing of RL: joint-position targets in, state out. The same code runs on ``cpu`` (the
default; Warp runs CPU kernels on one thread, so run one process per core) and on ``cuda:K``,
where the substeps are replayed as a captured CUDA graph.
"""

from __future__ import annotations

import logging
import time

import torch
import warp as wp

import newton
from newton.sensors import SensorContact
from torchloco.robots import get_robot
from torchloco.sim.config import SimConfig
from torchloco.sim.math import quat_rotate_inverse, quat_to_rpy, yaw_to_quat
from torchloco.sim.randomization import DomainParams, nominal_domain
from torchloco.sim.scene import build_scene, place_terrain_shapes
from torchloco.sim.terrain import (KIND_INDEX, PARK_Z, HeightMap, TerrainParams, box_layout, fractal_heightfield,
                                   sample_terrain)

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


# Bits of the solver's per-world overflow mask that mean something was dropped (contacts or constraint
# rows): MuJoCo Warp's NEFC, NJMAX_NNZ, BROADPHASE, NARROWPHASE, CCD, HFIELD, NVMAX, EPA_HORIZON and
# Newton's CONTACT_PIPELINE, SOLVER_NCONMAX. The iteration-limit bits (ITERATIONS, LS_ITERATIONS) drop nothing.
CAPACITY_OVERFLOW_BITS = (1 << 0) | (1 << 1) | (1 << 2) | (1 << 3) | (1 << 4) | (1 << 5) | (1 << 7) | (1 << 8) \
    | (1 << 16) | (1 << 17)
OVERFLOW_BIT_NAMES = {0: "nefc", 1: "njmax_nnz", 2: "broadphase", 3: "narrowphase", 4: "ccd", 5: "hfield",
                      7: "nvmax", 8: "epa_horizon", 16: "contact_pipeline", 17: "nconmax"}


@wp.kernel
def _count_overflow_kernel(flags: wp.array(dtype=wp.int32), mask: int, bits: wp.array(dtype=wp.int32),
                           substeps: wp.array(dtype=wp.int32)):
    w = wp.tid()
    f = flags[w] & mask
    if f != 0:
        bits[w] = bits[w] | f
        substeps[w] = substeps[w] + 1


def overflow_names(bits: int) -> list[str]:
    """The capacities named by an overflow bitmask (:data:`OVERFLOW_BIT_NAMES`)."""
    return [name for b, name in OVERFLOW_BIT_NAMES.items() if bits & (1 << b)]


def _as_ids(ids, n: int) -> torch.Tensor:
    """World ids from an index tensor/list or a boolean mask, validated."""
    t = torch.as_tensor(ids)
    if t.dtype == torch.bool:
        if t.shape != (n,):
            raise ValueError(f"world mask has shape {tuple(t.shape)}; expected ({n},)")
        t = t.nonzero().flatten()
    t = t.to(torch.long).flatten().cpu()
    if t.numel() and (t.min() < 0 or t.max() >= n):
        raise ValueError(f"world ids {t.tolist()[:8]}... out of range; expected 0 <= id < {n}")
    return t


class Simulator:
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
            self.model, njmax=cfg.njmax, nconmax=cfg.nconmax, iterations=cfg.solver_iterations)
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
        self._q_sel = _slice_or_index(idx.q_idx, self.device)
        self._qd_sel = _slice_or_index(idx.qd_idx, self.device)
        self._foot_sel = _slice_or_index(idx.foot_bodies, self.device)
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
            self.state.joint_q, self.state.joint_qd, wp.from_torch(self.joint_targets), wp.from_torch(self.kp),
            wp.from_torch(self.kd), wp.from_torch(self.motor_strength),
            wp.array(idx.torque_limits, dtype=float, device=self.wp_device),
            wp.array(idx.q_idx, dtype=int, device=self.wp_device), wp.array(idx.qd_idx, dtype=int, device=self.wp_device),
            idx.coords_per_world, idx.dofs_per_world]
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
        self._start_cache: tuple[int, torch.Tensor, torch.Tensor] | None = None  # (terrain_version, start coords, columns)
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

    def _setup_overflow_count(self) -> None:
        """Count, per world, the physics substeps in which the solver dropped contacts or constraint rows
        (``njmax``/``nconmax`` too small), instead of MuJoCo Warp printing a line per world and substep."""
        kind = newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW
        self._overflow_only = self.solver.observables(kinds={kind})  # the other substeps: no contact export
        if self._observables is None:  # no contact sensors: the last substep needs no contact export either
            self._observables = self._overflow_only
        n = self.num_worlds
        self._overflow_bits = wp.zeros(n, dtype=wp.int32, device=self.wp_device)
        self._overflow_substeps = wp.zeros(n, dtype=wp.int32, device=self.wp_device)
        self.overflow_bits = wp.to_torch(self._overflow_bits)
        """Per world, the OR of the capacity-overflow bits since :meth:`clear_overflow` (``overflow_names``)."""
        self.overflow_substeps = wp.to_torch(self._overflow_substeps)
        """Per world, the physics substeps since :meth:`clear_overflow` in which something was dropped."""
        self.substeps_counted = 0
        """Physics substeps since :meth:`clear_overflow` (the same for every world)."""
        opt = getattr(getattr(self.solver, "mjw_model", None), "opt", None)
        if opt is not None and hasattr(opt, "warn_overflow"):
            opt.warn_overflow = 0  # counted here; the kernel printf would flood the logs

    def clear_overflow(self) -> None:
        """Restart the overflow count (:attr:`overflow_substeps`, :attr:`overflow_bits`)."""
        self.overflow_bits.zero_()
        self.overflow_substeps.zero_()
        self.substeps_counted = 0

    def overflow_share(self) -> float:
        """Share of world-substeps since :meth:`clear_overflow` in which the solver dropped something
        (one host sync). Above zero, raise ``njmax`` / ``nconmax`` (:class:`SimConfig`)."""
        if self.substeps_counted == 0:
            return 0.0
        return float(self.overflow_substeps.sum()) / (self.substeps_counted * self.num_worlds)

    def _setup_contact_sensors(self) -> None:
        n, idx = self.num_worlds, self.idx
        B = idx.bodies_per_world
        feet = [w * B + b for w in range(n) for b in idx.foot_bodies]
        unknown = [b for b in self.spec.contact_bodies_allowed if b not in idx.body_names]
        if unknown:
            raise ValueError(f"robot {self.spec.name!r}: contact_bodies_allowed names {unknown}, which are not links "
                             f"of its URDF; its links are {idx.body_names}")
        allowed = set(idx.foot_bodies) | {idx.body_names.index(b) for b in self.spec.contact_bodies_allowed}
        others_local = [b for b in range(B) if b not in allowed]
        others = [w * B + b for w in range(n) for b in others_local]
        self._foot_sensor = SensorContact(self.model, sensing_bodies=feet, request_contact_attributes=False)
        self._body_sensor = SensorContact(self.model, sensing_bodies=others, request_contact_attributes=False)
        self._num_other_bodies = len(others_local)
        self.contact_link_names = tuple(idx.body_names[b] for b in others_local)
        kinds = (self._foot_sensor.solver_observable_kinds | self._body_sensor.solver_observable_kinds
                 | {newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW})
        self.contacts = newton.Contacts(self.solver.get_max_contact_count(), 0, device=self.wp_device,
                                        requested_attributes=self.model.get_requested_contact_attributes())
        self._observables = self.solver.observables(contacts=self.contacts, kinds=kinds)
        self._foot_force = wp.to_torch(self._foot_sensor.total_force).view(n, 4, 3)
        self._body_force = wp.to_torch(self._body_sensor.total_force).view(n, len(others_local), 3)

    # ------------------------------------------------------------------------------------------
    # stepping
    # ------------------------------------------------------------------------------------------
    @property
    def control_dt(self) -> float:
        return self.cfg.control_dt

    def _substeps(self) -> None:
        n, J = self.num_worlds, self.num_joints
        for s in range(self.cfg.substeps):
            wp.launch(_pd_kernel, dim=(n, J), inputs=self._wp_pd_inputs, outputs=self._wp_pd_outputs,
                      device=self.wp_device)
            obs = self._observables if s == self.cfg.substeps - 1 else self._overflow_only
            self.solver.step(self.state, self.state, self.control, self.contacts, self.cfg.physics_dt,
                             observables=obs)
            wp.launch(_count_overflow_kernel, dim=n, inputs=[obs.overflow, CAPACITY_OVERFLOW_BITS],
                      outputs=[self._overflow_bits, self._overflow_substeps], device=self.wp_device)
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
                raise ValueError(f"joint targets have shape {tuple(joint_targets.shape)}; "
                                 f"expected {tuple(self.joint_targets.shape)}")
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

    @property
    def foot_force(self) -> torch.Tensor:
        """Total contact force on each foot [N], ``[N, 4, 3]``."""
        if self._foot_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self._foot_force

    @property
    def foot_contact(self) -> torch.Tensor:
        """Foot touching the ground, ``[N, 4]`` bool (force above 1 N)."""
        return self.foot_force.norm(dim=-1) > 1.0

    @property
    def body_contact(self) -> torch.Tensor:
        """Some link that is not a foot touches something, ``[N]`` bool."""
        if self._body_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self.body_contact_links.any(dim=-1)

    @property
    def body_contact_links(self) -> torch.Tensor:
        """Which non-foot links touch something, ``[N, L]`` bool, in the order of ``contact_link_names``."""
        if self._body_sensor is None:
            raise RuntimeError("contact sensors are disabled (SimConfig.contact_sensors = False)")
        return self._body_force.norm(dim=-1) > 1.0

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
    # resets
    # ------------------------------------------------------------------------------------------
    def start_pose(self, world_ids: torch.Tensor) -> torch.Tensor:
        """Trunk start position per world: above the terrain at the lane's origin [m], ``[M, 3]``."""
        ids = world_ids.to(self.device)
        xy = torch.zeros(len(ids), 2, device=self.device)
        z = self.height(ids, xy) + self.spec.start_height
        return torch.cat([xy, z[:, None]], dim=-1)

    def reset(self, world_ids, base_pos: torch.Tensor | None = None, yaw: torch.Tensor | None = None,
              joint_q: torch.Tensor | None = None) -> None:
        """Put the given worlds back to a standing start; all other worlds stay bit-identical.

        Defaults: trunk at :meth:`start_pose`, yaw 0, joints at the default pose, all velocities 0.
        """
        ids = _as_ids(world_ids, self.num_worlds).to(self.device)
        m = len(ids)
        if m == 0:
            return
        if base_pos is None and yaw is None and joint_q is None:
            mask = torch.zeros(self.num_worlds, dtype=torch.bool, device=self.device)
            self.reset_where(mask.index_fill_(0, ids, True))
            return
        base_pos = self.start_pose(ids) if base_pos is None else base_pos.to(self.device)
        yaw = torch.zeros(m, device=self.device) if yaw is None else yaw.to(self.device)
        joint_q = self.default_joint_q.expand(m, -1) if joint_q is None else joint_q.to(self.device)
        q = self._q_all[ids]
        q[:, 0:3] = base_pos
        q[:, 3:7] = yaw_to_quat(yaw)
        q[:, self._q_sel] = joint_q
        self._q_all[ids] = q
        self.joint_targets[ids] = joint_q
        self._world_mask_t.zero_()
        self._world_mask_t.index_fill_(0, ids, True)
        self._finish_reset()

    def reset_where(self, mask: torch.Tensor) -> None:
        """:meth:`reset` (default pose) of the worlds where ``mask`` (``[N]`` bool, on the device) is true.

        Needs no host synchronisation, so on a GPU a batch of robots can be reset without the host
        knowing which ones: the other worlds keep their state bit for bit.
        """
        if mask.shape != (self.num_worlds,) or mask.dtype != torch.bool:
            raise ValueError(f"reset mask has shape {tuple(mask.shape)} and dtype {mask.dtype}; "
                             f"expected ({self.num_worlds},) bool")
        mask = mask.to(self.device)
        m1 = mask[:, None]
        start_q, covered = self._start_coords()
        self._q_all.copy_(torch.where(m1 & covered, start_q, self._q_all))
        self.joint_targets.copy_(torch.where(m1, self.default_joint_q, self.joint_targets))
        self._world_mask_t[:-1].copy_(mask)
        self._world_mask_t[-1:].zero_()
        self._finish_reset()

    def _start_coords(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every world's standing-start coordinates ``[N, C]`` and which columns a reset sets ``[C]``
        (trunk pose and the robot's joints), rebuilt only when the terrain changes: a reset that
        runs every step on a GPU should cost one ``where``."""
        if self._start_cache is None or self._start_cache[0] != self.terrain_version:
            start = torch.zeros_like(self._q_all)
            start[:, 0:3] = self.start_pose(self._all_worlds)
            start[:, 3:7] = self._identity_quat
            start[:, self._q_sel] = self.default_joint_q
            covered = torch.zeros(self._q_all.shape[1], dtype=torch.bool, device=self.device)
            covered[0:7] = True
            covered[self._q_sel] = True
            self._start_cache = (self.terrain_version, start, covered)
        return self._start_cache[1], self._start_cache[2]

    def _finish_reset(self) -> None:
        """Zero velocities, torques and forces of the worlds in ``_world_mask`` and let MuJoCo restart them."""
        mask = self._world_mask_t[:-1]
        m1 = mask[:, None]
        self._qd_all.masked_fill_(m1, 0.0)
        self.joint_torque.masked_fill_(m1, 0.0)
        self._joint_f.view(self.num_worlds, -1).masked_fill_(m1, 0.0)
        # The masks are set through torch views on the device: no host-to-device copy.
        self._articulation_mask_t.copy_(mask)
        # flags=0: keep our joint state, clear MuJoCo's warm-start and applied-force buffers.
        self.solver.reset(self.state, world_mask=self._world_mask, flags=0)
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state, mask=self._articulation_mask)
        if self._foot_sensor is not None:
            self._foot_force.masked_fill_(mask.view(-1, *([1] * (self._foot_force.dim() - 1))), 0.0)
            self._body_force.masked_fill_(mask.view(-1, *([1] * (self._body_force.dim() - 1))), 0.0)

    # ------------------------------------------------------------------------------------------
    # terrain and randomisation after the model is built
    # ------------------------------------------------------------------------------------------
    def set_terrain(self, world_ids, params: TerrainParams) -> None:
        """Give some worlds new terrain (a curriculum step) without rebuilding the model.

        Boxes move and resize; the heightfield can only be raised (rough) or parked (other kinds).
        Reset those worlds afterwards so their robots start on the new ground.
        """
        ids = _as_ids(world_ids, self.num_worlds)
        if len(params) != len(ids):
            raise ValueError(f"terrain for {len(params)} worlds given for {len(ids)} world ids")
        if params.kind.eq(KIND_INDEX["rough"]).any() and self.hfield is None:
            raise ValueError("rough terrain requested, but the model was built without a heightfield: "
                             "include 'rough' in terrain.mix at construction")
        needs_boxes = ~params.kind.eq(KIND_INDEX["flat"]) & ~params.kind.eq(KIND_INDEX["rough"])
        if needs_boxes.any() and self.scene.box_shapes.shape[1] == 0:
            raise ValueError("stairs/incline terrain requested, but the model was built without terrain boxes: "
                             "include that kind in terrain.mix at construction")
        self.terrain.assign(ids, params)
        layout = box_layout(params, self.cfg.terrain)
        origin = self._hfield_origin(params) if self.hfield is not None else None
        place_terrain_shapes(self.model, self.scene.box_shapes, layout, self.scene.hfield_shapes, origin, world_ids=ids)
        self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)
        self.heights.update_worlds(ids, layout, origin)
        self.terrain_version += 1

    def apply_domain(self, world_ids, params: DomainParams, inertial: bool = True) -> None:
        """Set friction, motor strength and PD gains of some worlds, and (``inertial``) trunk payload and COM.

        Changing masses makes MuJoCo Warp recompute constants for every world (about 90 ms at 256
        worlds on one core), so callers that randomise often batch the inertial part
        (:meth:`apply_inertial`) while friction and gains apply at once (about 1 ms).
        """
        ids = _as_ids(world_ids, self.num_worlds)
        if params.kp.shape != (len(ids), self.num_joints):
            raise ValueError(f"domain params for kp have shape {tuple(params.kp.shape)}; "
                             f"expected ({len(ids)}, {self.num_joints})")
        if len(ids) == 0:
            return
        self.set_gains(ids, params.kp, params.kd, params.motor_strength)
        self.apply_friction(ids, params.friction)
        if inertial:
            self.apply_inertial(ids, params.payload, params.com_offset)

    def set_gains(self, world_ids, kp: torch.Tensor, kd: torch.Tensor, motor_strength: torch.Tensor) -> None:
        """PD gains and motor strength per joint ``[M, J]``: plain tensor writes, free to call every step."""
        ids = _as_ids(world_ids, self.num_worlds)
        values = torch.stack([kp, kd, motor_strength]).to(torch.float32).cpu()
        dev_ids, dev_values = ids.to(self.device), values.to(self.device)  # one copy each to the device
        for i, name in enumerate(("kp", "kd", "motor_strength")):
            getattr(self, name)[dev_ids] = dev_values[i]
        self.record_gains(ids, *values)

    def set_gains_where(self, mask: torch.Tensor, kp: torch.Tensor, kd: torch.Tensor,
                        motor_strength: torch.Tensor) -> None:
        """:meth:`set_gains` for the worlds where ``mask`` (``[N]``, device) is true; values ``[N, J]`` on the
        device. No host synchronisation: the host record ``domain`` is updated by :meth:`record_gains`."""
        m1 = mask[:, None]
        for name, value in (("kp", kp), ("kd", kd), ("motor_strength", motor_strength)):
            target = getattr(self, name)
            target.copy_(torch.where(m1, value, target))

    def record_gains(self, world_ids, kp: torch.Tensor, kd: torch.Tensor, motor_strength: torch.Tensor) -> None:
        """Note in ``domain`` (host) the gains that :meth:`set_gains_where` gave worlds ``world_ids``."""
        ids = _as_ids(world_ids, self.num_worlds)
        for name, value in (("kp", kp), ("kd", kd), ("motor_strength", motor_strength)):
            getattr(self.domain, name)[ids] = value.to("cpu", torch.float32)

    def apply_friction(self, world_ids, friction: torch.Tensor) -> None:
        """Foot friction per world ``[M]`` (the terrain's is kept low: MuJoCo takes the larger of the two)."""
        ids = _as_ids(world_ids, self.num_worlds)
        if len(ids) == 0:
            return
        self.domain.friction[ids] = friction.to(torch.float32).cpu()
        mu = wp.to_torch(self.model.shape_material_mu)
        starts = torch.as_tensor(self.scene.robot_shape_start)[ids]
        feet = torch.as_tensor(self.idx.foot_shapes)
        shape_ids = (starts[:, None] + feet[None, :]).flatten().to(mu.device)
        mu[shape_ids] = friction.to(mu.device, mu.dtype).repeat_interleave(len(feet))
        self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)
        self.domain_version += 1

    def apply_inertial(self, world_ids, payload: torch.Tensor, com_offset: torch.Tensor) -> None:
        """Trunk payload [kg] (inertia scaled with the mass) and COM offset [m] of some worlds."""
        ids = _as_ids(world_ids, self.num_worlds)
        if len(ids) == 0:
            return
        self.domain.payload[ids] = payload.to(torch.float32)
        self.domain.com_offset[ids] = com_offset.to(torch.float32)
        bodies = ids * self.idx.bodies_per_world + self.idx.trunk_body
        base_mass = torch.as_tensor(self._base_mass)[bodies]
        mass = base_mass + payload.to(torch.float32)
        if (mass <= 0).any():
            raise ValueError(f"payload {payload.tolist()} makes a trunk mass <= 0 (bare trunk {float(base_mass[0]):.3f} kg)")
        inertia = torch.as_tensor(self._base_inertia)[bodies] * (mass / base_mass)[:, None, None]
        com = torch.as_tensor(self._base_com)[bodies] + com_offset.to(torch.float32)
        views = {name: wp.to_torch(getattr(self.model, name)) for name in
                 ("body_mass", "body_inv_mass", "body_inertia", "body_inv_inertia", "body_com")}
        dev_bodies = bodies.to(views["body_mass"].device)
        views["body_mass"][dev_bodies] = mass.to(views["body_mass"].device)
        views["body_inv_mass"][dev_bodies] = (1.0 / mass).to(views["body_mass"].device)
        views["body_inertia"][dev_bodies] = inertia.to(views["body_mass"].device)
        views["body_inv_inertia"][dev_bodies] = torch.linalg.inv(inertia).to(views["body_mass"].device)
        views["body_com"][dev_bodies] = com.to(views["body_mass"].device)
        self.solver.notify_model_changed(newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
        self.domain_version += 1

    def robot_mass(self) -> torch.Tensor:
        """Mass of each world's robot including any payload [kg], ``[N]`` (a zero-copy read)."""
        mass = wp.to_torch(self.model.body_mass).view(self.num_worlds, self.idx.bodies_per_world)
        return mass.sum(-1).to(self.device)


def _slice_or_index(idx: list[int], device: torch.device | str = "cpu"):
    """A slice when the indices are evenly spaced and ordered (a view), else an index tensor on ``device``."""
    idx = list(idx)
    step = idx[1] - idx[0] if len(idx) > 1 else 1
    if step > 0 and idx == list(range(idx[0], idx[0] + step * len(idx), step)):
        return slice(idx[0], idx[0] + step * (len(idx) - 1) + 1, step)
    return torch.tensor(idx, device=device)
