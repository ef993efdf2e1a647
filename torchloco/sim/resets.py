"""Resets of a :class:`~torchloco.sim.simulator.Simulator`'s worlds: back to a standing start, the
other worlds bit-identical; by ids (host) or by a device mask (no host sync).

:class:`SimResets` is mixed into the simulator and works on its state views.
"""

from __future__ import annotations

import torch

import newton
from torchloco.sim.inplace import where_into
from torchloco.sim.math import yaw_to_quat
from torchloco.sim.world_ids import as_ids


class SimResets:
    """Resetting the simulator's worlds."""

    def start_pose(self, world_ids: torch.Tensor) -> torch.Tensor:
        """Trunk start position per world: above the terrain at the lane's origin [m], ``[M, 3]``."""
        ids = world_ids.to(self.device)
        xy = torch.zeros(len(ids), 2, device=self.device)
        z = self.height(ids, xy) + self.spec.start_height
        return torch.cat([xy, z[:, None]], dim=-1)

    def reset(
        self,
        world_ids,
        base_pos: torch.Tensor | None = None,
        yaw: torch.Tensor | None = None,
        joint_q: torch.Tensor | None = None,
    ) -> None:
        """Put the given worlds back to a standing start; all other worlds stay bit-identical.

        Defaults: trunk at :meth:`start_pose`, yaw 0, joints at the default pose, all velocities 0.
        """
        ids = as_ids(world_ids, self.num_worlds).to(self.device)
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
            raise ValueError(
                f"reset mask has shape {tuple(mask.shape)} and dtype {mask.dtype}; expected ({self.num_worlds},) bool"
            )
        mask = mask.to(self.device)
        m1 = mask[:, None]
        start_q, covered = self._start_coords()
        where_into(self._q_all, m1 & covered, start_q)
        where_into(self.joint_targets, m1, self.default_joint_q)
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
