"""The proprioceptive history ``keys.PROPRIO_HISTORY``: the last ``L`` base observations of each robot.

The adaptation module ``g_0`` reads it (``[N, L, 42]``, oldest first). It never mixes two episodes:
a world that resets starts its history again, filled with ``L`` copies of its first observation
(the released trainer keeps the teacher's normalised statistics, in which a zero row would be a
large, unphysical jump; a repeated first observation reads as "standing still so far"). Other
worlds' histories are untouched by a partial reset.

Every operation is in place on tensors of fixed address with no host synchronisation, so the
update runs inside the env's CUDA-graphed observation pass.
"""

from __future__ import annotations

import torch


class ProprioHistory:
    """A rolling ``[N, L, D]`` buffer of observations, restarted per world.

    Args:
        num_envs: robots ``N``.
        length: observations kept ``L`` (>= 1).
        dim: size ``D`` of one observation.
        device: where the buffer lives (the env's device).
    """

    def __init__(self, num_envs: int, length: int, dim: int, device: torch.device | str) -> None:
        if not isinstance(length, int) or isinstance(length, bool) or length < 1:
            raise ValueError(f"proprio history length = {length!r}; expected an integer >= 1")
        self.length = int(length)
        self.buffer = torch.zeros(num_envs, self.length, dim, device=device)
        """``[N, L, D]``, oldest first."""
        self.restart = torch.ones(num_envs, dtype=torch.bool, device=device)
        """Worlds whose next observation starts a new history (every world before the first reset)."""

    @property
    def state(self) -> list[torch.Tensor]:
        """The tensors written in place (for :class:`~torchloco.envs.graphed.GraphedPass`)."""
        return [self.buffer, self.restart]

    def mark_reset(self, mask: torch.Tensor) -> None:
        """Worlds where ``mask`` (``[N]`` bool) was reset: their next observation fills their history."""
        self.restart |= mask

    def push(self, obs: torch.Tensor) -> torch.Tensor:
        """Append ``obs`` (``[N, D]``, one step) and return a copy of the history ``[N, L, D]``.

        Worlds marked by :meth:`mark_reset` get ``L`` copies of ``obs`` instead.
        """
        shifted = torch.cat([self.buffer[:, 1:], obs[:, None]], 1)
        self._fill(obs, shifted)
        return self.buffer.clone()

    def observe_reset(self, obs: torch.Tensor) -> torch.Tensor:
        """The history after a reset (``obs`` is every world's fresh observation): restarted worlds get
        ``L`` copies of it, the others keep theirs. Returns a copy ``[N, L, D]``."""
        self._fill(obs, self.buffer)
        return self.buffer.clone()

    def _fill(self, obs: torch.Tensor, otherwise: torch.Tensor) -> None:
        fresh = obs[:, None].expand_as(self.buffer)
        self.buffer.copy_(torch.where(self.restart[:, None, None], fresh, otherwise))
        self.restart.zero_()
