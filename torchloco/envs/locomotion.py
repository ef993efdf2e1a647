"""``LocomotionEnv``: the CMS task as a batched TorchRL environment on the Newton simulation core.

One env holds ``num_envs`` robots (batch size ``[N]``) on the simulator's device. It never resets
robots by itself: TorchRL's ``"_reset"`` mask does, so GAE bootstraps from the real next observation
on truncated steps.
"""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchloco import keys
from torchloco.envs.commands import hold_heading, next_resample, sample_commands
from torchloco.envs.config import EnvConfig
from torchloco.envs.curriculum import Curriculum
from torchloco.envs.graphed import GraphedPass
from torchloco.envs.history import ProprioHistory
from torchloco.envs.observations import (EXTRINSICS_DIM, PROPRIO_DIM, extrinsics, lookahead_points, proprioception,
                                         terrain_ahead, terrain_now)
from torchloco.envs.reset_draws import ResetDraws, randomisation_period
from torchloco.envs.rewards import RewardContext, RewardFunction
from torchloco.sim.config import TERRAIN_KINDS
from torchloco.sim.randomization import sample_domain
from torchloco.sim.terrain import KIND_INDEX, sample_terrain

log = logging.getLogger(__name__)
STAIR_KINDS = torch.tensor([KIND_INDEX[k] for k in ("stairs_up", "stairs_down", "incline_up", "incline_down")])
# Friction and mass changes make MuJoCo Warp refresh constants for every world (about 1 ms and 90 ms
# at 256 worlds on one core): they are collected and applied every so many control steps. The
# extrinsics always report the values in force, so observations and physics agree.
FRICTION_EVERY = 10
INERTIAL_EVERY = 100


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

            from torchloco.envs.make import resolve_device

            cfg = replace(cfg, device=resolve_device("auto"))
        self.cfg = cfg
        n = cfg.num_envs
        super().__init__(device=torch.device(cfg.device), batch_size=torch.Size([n]))
        self.curriculum = Curriculum(cfg.curriculum, cfg.terrain.mix)
        self._generator = torch.Generator().manual_seed(cfg.seed)
        self.curriculum.init_worlds(n, self._generator)
        terrain = sample_terrain(cfg.terrain, n, self._generator, kinds=self._curriculum_kinds(n),
                                 height_range=self._height_range(torch.arange(n)))
        self.sim = Simulator(cfg.sim_config(), terrain=terrain)
        self.reward_fn = RewardFunction(cfg.rewards, cfg.reward_scales, cfg.reward_total_scale)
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
        # Timers in one tensor (one decrement a step): command resampling, randomisation, pushes.
        self._timers = torch.zeros(3, n, dtype=torch.long, device=dev)
        self._timers[2] = cfg.push_every
        st = self._state
        st["cmd_timer"], st["rand_timer"], st["push_timer"] = self._timers.unbind(0)
        # Device-side copies of per-world values that change rarely; always updated in place.
        self._world_ids = torch.arange(n, device=dev)
        self._cause_shift = torch.arange(len(keys.TERMINATION_CAUSES), device=dev)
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
            self._step_pass, [st["filtered_vel"], st["odometry"], st["cmd_odometry"], st["episode_return"],
                              self._exploded_seen, st["command"], *history_state],
            use_graph, name="env step pass")
        self._reset_pass_graph = GraphedPass(self._reset_pass, [st["episode_return"], *history_state], use_graph,
                                             name="env reset pass")
        self._handed_out: dict = {}  # the step pass's outputs, as last handed out
        self._layouts_match: bool | None = None
        self._terrain_stale = torch.zeros(n, dtype=torch.bool)
        # The kind a stale world keeps at its next new terrain (-1: drawn from the mix): a performance
        # level is earned on one kind, so a world whose level moved (or a resumed one) keeps its kind.
        self._next_kind = torch.full((n,), -1, dtype=torch.long)
        self._friction_pending = torch.zeros(n, dtype=torch.bool)
        self._inertial_pending = torch.zeros(n, dtype=torch.bool)
        self._pending = None  # DomainParams for all worlds, drawn but not yet applied
        self._steps_taken = 0
        self._camera_clock = -1
        self._frames: dict[str, torch.Tensor] = {}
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
                extrinsics=unb(EXTRINSICS_DIM), h_t=unb(2), h_ahead=unb(2),
                imitation_mask=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                **({"h_ahead_sweep": unb(len(self.cfg.lookahead_sweep), 2)} if self.cfg.lookahead_sweep else {}),
                shape=B, device=dev),
            keys.SENSORS: Composite(
                roll_pitch=unb(2), base_lin_vel=unb(3), base_ang_vel=unb(3), base_pos=unb(3), odometry=unb(1),
                joint_torque=unb(J), foot_contact=Binary(n=4, shape=(*B, 4), device=dev, dtype=torch.bool),
                time=unb(1), episode_id=unb(1, dtype=torch.int64), terrain_height=unb(1),
                shape=B, device=dev),
            keys.LOG: Composite(
                reward_terms=Composite({name: unb(1) for name in self.reward_fn.names}, shape=B, device=dev),
                exploded=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                termination_cause=Bounded(0, 2 ** len(keys.TERMINATION_CAUSES) - 1, shape=(*B, 1), dtype=torch.int64,
                                          device=dev),
                episode_return=unb(1), episode_length=unb(1, dtype=torch.int64), terrain_kind=unb(1, dtype=torch.int64),
                shape=B, device=dev),
        }
        if self.cfg.camera is not None:
            h, w = self.cfg.camera.height, self.cfg.camera.width
            obs[keys.CAMERA] = Composite(
                gray=Bounded(0, 255, shape=(*B, h, w), dtype=torch.uint8, device=dev),
                depth=unb(h, w),
                is_new=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
                shape=B, device=dev)
        self.observation_spec = Composite(obs, shape=B, device=dev)
        self.action_spec = Bounded(-self.cfg.action_clip, self.cfg.action_clip, shape=(*B, J), device=dev)
        self.reward_spec = Unbounded(shape=(*B, 1), device=dev)
        self.done_spec = Composite(
            done=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev),
            shape=B, device=dev)

    # ------------------------------------------------------------------------------------------
    # curriculum
    # ------------------------------------------------------------------------------------------
    def _curriculum_kinds(self, n: int) -> list[str]:
        """Kinds for ``n`` worlds: exact proportions for the whole batch, weighted draws for the few
        worlds that reset together after a level change (else a lone reset always got the heaviest kind)."""
        from torchloco.sim.terrain import split_mix

        mix = self.curriculum.mix()
        if n == self.cfg.num_envs:
            kinds = split_mix(mix, n)
            perm = torch.randperm(n, generator=self._generator).tolist()
            return [kinds[i] for i in perm]
        names = list(mix)
        weights = torch.tensor([mix[k] for k in names], dtype=torch.float)
        draws = torch.multinomial(weights, n, replacement=True, generator=self._generator)
        return [names[i] for i in draws.tolist()]

    def _height_range(self, ids: torch.Tensor):
        """Riser range for worlds ``ids``: their own levels' bands in the performance stairs phase."""
        if self.curriculum.per_world and self.curriculum.level >= 0:
            return self.curriculum.world_height_range(ids)
        return self.curriculum.height_range(self.cfg.terrain.step_height)

    def curriculum_update(self, frames: int) -> bool:
        """Tell the env how many steps have been collected in all; worlds get new terrain as they reset."""
        changed = self.curriculum.update(frames)
        if changed:
            self._renew_all_terrain()
            risers = ("per world, from %.2f m" % self.curriculum.cfg.levels[0] if self.curriculum.per_world
                      else self.curriculum.height_range(self.cfg.terrain.step_height))
            log.info("curriculum level %d: mix %s, risers %s", self.curriculum.level, self.curriculum.mix(), risers)
        return changed

    def curriculum_state(self) -> dict:
        state = self.curriculum.state_dict()
        if "world_levels" in state:  # per-world levels belong to the worlds' kinds (None: terrain not yet renewed)
            state["world_kinds"] = [None if stale else k for k, stale in zip(self.terrain_kinds(), self._terrain_stale.tolist())]
        return state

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

    def load_curriculum_state(self, state: dict) -> None:
        """Restore the curriculum; per-world levels saved from several workers are sliced by this worker's rank."""
        n = self.cfg.num_envs
        levels, kinds = state.get("world_levels"), state.get("world_kinds")
        rank = self.cfg.episode_id_offset
        if levels is not None and len(levels) != n:
            state = {**state, "world_levels": list(levels)[rank * n:(rank + 1) * n]}
        if kinds is not None:
            kinds = list(kinds)[rank * n:(rank + 1) * n] if len(kinds) != n else list(kinds)
            unknown = sorted(set(kinds) - set(KIND_INDEX) - {None})
            if len(kinds) != n or unknown:
                raise ValueError(f"curriculum state has {len(kinds)} terrain kinds for this env's {n} worlds"
                                 + (f", unknown {unknown}" if unknown else "") + f"; expected some of {TERRAIN_KINDS}")
        old = self.curriculum.level
        self.curriculum.load_state_dict(state, warn=rank == 0)  # one warning per run, not per worker
        if self.curriculum.level != old or (levels is not None and self.curriculum.per_world):
            self._renew_all_terrain(kinds if self.curriculum.per_world else None)
            if kinds and rank == 0 and self.curriculum.per_world and self.curriculum.level >= 0:
                self._warn_if_mix_differs(kinds)

    def _warn_if_mix_differs(self, kinds: list[str | None]) -> None:
        """A resumed world keeps the kind that earned its level, and kinds are drawn again only when a
        phase changes: a resume under another flat share would otherwise go on with the old one unsaid."""
        known = [k for k in kinds if k is not None]
        if not known:
            return
        saved = sum(k == "flat" for k in known) / len(known)
        wanted = self.curriculum.mix().get("flat", 0.0)
        # the kinds were drawn from the mix a few worlds at a time: allow four standard deviations
        tolerance = 0.02 + 4 * (wanted * (1 - wanted) / len(known)) ** 0.5
        if abs(saved - wanted) > tolerance:
            log.warning("resumed worlds keep their saved terrain kinds: %.0f%% flat, not the %.0f%% that this "
                        "config's mix / curriculum.flat_fraction gives (kinds are drawn again only at a new "
                        "curriculum phase); start a fresh run for another flat share", 100 * saved, 100 * wanted)

    def _renew_all_terrain(self, kinds: list[str | None] | None = None) -> None:
        """Every world gets new terrain at its next reset: of ``kinds[i]`` (a resumed level keeps the
        kind that earned it), else of a kind drawn from the current mix (``None``: draw)."""
        self._terrain_stale[:] = True
        if kinds:
            self._next_kind.copy_(torch.tensor([-1 if k is None else KIND_INDEX[k] for k in kinds]))
        else:
            self._next_kind.fill_(-1)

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
            return self._to_tensordict(self._reset_and_observe(ids))
        return self._to_tensordict(self._reset_and_observe(torch.arange(n), everything=True))

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the worlds that are done, as :meth:`EnvBase.maybe_reset` does, with less overhead.

        TorchRL's generic path checks the done flags several times over (each a host sync) and
        merges the fresh observations key by key through TensorDict; on a GPU at thousands of
        envs that cost more than the physics. Here: one sync to find the done worlds, the reset
        pass (one CUDA graph), and one ``where`` per key. ``fast_reset = False`` restores TorchRL's path.
        """
        done = tensordict.get(keys.DONE, None)
        if not self.fast_reset or done is None:
            return super().maybe_reset(tensordict)
        mask = done.reshape(-1)
        if self._resets_on_device():
            # Runs every step, done robots or not: asking the GPU whether any is done costs more.
            self._sync_cached()
            self._reset_masked(mask)
            fresh = self._reset_pass_graph()
            fresh.pop(keys.REWARD)
        else:
            ids = mask.nonzero().flatten().cpu()
            if not len(ids):
                return tensordict
            fresh = self._reset_and_observe(ids)
        for key, value in self._merged(tensordict, mask, fresh).items():
            tensordict.set(key, value)
        if self.cfg.camera is not None:
            for key, value in self._camera_frames().items():
                old = tensordict.get(key, None)
                tensordict.set(key, value if old is None else _where_worlds(mask, value, old))
        return tensordict

    def _merged(self, tensordict: TensorDictBase, mask: torch.Tensor, fresh: dict) -> dict:
        """``fresh`` in the worlds where ``mask``, ``tensordict``'s values elsewhere.

        When ``tensordict`` still holds what the last step handed out and both passes were replayed
        from CUDA graphs, the merge runs on their packed buffers (one ``where`` per dtype, not one
        per key).
        """
        step, reset = self._step_pass_graph, self._reset_pass_graph
        if (step.last_packed is not None and reset.last_packed is not None and self._same_layouts()
                and all(tensordict.get(k, None) is self._handed_out.get(k) for k in fresh)):
            merged = reset.merge_where(mask, reset.last_packed, step.last_packed)
            return {k: merged[k] for k in fresh}
        out = {}
        for key, value in fresh.items():
            old = tensordict.get(key, None)
            out[key] = value if old is None else _where_worlds(mask, value, old)
        return out

    def _same_layouts(self) -> bool:
        if self._layouts_match is None:
            self._layouts_match = self._step_pass_graph.signature == self._reset_pass_graph.signature
        return self._layouts_match

    def _resets_on_device(self) -> bool:
        """Whether resets can skip the host: not when some world needs new terrain or an episode grade."""
        on_device = self.device.type == "cuda" if self.device_reset is None else self.device_reset
        if not on_device or bool(self._terrain_stale.any()):  # a CPU tensor: no sync
            return False
        return not (self.curriculum.per_world and self.curriculum.level >= 0)

    def _reset_and_observe(self, ids: torch.Tensor, everything: bool = False) -> dict:
        """Reset worlds ``ids`` (CPU) and return every world's observations (the reset pass)."""
        self._sync_cached()  # terrain or physics may have been changed on the simulator from outside
        if len(ids):
            self._reset_worlds(ids, everything)  # refreshes the device copies of what it changes itself
        fresh = self._reset_pass_graph()
        fresh.pop(keys.REWARD)  # zero, and not an observation
        return fresh

    def _grade_episodes(self, ids: torch.Tensor) -> None:
        """Performance curriculum: worlds on stairs (or other non-flat ground) move a level up or down
        by how far their robot walked; those that moved get new terrain as they reset."""
        cur = self.curriculum
        if not cur.per_world or cur.level < 0:
            return
        graded = ids[self.sim.terrain.kind[ids] != KIND_INDEX["flat"]]
        if not len(graded):
            return
        dev_ids = graded.to(self.device)
        walked = torch.cat([self._state["odometry"][dev_ids], self._state["cmd_odometry"][dev_ids]], -1).cpu()
        moved = cur.report(graded, walked[:, 0], walked[:, 1])
        # A world already waiting for a fresh draw (a new phase, a resume without kinds) keeps
        # waiting: were the movers (mostly robots walking down) to keep their kinds while the
        # others drew new ones, the mix would drift towards the kinds whose levels move.
        settled = moved[~self._terrain_stale[moved]]
        self._next_kind[settled] = self.sim.terrain.kind[settled]
        self._terrain_stale[moved] = True

    def _reset_worlds(self, ids: torch.Tensor, everything: bool = False) -> None:
        """Reset worlds ``ids`` (CPU): new terrain where it is due, then :meth:`_reset_masked`.

        ``everything``: a reset of the whole env (no ``"_reset"`` mask) also applies every world's new
        friction and masses at once; partial resets leave that to the next periodic flush, whichever
        path (host or device mask) they take.
        """
        cfg, g = self.cfg, self._generator
        self._grade_episodes(ids)
        stale = ids[self._terrain_stale[ids]]
        if len(stale):
            kinds = self._curriculum_kinds(len(stale))
            # Walking 2.5 m down stairs promotes a world too: had it drawn a new kind, up-stairs
            # worlds would get the risers won going down.
            kinds = [TERRAIN_KINDS[c] if c >= 0 else k for c, k in zip(self._next_kind[stale].tolist(), kinds)]
            self._next_kind[stale] = -1
            params = sample_terrain(cfg.terrain, len(stale), g, kinds=kinds, height_range=self._height_range(stale))
            self.sim.set_terrain(stale, params)
            self._terrain_stale[stale] = False
            self._refresh_terrain_flags()
            self._draws.draw(stale, self._on_stairs_cpu(stale), g)  # commands follow the new terrain
        mask = torch.zeros(cfg.num_envs, dtype=torch.bool, device=self.device)
        self._reset_masked(mask.index_fill_(0, ids.to(self.device), True))
        if everything:  # a full reset starts every world with its own physics at once
            self._renew_draws(ids)
            self._flush(friction=True, inertial=True)

    def _reset_masked(self, mask: torch.Tensor) -> None:
        """Reset the worlds where ``mask`` (``[N]`` bool, device) is true, from their reset draws.

        Device operations only, all in place: no host sync. The host's part (recording the physics
        drawn, applying friction and masses, drawing the next rows) follows in :meth:`_renew_draws`.
        """
        cfg, st, sim, draws = self.cfg, self._state, self.sim, self._draws
        m1 = mask[:, None]
        sim.reset_where(mask)
        sim.set_gains_where(mask, draws.column("kp"), draws.column("kd"), draws.column("motor_strength"))
        st["command"].copy_(torch.where(m1, draws.column("command"), st["command"]))
        st["cmd_timer"].copy_(torch.where(mask, draws.column("cmd_period")[:, 0].long(), st["cmd_timer"]))
        st["rand_timer"].copy_(torch.where(mask, draws.column("rand_period")[:, 0].long(), st["rand_timer"]))
        st["push_timer"].masked_fill_(mask, cfg.push_every)
        for name in ("prev_action", "filtered_vel", "odometry", "cmd_odometry", "step", "episode_return"):
            st[name].masked_fill_(mask.view(-1, *([1] * (st[name].dim() - 1))), 0)
        st["action_queue"].masked_fill_(m1[None], 0)
        st["prev_joint_q"].copy_(torch.where(m1, sim.default_joint_q, st["prev_joint_q"]))
        # Episode numbers in world order, counted on the device.
        k = self._episode_counter + torch.cumsum(mask, 0) - 1
        st["episode_id"].copy_(torch.where(mask, cfg.episode_id_offset + cfg.episode_id_stride * k, st["episode_id"]))
        self._episode_counter += mask.sum()
        self._reset_since |= mask
        if self._history is not None:
            self._history.mark_reset(mask)

    def _renew_draws(self, ids: torch.Tensor) -> None:
        """Host side of the resets of worlds ``ids`` (CPU; every world reset since the last call): record
        the physics they drew, queue their friction and masses for the next flush, draw their next rows."""
        dom = self._draws.domain(ids)
        self.sim.record_gains(ids, dom.kp, dom.kd, dom.motor_strength)
        self._queue_physics(ids, dom)
        self._draws.draw(ids, self._on_stairs_cpu(ids), self._generator)
        self._reset_since.zero_()  # callers pass every world reset since the last renewal

    def _new_commands(self, ids: torch.Tensor) -> None:
        """New commands for worlds ``ids`` (CPU) mid-episode; the period is added to the timer (a late
        resample keeps the mean period). Ids, commands and periods travel to the device in one copy."""
        cfg, st, g = self.cfg, self._state, self._generator
        cmd = sample_commands(cfg.commands, self._on_stairs_cpu(ids), g)
        period = next_resample(cfg.commands, len(ids), g, "cpu")[:, None].float()
        packed = torch.cat([ids[:, None].float(), cmd, period], -1).to(self.device)
        dev_ids = packed[:, 0].long()
        st["command"][dev_ids] = packed[:, 1:5]
        st["cmd_timer"][dev_ids] += packed[:, 5].long()

    def _pending_domain(self):
        """Friction, payload and COM drawn for every world, applied at the next :meth:`_flush`."""
        if self._pending is None:
            from copy import deepcopy

            self._pending = deepcopy(self.sim.domain)
        return self._pending

    def _rand_period(self, m: int) -> torch.Tensor:
        """Steps until the next randomisation, ``randomize_every + U{0..10}`` (CPU, ``[m]``)."""
        return randomisation_period(self.cfg.randomize_every, m, self._generator)

    def _randomize(self, ids: torch.Tensor) -> None:
        """Draw new physics for worlds ``ids``: gains apply now, friction and masses in batches."""
        params = sample_domain(self.cfg.randomization, len(ids), self.num_joints, self._generator,
                               self.sim.spec.kp, self.sim.spec.kd)
        self.sim.set_gains(ids, params.kp, params.kd, params.motor_strength)
        self._queue_physics(ids, params)

    def _queue_physics(self, ids: torch.Tensor, params) -> None:
        """Friction, payload and COM drawn for worlds ``ids``, applied at the next :meth:`_flush`."""
        self._pending_domain().assign(ids, params)
        self._friction_pending[ids] = True
        self._inertial_pending[ids] = self.cfg.randomization.enabled

    def _flush(self, friction: bool, inertial: bool) -> None:
        changed = False
        if friction and self._friction_pending.any():
            ids = self._friction_pending.nonzero().flatten()
            self.sim.apply_friction(ids, self._pending.friction[ids])
            self._friction_pending[:] = False
            changed = True
        if inertial and self._inertial_pending.any():
            ids = self._inertial_pending.nonzero().flatten()
            self.sim.apply_inertial(ids, self._pending.payload[ids], self._pending.com_offset[ids])
            self._inertial_pending[:] = False
            changed = True
        if changed:
            self._refresh_domain()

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
        self._schedule()
        return td

    def _step_pass(self) -> dict:
        """Everything computed from the new physics state: filters, odometry and :meth:`_observe`.

        Reads and writes tensors in place only, with no host synchronisation: on a GPU it is
        replayed as one CUDA graph (:class:`GraphedPass`).
        """
        cfg, st, sim = self.cfg, self._state, self.sim
        exploded = sim.exploded()
        self._exploded_seen |= exploded
        kin = self._kinematics()
        rpy, lin_vel, ang_vel = kin
        vel = torch.cat([lin_vel[:, :2], ang_vel[:, 2:3]], -1)
        st["filtered_vel"] += cfg.velocity_filter * (vel - st["filtered_vel"])
        yaw = rpy[:, 2]
        heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
        st["odometry"] += torch.nan_to_num((sim.base_lin_vel_w[:, :2] * heading).sum(-1, keepdim=True)) * sim.control_dt
        st["cmd_odometry"] += st["command"][:, 0:1].abs() * sim.control_dt
        if cfg.commands.stairs_heading_gain > 0:
            hold_heading(cfg.commands, st["command"], yaw, self._on_stairs)
        return self._observe(exploded, kin=kin)

    def _reset_pass(self) -> dict:
        return self._observe(torch.zeros(self.cfg.num_envs, dtype=torch.bool, device=self.device), reset=True)

    def _schedule(self) -> None:
        """Count down the command, randomisation and push timers; act on them every ``FRICTION_EVERY`` steps."""
        self._timers -= 1
        self._steps_taken += 1
        if self._steps_taken % FRICTION_EVERY == 0:
            self._periodic()

    def _periodic(self) -> None:
        """Commands, randomisation, pushes and explosion warnings for the worlds that are due.

        Batched every ``FRICTION_EVERY`` control steps so that a step never waits for the device: a
        world due since k steps gets its next period shortened by k, so the mean periods are kept.
        """
        st, cfg = self._state, self.cfg
        due = torch.cat([self._timers <= 0, (self._timers[2:3] <= 0) & (st["command"][None, :, 0] < 0.15),
                         self._exploded_seen[None], self._reset_since[None]])
        rows, ids = due.nonzero().cpu().unbind(-1)  # the one host synchronisation of this step
        cmd_ids, rand_ids, timer_ids, push_ids, boom, were_reset = (ids[rows == r] for r in range(6))
        if len(were_reset):
            self._renew_draws(were_reset)
        if len(cmd_ids):
            self._new_commands(cmd_ids)
        if len(rand_ids):
            dev_ids = rand_ids.to(self.device)
            if cfg.randomization.enabled:
                self._randomize(rand_ids)
            st["rand_timer"][dev_ids] += self._rand_period(len(rand_ids)).to(self.device)
        if len(timer_ids):
            st["push_timer"][timer_ids.to(self.device)] += cfg.push_every
        if len(push_ids) and cfg.push_force[1] > 0:
            self._push(push_ids)
        if len(boom):
            log.warning("worlds %s exploded (non-finite or too fast): terminated", boom.tolist()[:16])
            self._exploded_seen.zero_()
        self._flush(friction=True, inertial=self._steps_taken % INERTIAL_EVERY == 0)
        if self.curriculum.per_world and self.curriculum.level >= 0 and self._steps_taken % 1000 == 0:
            log.info("curriculum: %s", self._level_summary())

    def _level_summary(self) -> str:
        """The performance curriculum's levels in words: mean top riser of the graded worlds, the share
        at the highest level, and the mean per terrain kind (up and down stairs climb apart)."""
        kind = self.sim.terrain.kind
        heights = torch.tensor(self.curriculum.cfg.levels)[self.curriculum.world_levels]
        graded = kind != KIND_INDEX["flat"]
        if not bool(graded.any()):
            return "no graded worlds"
        top = 100.0 * float((heights[graded] == self.curriculum.cfg.levels[-1]).float().mean())
        per_kind = ", ".join(f"{name} {float(heights[kind == KIND_INDEX[name]].mean()):.3f} m"
                             for name in TERRAIN_KINDS if name != "flat" and bool((kind == KIND_INDEX[name]).any()))
        return (f"top riser per world {float(heights[graded].mean()):.3f} m on average "
                f"({top:.0f}% at the highest level; {per_kind})")

    def _push(self, ids: torch.Tensor) -> None:
        """Kick worlds ``ids`` in a random horizontal direction: the impulse of ``push_force`` over one control step."""
        lo, hi = self.cfg.push_force
        g = self._generator
        force = lo + (hi - lo) * torch.rand(len(ids), generator=g)
        angle = 2 * torch.pi * torch.rand(len(ids), generator=g)
        dev_ids = ids.to(self.device)
        mass = self.sim.robot_mass()[dev_ids]
        dv = (force * self.sim.control_dt).to(self.device) / mass
        kick = torch.stack([torch.cos(angle).to(self.device) * dv, torch.sin(angle).to(self.device) * dv], -1)
        self.sim.base_lin_vel_w[dev_ids, :2] += kick

    # ------------------------------------------------------------------------------------------
    # observations, rewards, terminations
    # ------------------------------------------------------------------------------------------
    def _kinematics(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Roll/pitch/yaw and body-frame linear and angular velocity, NaN-free (computed once a step)."""
        sim = self.sim
        return (torch.nan_to_num(sim.rpy), torch.nan_to_num(sim.base_lin_vel_b), torch.nan_to_num(sim.base_ang_vel_b))

    def _observe(self, exploded: torch.Tensor, reset: bool = False, kin=None) -> dict:
        """All observation, reward and done tensors by key (camera frames are added outside)."""
        cfg, st, sim = self.cfg, self._state, self.sim
        n, dev = cfg.num_envs, self.device
        rpy, lin_vel, ang_vel = kin if kin is not None else self._kinematics()
        q = torch.nan_to_num(sim.joint_q)
        qd = torch.nan_to_num(sim.joint_qd)
        base_pos = torch.nan_to_num(sim.base_pos)
        foot_pos = torch.nan_to_num(sim.foot_pos)
        contact = sim.foot_contact if cfg.contact_sensors else torch.zeros(n, 4, dtype=torch.bool, device=dev)

        # One batched height query: trunk (1), feet (4), lookahead points (2 feet x 2 points per distance).
        distances = (cfg.lookahead, *cfg.lookahead_sweep)
        pts = [base_pos[:, None, :2], foot_pos[..., :2]]
        pts += [lookahead_points(foot_pos[..., :2], rpy[:, 2], d).reshape(n, 4, 2) for d in distances]
        heights = sim.height(self._world_ids[:, None], torch.cat(pts, 1))
        ground = heights[:, 0:1]
        foot_ground = heights[:, 1:5]
        ahead = [terrain_ahead(heights[:, 5 + 4 * i: 9 + 4 * i].reshape(n, 2, 2), cfg.terrain_dead_band)
                 for i in range(len(distances))]

        dom = self._domain_in_force  # payload, COM x/y, friction
        ext = extrinsics(contact, dom[:, 0], dom[:, 1:3], sim.motor_strength, dom[:, 3], st["filtered_vel"])
        proprio = proprioception(rpy[:, :2], q - sim.default_joint_q, qd, st["prev_action"], st["command"])

        on_stairs = self._on_stairs
        if reset:  # a fresh episode has no reward and is not over: skip those terms (half the pass)
            reward = torch.zeros(n, device=dev)
            terms = {name: torch.zeros(n, device=dev) for name in self.reward_fn.names}
            terminated = torch.zeros(n, dtype=torch.bool, device=dev)
            cause = torch.zeros(n, dtype=torch.long, device=dev)
        else:
            ctx = RewardContext(command=st["command"], lin_vel=lin_vel, ang_vel=ang_vel, joint_q=q,
                                prev_joint_q=st["prev_joint_q"], joint_qd=qd, default_joint_q=sim.default_joint_q,
                                torque=sim.joint_torque, foot_vel=torch.nan_to_num(sim.foot_vel),
                                foot_contact=contact, on_stairs=on_stairs, downstairs=self._downstairs,
                                roll_pitch=rpy[:, :2], trunk_height=base_pos[:, 2] - ground[:, 0])
            reward, terms = self.reward_fn(ctx)
            cause = self._termination_cause(rpy, ctx.trunk_height, on_stairs, exploded)
            terminated = cause != 0
            reward = torch.where(exploded, torch.zeros_like(reward), reward)
        truncated = (st["step"] >= cfg.episode_length) & ~terminated
        st["episode_return"] += reward[:, None]

        out = {
            keys.PROPRIO: proprio,
            **({keys.PROPRIO_HISTORY: self._history.observe_reset(proprio) if reset else self._history.push(proprio)}
               if self._history is not None else {}),
            keys.COMMAND: st["command"].clone(),
            keys.EXTRINSICS: ext,
            keys.TERRAIN_NOW: terrain_now(foot_ground, cfg.terrain_dead_band),
            keys.TERRAIN_AHEAD: ahead[0],
            keys.IMITATION_MASK: self._imitation[:, None].clone(),
            keys.ROLL_PITCH: rpy[:, :2],
            keys.BASE_LIN_VEL: lin_vel,
            keys.BASE_ANG_VEL: ang_vel,
            keys.BASE_POS: base_pos,
            keys.ODOMETRY: st["odometry"].clone(),
            keys.JOINT_TORQUE: sim.joint_torque.clone(),
            keys.FOOT_CONTACT: contact,
            keys.TIME: (st["step"].float() * sim.control_dt)[:, None],
            keys.EPISODE_ID: st["episode_id"][:, None].clone(),
            keys.TERRAIN_HEIGHT: ground,
            keys.EXPLODED: exploded[:, None],
            keys.TERMINATION_CAUSE: cause[:, None],
            (keys.LOG, "episode_return"): st["episode_return"].clone(),
            (keys.LOG, "episode_length"): st["step"][:, None].clone(),
            (keys.LOG, "terrain_kind"): self._kind[:, None].clone(),
        }
        if cfg.lookahead_sweep:
            out[keys.TERRAIN_AHEAD_SWEEP] = torch.stack(ahead[1:], 1)
        for name, value in terms.items():
            out[(*keys.REWARD_TERMS, name)] = value[:, None]
        out[keys.REWARD] = reward[:, None]  # zero after a reset: kept so both passes share one layout
        out[keys.TERMINATED] = terminated[:, None]
        out[keys.TRUNCATED] = truncated[:, None]
        out[keys.DONE] = (terminated | truncated)[:, None]
        return out

    def _to_tensordict(self, out: dict) -> TensorDictBase:
        if self.cfg.camera is not None:
            out.update(self._camera_frames())
        # Built from nested dicts without TensorDict's per-key checks (a sixth of the cost of ~70
        # ``set`` calls, which showed in the per-step overhead): every value is ours, on the device
        # and batched [N, ...].
        nested: dict = {}
        for k, v in out.items():
            if isinstance(k, str):
                nested[k] = v
                continue
            node = nested
            for part in k[:-1]:
                node = node.setdefault(part, {})
            node[k[-1]] = v
        return TensorDict._new_unsafe(nested, batch_size=self.batch_size, device=self.device)

    def _termination_cause(self, rpy: torch.Tensor, height: torch.Tensor, on_stairs: torch.Tensor,
                           exploded: torch.Tensor) -> torch.Tensor:
        """The released termination rules as a bitmask per world (``keys.TERMINATION_CAUSES``), 0 if none."""
        t = self.cfg.terminations
        roll, pitch, yaw = rpy.unbind(-1)
        max_pitch = torch.where(on_stairs, t.max_pitch_stairs, t.max_pitch_flat)
        min_height = torch.where(on_stairs, t.min_height_stairs, t.min_height_flat)
        rules = [roll.abs() > t.max_roll, pitch.abs() > max_pitch, height < min_height,
                 on_stairs & (yaw.abs() > t.max_yaw_stairs)]
        if t.body_contact and self.cfg.contact_sensors:
            rules.append(self.sim.body_contact)
        else:
            rules.append(torch.zeros_like(exploded))
        rules.append(exploded)
        bits = torch.stack(rules, -1).long() << self._cause_shift
        return bits.sum(-1)

    def _camera_frames(self) -> dict:
        """Frames refresh at ``camera_rate``: re-render only when some world's camera clock ticks."""
        # One clock for the whole batch: every world gets a frame at the camera rate, so rendering
        # (far costlier than physics) happens at 15 Hz however the episodes are staggered.
        clock = int(self._steps_taken * self.sim.control_dt * self.cfg.camera_rate)
        fresh = clock != self._camera_clock or not self._frames
        if fresh:
            frames = self.sim.camera.render()
            self._frames = {k: v.to(self.device) for k, v in frames.items()}
            self._camera_clock = clock
        is_new = torch.full((self.cfg.num_envs,), fresh, dtype=torch.bool, device=self.device)
        return {keys.CAMERA_GRAY: self._frames["gray"].clone(), keys.CAMERA_DEPTH: self._frames["depth"].clone(),
                keys.CAMERA_IS_NEW: is_new[:, None]}


def _where_worlds(mask: torch.Tensor, new: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """``new`` in the worlds (leading dimension) where ``mask`` is true, ``old`` elsewhere."""
    return torch.where(mask.view(-1, *([1] * (new.dim() - 1))), new, old)
