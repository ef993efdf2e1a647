"""Resetting worlds of one env, and the fast path that resets the done ones after a step.

TorchRL's generic ``maybe_reset`` checks the done flags several times over (each a host sync) and
merges the fresh observations key by key through TensorDict; on a GPU at thousands of envs that cost
more than the physics. :meth:`Resets.maybe_reset` does it with one sync to find the done worlds (none
at all on CUDA, where a device mask resets them), the reset pass (one CUDA graph) and one ``where``
per key (per dtype when both passes were replayed from graphs). A reset reads each world's draws from
:class:`~torchloco.envs.reset_draws.ResetDraws`; the host renews them when it next synchronises anyway.

The env is typed by its base class here: naming :class:`~torchloco.envs.locomotion.LocomotionEnv`
would import it back (an import cycle).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from torchloco import keys
from torchloco.sim.inplace import where_into


def where_worlds(mask: torch.Tensor, new: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """``new`` in the worlds (leading dimension) where ``mask`` is true, ``old`` elsewhere."""
    return torch.where(mask.view(-1, *([1] * (new.dim() - 1))), new, old)


class Resets:
    """The reset paths of ``env``: by ids on the host, by a device mask, and after a step."""

    def __init__(self, env: EnvBase):
        self.env = env
        self._layouts_match: bool | None = None

    def maybe_reset(self, tensordict: TensorDictBase, done: torch.Tensor) -> TensorDictBase:
        """Reset the worlds where ``done`` and merge their fresh observations into ``tensordict``."""
        env = self.env
        mask = done.reshape(-1)
        if self.on_device():
            # Runs every step, done robots or not: asking the GPU whether any is done costs more.
            env._sync_cached()
            self.reset_masked(mask)
            fresh = env._reset_pass_graph()
            fresh.pop(keys.REWARD)
        else:
            ids = mask.nonzero().flatten().cpu()
            if not len(ids):
                return tensordict
            fresh = self.reset_and_observe(ids)
        for key, value in self._merged(tensordict, mask, fresh).items():
            tensordict.set(key, value)
        if env.cfg.camera is not None:
            for key, value in env._camera_frames().items():
                old = tensordict.get(key, None)
                tensordict.set(key, value if old is None else where_worlds(mask, value, old))
        return tensordict

    def _merged(self, tensordict: TensorDictBase, mask: torch.Tensor, fresh: dict) -> dict:
        """``fresh`` in the worlds where ``mask``, ``tensordict``'s values elsewhere.

        When ``tensordict`` still holds what the last step handed out and both passes were replayed
        from CUDA graphs, the merge runs on their packed buffers (one ``where`` per dtype, not one
        per key).
        """
        env = self.env
        step, reset = env._step_pass_graph, env._reset_pass_graph
        if (
            step.last_packed is not None
            and reset.last_packed is not None
            and self._same_layouts()
            and all(tensordict.get(k, None) is env._handed_out.get(k) for k in fresh)
        ):
            merged = reset.merge_where(mask, reset.last_packed, step.last_packed)
            return {k: merged[k] for k in fresh}
        out = {}
        for key, value in fresh.items():
            old = tensordict.get(key, None)
            out[key] = value if old is None else where_worlds(mask, value, old)
        return out

    def _same_layouts(self) -> bool:
        if self._layouts_match is None:
            env = self.env
            self._layouts_match = env._step_pass_graph.signature == env._reset_pass_graph.signature
        return self._layouts_match

    def on_device(self) -> bool:
        """Whether resets can skip the host: not when some world needs new terrain or an episode grade."""
        env = self.env
        on_device = env.device.type == "cuda" if env.device_reset is None else env.device_reset
        if not on_device or bool(env.terrain_curriculum.stale.any()):  # a CPU tensor: no sync
            return False
        return not env.terrain_curriculum.grading

    def reset_and_observe(self, ids: torch.Tensor, everything: bool = False) -> dict:
        """Reset worlds ``ids`` (CPU) and return every world's observations (the reset pass)."""
        env = self.env
        env._sync_cached()  # terrain or physics may have been changed on the simulator from outside
        if len(ids):
            self.reset_worlds(ids, everything)  # refreshes the device copies of what it changes itself
        fresh = env._reset_pass_graph()
        fresh.pop(keys.REWARD)  # zero, and not an observation
        return fresh

    def reset_worlds(self, ids: torch.Tensor, everything: bool = False) -> None:
        """Reset worlds ``ids`` (CPU): new terrain where it is due, then :meth:`reset_masked`.

        ``everything``: a reset of the whole env (no ``"_reset"`` mask) also applies every world's new
        friction and masses at once; partial resets leave that to the next periodic flush, whichever
        path (host or device mask) they take.
        """
        env = self.env
        env.terrain_curriculum.grade(ids)
        renewed = env.terrain_curriculum.renew_due(ids)
        if len(renewed):
            env._refresh_terrain_flags()
            env._draws.draw(renewed, env._on_stairs_cpu(renewed), env._generator)  # commands follow the new terrain
        mask = torch.zeros(env.cfg.num_envs, dtype=torch.bool, device=env.device)
        self.reset_masked(mask.index_fill_(0, ids.to(env.device), True))
        if everything:  # a full reset starts every world with its own physics at once
            self.renew_draws(ids)
            env.events.flush(friction=True, inertial=True)

    def reset_masked(self, mask: torch.Tensor) -> None:
        """Reset the worlds where ``mask`` (``[N]`` bool, device) is true, from their reset draws.

        Device operations only, all in place: no host sync. The host's part (recording the physics
        drawn, applying friction and masses, drawing the next rows) follows in :meth:`renew_draws`.
        """
        env = self.env
        cfg, st, sim, draws = env.cfg, env._state, env.sim, env._draws
        m1 = mask[:, None]
        sim.reset_where(mask)
        sim.set_gains_where(mask, draws.column("kp"), draws.column("kd"), draws.column("motor_strength"))
        where_into(st["command"], m1, draws.column("command"))
        where_into(st["cmd_timer"], mask, draws.column("cmd_period")[:, 0].long())
        where_into(st["rand_timer"], mask, draws.column("rand_period")[:, 0].long())
        st["push_timer"].masked_fill_(mask, cfg.push_every)
        for name in ("prev_action", "filtered_vel", "odometry", "cmd_odometry", "step", "episode_return"):
            st[name].masked_fill_(mask.view(-1, *([1] * (st[name].dim() - 1))), 0)
        st["action_queue"].masked_fill_(m1[None], 0)
        where_into(st["prev_joint_q"], m1, sim.default_joint_q)
        # Episode numbers in world order, counted on the device.
        k = env._episode_counter + torch.cumsum(mask, 0) - 1
        where_into(st["episode_id"], mask, cfg.episode_id_offset + cfg.episode_id_stride * k)
        env._episode_counter += mask.sum()
        env._reset_since |= mask
        if env._history is not None:
            env._history.mark_reset(mask)

    def renew_draws(self, ids: torch.Tensor) -> None:
        """Host side of the resets of worlds ``ids`` (CPU; every world reset since the last call): record
        the physics they drew, queue their friction and masses for the next flush, draw their next rows."""
        env = self.env
        dom = env._draws.domain(ids)
        env.sim.record_gains(ids, dom.kp, dom.kd, dom.motor_strength)
        env.events.queue_physics(ids, dom)
        env._draws.draw(ids, env._on_stairs_cpu(ids), env._generator)
        env._reset_since.zero_()  # callers pass every world reset since the last renewal
