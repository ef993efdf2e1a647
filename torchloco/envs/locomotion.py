"""``LocomotionEnv``: the CMS task as a batched TorchRL environment on the Newton simulation core.

One env holds ``num_envs`` robots (batch size ``[N]``) on the simulator's device. It never resets
robots by itself: TorchRL's ``"_reset"`` mask does, so GAE bootstraps from the real next observation
on truncated steps.

The env's parts, one job each: :mod:`~torchloco.envs.terrain_curriculum` (which worlds get which
terrain), :mod:`~torchloco.envs.events` (command resampling, randomisation, pushes on timers),
:mod:`~torchloco.envs.resets` (resetting worlds, and the fast path after a step),
:mod:`~torchloco.envs.observe` (what a step or a reset hands out: observations, rewards, dones),
:mod:`~torchloco.envs.rewards` and :mod:`~torchloco.envs.terminations` (registries of terms and rules).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchloco import keys
from torchloco.configutil import resolve_device
from torchloco.envs.commands import hold_heading
from torchloco.envs.config import EnvConfig
from torchloco.envs.env_state import env_state, load_env_state
from torchloco.envs.events import IntervalEvents
from torchloco.envs.finite import contain_non_finite, zero_non_finite
from torchloco.envs.graphed import GraphedPass
from torchloco.envs.history import ProprioHistory
from torchloco.envs.observations import EXTRINSICS_DIM, PROPRIO_DIM
from torchloco.envs.observe import CameraFrames, kinematics, observe, to_tensordict
from torchloco.envs.reset_draws import ResetDraws
from torchloco.envs.resets import Resets
from torchloco.envs.rewards import RewardFunction
from torchloco.envs.terminations import Terminations
from torchloco.envs.terrain_curriculum import TerrainCurriculum
from torchloco.sim.terrain import KIND_INDEX

STAIR_KINDS = torch.tensor([KIND_INDEX[k] for k in ("stairs_up", "stairs_down", "incline_up", "incline_down")])


class LocomotionEnv(EnvBase):
    """Blind or visual quadruped locomotion with privileged observations for the teacher.

    Build from Python with ``LocomotionEnv(EnvConfig(num_envs=256))`` or from Hydra through
    :func:`torchloco.envs.make.make_env`. All keys are named in :mod:`torchloco.keys`.
    """

    batch_locked = True
    fast_reset = True
    """Use this env's own :meth:`maybe_reset` (same result as TorchRL's, fewer host syncs)."""
    device_reset: bool | None = None
    """In :meth:`maybe_reset`, reset the done worlds by a device mask without the host learning which
    they are (no host sync). ``None``: on CUDA devices. Steps that need the host (new terrain for a
    world, grading a performance curriculum) take the host path whatever this says."""

    def __init__(self, cfg: EnvConfig | dict | None = None, **overrides):
        if cfg is None:
            cfg = EnvConfig(**overrides)
        elif not isinstance(cfg, EnvConfig):
            cfg = EnvConfig.from_mapping({**dict(cfg), **overrides})
        from torchloco.sim.simulator import Simulator  # Newton is imported only when an env is built

        if cfg.device == "auto":
            from dataclasses import replace

            cfg = replace(cfg, device=str(resolve_device("auto")))
        self.cfg = cfg
        n = cfg.num_envs
        super().__init__(device=torch.device(cfg.device), batch_size=torch.Size([n]))
        self._generator = torch.Generator().manual_seed(cfg.seed)
        self.terrain_curriculum = TerrainCurriculum(self)
        self.curriculum = self.terrain_curriculum.curriculum
        self.sim = Simulator(cfg.sim_config(), terrain=self.terrain_curriculum.initial_terrain())
        self.reward_fn = RewardFunction(cfg.rewards, cfg.reward_scales, cfg.reward_total_scale)
        self.terminations = Terminations(cfg.terminations, self.device)
        self.num_joints = J = self.sim.num_joints
        if J != 12:
            raise ValueError(f"robot {self.sim.spec.name!r} has {J} actuated joints; the CMS layouts expect 12")
        dev = self.device
        self._state = {
            "command": torch.zeros(n, 4, device=dev),
            "prev_action": torch.zeros(n, J, device=dev),
            "action_queue": torch.zeros(cfg.action_delay + 1, n, J, device=dev),
            "prev_joint_q": self.sim.default_joint_q.repeat(n, 1),
            "filtered_vel": torch.zeros(n, 3, device=dev),
            "odometry": torch.zeros(n, 1, device=dev),
            "cmd_odometry": torch.zeros(n, 1, device=dev),  # how far the commands asked to walk [m]
            "step": torch.zeros(n, dtype=torch.long, device=dev),
            "episode_id": cfg.episode_id_offset + cfg.episode_id_stride * torch.arange(n, dtype=torch.long, device=dev),
            "episode_return": torch.zeros(n, 1, device=dev),
        }
        self.events = IntervalEvents(self)
        st = self._state
        st["cmd_timer"], st["rand_timer"], st["push_timer"] = self.events.timers.unbind(0)
        # Device-side copies of per-world values that change rarely; always updated in place.
        self._world_ids = torch.arange(n, device=dev)
        self._action_scale = torch.tensor(cfg.joint_action_scale(J), device=dev)
        self._domain_in_force = torch.zeros(n, 4, device=dev)
        self._kind = torch.zeros(n, dtype=torch.long, device=dev)
        self._on_stairs = torch.zeros(n, dtype=torch.bool, device=dev)
        self._downstairs = torch.zeros(n, dtype=torch.bool, device=dev)
        self._imitation = torch.zeros(n, dtype=torch.bool, device=dev)
        self._imitation_kinds = torch.tensor([KIND_INDEX[k] for k in cfg.imitation_kinds], dtype=torch.long, device=dev)
        self._exploded_seen = torch.zeros(n, dtype=torch.bool, device=dev)
        self._seen_versions = [-1, -1]  # simulator domain / terrain versions the copies reflect
        self._refresh_domain()
        self._refresh_terrain_flags()
        self._draws = ResetDraws(cfg, n, J, self.sim.spec.kp, self.sim.spec.kd, dev)
        self._draws.draw(torch.arange(n), self._on_stairs_cpu(torch.arange(n)), self._generator)
        self._reset_since = torch.zeros(n, dtype=torch.bool, device=dev)  # reset, draws not yet renewed
        self._episode_counter = torch.full((1,), n, dtype=torch.long, device=dev)  # next episode number
        self._history = ProprioHistory(n, cfg.proprio_history, PROPRIO_DIM, dev) if cfg.proprio_history else None
        history_state = self._history.state if self._history is not None else []
        # The per-step passes read and write the tensors above in place: on a GPU each is one CUDA graph.
        use_graph = cfg.cuda_graph and self.device.type == "cuda"
        self._step_pass_graph = GraphedPass(
            self._step_pass,
            [
                st["filtered_vel"],
                st["odometry"],
                st["cmd_odometry"],
                st["episode_return"],
                self._exploded_seen,
                st["command"],
                *history_state,
            ],
            use_graph,
            name="env step pass",
        )
        self._reset_pass_graph = GraphedPass(
            self._reset_pass, [st["episode_return"], *history_state], use_graph, name="env reset pass"
        )
        self._handed_out: dict = {}  # the step pass's outputs, as last handed out
        self.resets = Resets(self)
        self._camera_frames = CameraFrames(self) if cfg.camera is not None else None
        self._make_specs()

    # ------------------------------------------------------------------------------------------
    # specs
    # ------------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        n, J, dev = self.cfg.num_envs, self.num_joints, self.device
        B = (n,)

        def unb(*shape, dtype=torch.float32):
            return Unbounded(shape=(*B, *shape), device=dev, dtype=dtype)

        obs = {
            keys.PROPRIO: unb(PROPRIO_DIM),
            **({keys.PROPRIO_HISTORY: unb(self.cfg.proprio_history, PROPRIO_DIM)} if self.cfg.proprio_history else {}),
            keys.COMMAND: unb(4),
            keys.PRIV: Composite(
                extrinsics=unb(EXTRINSICS_DIM),
                h_t=unb(2),
                h_ahead=unb(2),
                imitation_mask=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                **({"h_ahead_sweep": unb(len(self.cfg.lookahead_sweep), 2)} if self.cfg.lookahead_sweep else {}),
                shape=B,
                device=dev,
            ),
            keys.SENSORS: Composite(
                roll_pitch=unb(2),
                base_lin_vel=unb(3),
                base_ang_vel=unb(3),
                base_pos=unb(3),
                odometry=unb(1),
                joint_torque=unb(J),
                foot_contact=Binary(n=4, shape=(*B, 4), device=dev, dtype=torch.bool),
                time=unb(1),
                episode_id=unb(1, dtype=torch.int64),
                terrain_height=unb(1),
                shape=B,
                device=dev,
            ),
            keys.LOG: Composite(
                reward_terms=Composite({name: unb(1) for name in self.reward_fn.names}, shape=B, device=dev),
                exploded=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                termination_cause=Bounded(
                    0, 2 ** len(keys.TERMINATION_CAUSES) - 1, shape=(*B, 1), dtype=torch.int64, device=dev
                ),
                episode_return=unb(1),
                episode_length=unb(1, dtype=torch.int64),
                terrain_kind=unb(1, dtype=torch.int64),
                shape=B,
                device=dev,
            ),
        }
        if self.cfg.camera is not None:
            h, w = self.cfg.camera.height, self.cfg.camera.width
            obs[keys.CAMERA] = Composite(
                gray=Bounded(0, 255, shape=(*B, h, w), dtype=torch.uint8, device=dev),
                depth=unb(h, w),
                is_new=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                shape=B,
                device=dev,
            )
        self.observation_spec = Composite(obs, shape=B, device=dev)
        self.action_spec = Bounded(-self.cfg.action_clip, self.cfg.action_clip, shape=(*B, J), device=dev)
        self.reward_spec = Unbounded(shape=(*B, 1), device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            shape=B,
            device=dev,
        )

    # ------------------------------------------------------------------------------------------
    # what trainers call between iterations (through torchloco.envs.make, in every worker)
    # ------------------------------------------------------------------------------------------
    def curriculum_update(self, frames: int) -> bool:
        """Tell the env how many steps have been collected in all; worlds get new terrain as they reset."""
        return self.terrain_curriculum.update(frames)

    def curriculum_state(self) -> dict:
        return self.terrain_curriculum.state_dict()

    def load_curriculum_state(self, state: dict) -> None:
        """Restore the curriculum; per-world levels saved from several workers are sliced by this worker's rank."""
        self.terrain_curriculum.load_state_dict(state)

    # Not nn.Module's state_dict / load_state_dict (EnvBase is a Module): its recursion and torchrl's batched
    # envs call those with their own contract, and a snapshot of every robot is no parameter set
    def robots_state(self) -> dict:
        """The robots as plain values (:mod:`~torchloco.envs.env_state`); an env of the same config and seed
        continues from it bit for bit."""
        return env_state(self)

    def load_robots_state(self, state: dict) -> None:
        """Continue from :meth:`robots_state`'s result; a ValueError names a state of another layout."""
        load_env_state(self, state)

    def take_physics_overflow(self) -> float:
        """Share of robot-substeps since the last call in which the solver dropped contacts or
        constraint rows (``env.njmax`` / ``env.nconmax`` too small for what the robots touch); restarts
        the count. One host sync."""
        share = self.sim.overflow_share()
        self.sim.clear_overflow()
        return share

    def set_reward_scales(self, scales: dict[str, float]) -> dict[str, float]:
        """Change the scales of reward terms this env computes (``{}``: none); returns the scales in force.
        The step pass's CUDA graph holds the old scales as constants, so it is recorded again."""
        self.reward_fn.set_scales(scales)
        if scales:
            self._step_pass_graph.invalidate()
        return dict(self.reward_fn.scales)

    def time_physics(self, enabled: bool = True) -> float:
        """Start (or stop) timing the physics inside :meth:`step`; returns the seconds timed so far.

        Benchmarks use it to split the env's wall time into physics and everything else.
        """
        self.sim.time_steps = bool(enabled)
        return self.sim.step_seconds

    def terrain_kinds(self) -> list[str]:
        return self.sim.terrain.kind_names()

    # ------------------------------------------------------------------------------------------
    # reset
    # ------------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._generator.manual_seed(int(seed))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.cfg.num_envs
        if tensordict is not None and keys.RESET in tensordict.keys():
            ids = tensordict.get(keys.RESET).reshape(n).to("cpu", torch.bool).nonzero().flatten()
            return self._to_tensordict(self.resets.reset_and_observe(ids))
        return self._to_tensordict(self.resets.reset_and_observe(torch.arange(n), everything=True))

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the worlds that are done, as :meth:`EnvBase.maybe_reset` does, with less overhead
        (:class:`~torchloco.envs.resets.Resets`); ``fast_reset = False`` restores TorchRL's path."""
        done = tensordict.get(keys.DONE, None)
        if not self.fast_reset or done is None:
            return super().maybe_reset(tensordict)
        return self.resets.maybe_reset(tensordict, done)

    def _sync_cached(self) -> None:
        """Refresh the device copies if terrain or physics were changed on the simulator (also from outside)."""
        if self.sim.domain_version != self._seen_versions[0]:
            self._refresh_domain()
        if self.sim.terrain_version != self._seen_versions[1]:
            self._refresh_terrain_flags()

    def _refresh_domain(self) -> None:
        """Copy the friction, payload and COM in force to the device (read by the extrinsics every step)."""
        self._seen_versions[0] = self.sim.domain_version
        dom = self.sim.domain
        values = torch.cat([dom.payload[:, None], dom.com_offset[:, :2], dom.friction[:, None]], -1)
        self._domain_in_force.copy_(values)

    def _on_stairs_cpu(self, ids: torch.Tensor) -> torch.Tensor:
        return torch.isin(self.sim.terrain.kind[ids], STAIR_KINDS)

    def _refresh_terrain_flags(self) -> None:
        """Per-world terrain flags on the device, updated in place when terrain changes."""
        self._seen_versions[1] = self.sim.terrain_version
        kind = self.sim.terrain.kind.to(self.device)
        self._kind.copy_(kind)
        self._on_stairs.copy_(torch.isin(kind, STAIR_KINDS.to(self.device)))
        self._downstairs.copy_(kind == KIND_INDEX["stairs_down"])
        # released: the imitation term applies on fractal and up-stairs terrain (cfg.imitation_kinds)
        self._imitation.copy_(torch.isin(kind, self._imitation_kinds))

    # ------------------------------------------------------------------------------------------
    # step
    # ------------------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg, st, sim = self.cfg, self._state, self.sim
        action = tensordict.get(keys.ACTION).to(self.device)
        action = torch.nan_to_num(action).clamp(-cfg.action_clip, cfg.action_clip)
        queue = st["action_queue"]
        if cfg.action_delay:
            queue[:-1] = queue[1:].clone()
        queue[-1] = action
        applied = queue[0]  # the action from `action_delay` steps ago
        st["prev_joint_q"].copy_(sim.joint_q)
        # Targets past a joint's stop would only press it into the stop (torque, energy, constraint rows).
        sim.step(torch.clamp(sim.default_joint_q + self._action_scale * applied, *sim.joint_limits))
        st["step"] += 1
        st["prev_action"].copy_(action)
        self._sync_cached()
        self._handed_out = self._step_pass_graph()
        td = self._to_tensordict(dict(self._handed_out))
        self.events.tick()
        return td

    def _step_pass(self) -> dict:
        """Everything computed from the new physics state: filters, odometry and :func:`observe`.

        Reads and writes tensors in place only, with no host synchronisation: on a GPU it is
        replayed as one CUDA graph (:class:`GraphedPass`).
        """
        cfg, st, sim = self.cfg, self._state, self.sim
        exploded = sim.exploded()
        self._exploded_seen |= exploded
        kin = kinematics(sim)
        rpy, lin_vel, ang_vel = kin
        vel = torch.cat([lin_vel[:, :2], ang_vel[:, 2:3]], -1)
        st["filtered_vel"] += cfg.velocity_filter * (vel - st["filtered_vel"])
        yaw = rpy[:, 2]
        heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
        st["odometry"] += torch.nan_to_num((sim.base_lin_vel_w[:, :2] * heading).sum(-1, keepdim=True)) * sim.control_dt
        st["cmd_odometry"] += st["command"][:, 0:1].abs() * sim.control_dt
        if cfg.commands.stairs_heading_gain > 0:
            hold_heading(cfg.commands, st["command"], yaw, self._on_stairs)
        out = observe(self, exploded, kin=kin)
        # finite but absurd states (a joint at 1e30 rad) can still overflow a reward: those worlds explode too
        self._exploded_seen |= contain_non_finite(out, cfg.num_envs, st["episode_return"])
        return out

    def _reset_pass(self) -> dict:
        out = observe(self, torch.zeros(self.cfg.num_envs, dtype=torch.bool, device=self.device), reset=True)
        zero_non_finite(out, self.cfg.num_envs)
        return out

    def _to_tensordict(self, out: dict) -> TensorDictBase:
        if self._camera_frames is not None:
            out.update(self._camera_frames())
        return to_tensordict(out, self.batch_size, self.device)
