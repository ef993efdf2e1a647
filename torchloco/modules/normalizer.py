"""Running mean / standard-deviation observation normaliser.

The released CMS code normalises every observation with running statistics and clips the result
at +-10. Here the normaliser lives *inside* the network that consumes the observation, so an
exported policy carries its statistics, and they are saved in ``state_dict`` (buffers ``mean``,
``var``, ``count``).

Statistics change only through an explicit :meth:`RunningNorm.update` call, and only while the
module is in training mode and not frozen. ``forward`` never changes them: PPO evaluates the
policy many times on the same batch, and the log-probabilities must be computed with the same
statistics that produced the actions (the trainer updates the statistics once per iteration,
after the PPO epochs, from the batch just collected).
"""

from __future__ import annotations

import torch
from torch import nn


class RunningNorm(nn.Module):
    """``y = clip((x - mean) / sqrt(var + eps), -clip, clip)`` with running ``mean`` and ``var``.

    Args:
        dim: size of the last dimension of ``x``.
        clip: symmetric bound on the normalised value (released: 10).
        eps: added to the variance before the square root (units of ``x`` squared).
    """

    mean: torch.Tensor
    """Running mean of each feature, ``[dim]``."""
    var: torch.Tensor
    """Running (population) variance of each feature, ``[dim]``."""
    count: torch.Tensor
    """Number of samples seen so far (float64 scalar; 0 means identity statistics)."""

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8) -> None:
        super().__init__()
        if dim <= 0:
            raise ValueError(f"RunningNorm: dim must be positive, got {dim}")
        if clip <= 0:
            raise ValueError(f"RunningNorm: clip must be positive, got {clip}")
        self.dim = int(dim)
        self.clip = float(clip)
        self.eps = float(eps)
        self.frozen = False
        """When True, :meth:`update` is a no-op even in training mode (set by ``freeze``)."""
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.dim:
            raise ValueError(f"RunningNorm: expected last dim {self.dim}, got shape {tuple(x.shape)}")
        y = (x - self.mean) / torch.sqrt(self.var + self.eps)
        return y.clamp(-self.clip, self.clip)

    @property
    def updating(self) -> bool:
        """Whether :meth:`update` would change the statistics now."""
        return self.training and not self.frozen

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> bool:
        """Merge the samples ``x [..., dim]`` into the statistics (Chan's parallel formula).

        Returns True if the statistics changed (training mode, not frozen, non-empty ``x``).
        Non-finite rows are ignored.
        """
        if not self.updating:
            return False
        if x.shape[-1] != self.dim:
            raise ValueError(f"RunningNorm.update: expected last dim {self.dim}, got shape {tuple(x.shape)}")
        x = x.detach().reshape(-1, self.dim).to(self.mean.dtype)
        x = x[torch.isfinite(x).all(-1)]
        n_b = x.shape[0]
        if n_b == 0:
            return False
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        n_a = self.count.item()
        total = n_a + n_b
        delta = batch_mean - self.mean
        new_mean = self.mean + delta * (n_b / total)
        m2 = self.var * n_a + batch_var * n_b + delta.pow(2) * (n_a * n_b / total)
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total)
        self.count.fill_(total)
        return True

    def extra_repr(self) -> str:
        return f"dim={self.dim}, clip={self.clip}, count={int(self.count.item())}, frozen={self.frozen}"
