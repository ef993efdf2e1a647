"""Interval events of one env: command resampling, domain randomisation and pushes on per-world timers,
acted on in batches so that a control step never waits for the device.

Friction and mass changes make MuJoCo Warp refresh constants for every world (about 1 ms and 90 ms
at 256 worlds on one core): they are collected and applied every so many control steps. The
extrinsics always report the values in force, so observations and physics agree.

The env is typed by its base class here: naming :class:`~torchloco.envs.locomotion.LocomotionEnv`
would import it back (an import cycle).
"""

from __future__ import annotations

import logging
from copy import deepcopy

import torch
from torchrl.envs import EnvBase

from torchloco.envs.commands import next_resample, sample_commands
from torchloco.envs.reset_draws import randomisation_period
from torchloco.sim.randomization import sample_domain

log = logging.getLogger("torchloco.envs.locomotion")
FRICTION_EVERY = 10
"""Control steps between two batches of events (and friction updates)."""
INERTIAL_EVERY = 100
"""Control steps between two mass / inertia updates."""


class IntervalEvents:
    """The timers of ``env``'s worlds and what happens when they run out."""

    def __init__(self, env: EnvBase):
        n, dev = env.cfg.num_envs, env.device
        self.env = env
        # Timers in one tensor (one decrement a step): command resampling, randomisation, pushes.
        self.timers = torch.zeros(3, n, dtype=torch.long, device=dev)
        self.timers[2] = env.cfg.push_every
        self.steps_taken = 0
        """Control steps since the env was built (the camera's clock reads it too)."""
        self.friction_pending = torch.zeros(n, dtype=torch.bool)
        self.inertial_pending = torch.zeros(n, dtype=torch.bool)
        self._pending = None  # DomainParams for all worlds, drawn but not yet applied

    def tick(self) -> None:
        """Count down the command, randomisation and push timers; act on them every ``FRICTION_EVERY`` steps."""
        self.timers -= 1
        self.steps_taken += 1
        if self.steps_taken % FRICTION_EVERY == 0:
            self.run_due()

    def run_due(self) -> None:
        """Commands, randomisation, pushes and explosion warnings for the worlds that are due.

        Batched every ``FRICTION_EVERY`` control steps so that a step never waits for the device: a
        world due since k steps gets its next period shortened by k, so the mean periods are kept.
        """
        env = self.env
        st, cfg, timers = env._state, env.cfg, self.timers
        due = torch.cat(
            [
                timers <= 0,
                (timers[2:3] <= 0) & (st["command"][None, :, 0] < 0.15),
                env._exploded_seen[None],
                env._reset_since[None],
            ]
        )
        rows, ids = due.nonzero().cpu().unbind(-1)  # the one host synchronisation of this step
        cmd_ids, rand_ids, timer_ids, push_ids, boom, were_reset = (ids[rows == r] for r in range(6))
        if len(were_reset):
            env.resets.renew_draws(were_reset)
        if len(cmd_ids):
            self.new_commands(cmd_ids)
        if len(rand_ids):
            dev_ids = rand_ids.to(env.device)
            if cfg.randomization.enabled:
                self.randomize(rand_ids)
            st["rand_timer"][dev_ids] += randomisation_period(cfg.randomize_every, len(rand_ids), env._generator).to(
                env.device
            )
        if len(timer_ids):
            st["push_timer"][timer_ids.to(env.device)] += cfg.push_every
        if len(push_ids) and cfg.push_force[1] > 0:
            self.push(push_ids)
        if len(boom):
            log.warning("worlds %s exploded (non-finite or too fast): terminated", boom.tolist()[:16])
            env._exploded_seen.zero_()
        self.flush(friction=True, inertial=self.steps_taken % INERTIAL_EVERY == 0)
        if env.terrain_curriculum.grading and self.steps_taken % 1000 == 0:
            log.info("curriculum: %s", env.terrain_curriculum.level_summary())

    def push(self, ids: torch.Tensor) -> None:
        """Kick worlds ``ids`` in a random horizontal direction: the impulse of ``push_force`` over one control step."""
        env = self.env
        lo, hi = env.cfg.push_force
        g, dev = env._generator, env.device
        force = lo + (hi - lo) * torch.rand(len(ids), generator=g)
        angle = 2 * torch.pi * torch.rand(len(ids), generator=g)
        dev_ids = ids.to(dev)
        mass = env.sim.robot_mass()[dev_ids]
        dv = (force * env.sim.control_dt).to(dev) / mass
        kick = torch.stack([torch.cos(angle).to(dev) * dv, torch.sin(angle).to(dev) * dv], -1)
        env.sim.base_lin_vel_w[dev_ids, :2] += kick

    def new_commands(self, ids: torch.Tensor) -> None:
        """New commands for worlds ``ids`` (CPU) mid-episode; the period is added to the timer (a late
        resample keeps the mean period). Ids, commands and periods travel to the device in one copy."""
        env = self.env
        cfg, st, g = env.cfg, env._state, env._generator
        cmd = sample_commands(cfg.commands, env._on_stairs_cpu(ids), g)
        period = next_resample(cfg.commands, len(ids), g, "cpu")[:, None].float()
        packed = torch.cat([ids[:, None].float(), cmd, period], -1).to(env.device)
        dev_ids = packed[:, 0].long()
        st["command"][dev_ids] = packed[:, 1:5]
        st["cmd_timer"][dev_ids] += packed[:, 5].long()

    def randomize(self, ids: torch.Tensor) -> None:
        """Draw new physics for worlds ``ids``: gains apply now, friction and masses in batches."""
        env = self.env
        params = sample_domain(
            env.cfg.randomization, len(ids), env.num_joints, env._generator, env.sim.spec.kp, env.sim.spec.kd
        )
        env.sim.set_gains(ids, params.kp, params.kd, params.motor_strength)
        self.queue_physics(ids, params)

    def queue_physics(self, ids: torch.Tensor, params) -> None:
        """Friction, payload and COM drawn for worlds ``ids``, applied at the next :meth:`flush`."""
        if self._pending is None:  # friction, payload and COM of every world, applied at the next flush
            self._pending = deepcopy(self.env.sim.domain)
        self._pending.assign(ids, params)
        self.friction_pending[ids] = True
        self.inertial_pending[ids] = self.env.cfg.randomization.enabled

    def flush(self, friction: bool, inertial: bool) -> None:
        """Apply the queued friction (``friction``) and masses (``inertial``) to the simulator."""
        sim, changed = self.env.sim, False
        if friction and self.friction_pending.any():
            ids = self.friction_pending.nonzero().flatten()
            sim.apply_friction(ids, self._pending.friction[ids])
            self.friction_pending[:] = False
            changed = True
        if inertial and self.inertial_pending.any():
            ids = self.inertial_pending.nonzero().flatten()
            sim.apply_inertial(ids, self._pending.payload[ids], self._pending.com_offset[ids])
            self.inertial_pending[:] = False
            changed = True
        if changed:
            self.env._refresh_domain()
