"""Plain MLPs and an MLP with an observation normaliser in front."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchloco.modules.normalizer import RunningNorm

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "leaky_relu": nn.LeakyReLU,
    "elu": nn.ELU,
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
}
"""Activation names accepted in the model config."""


def get_activation(name: str) -> type[nn.Module]:
    """Return the activation class called ``name`` (see :data:`ACTIVATIONS`)."""
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}") from None


def build_mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str = "leaky_relu") -> nn.Sequential:
    """``Linear(in, h0) - act - ... - Linear(h_last, out)``, no activation after the last layer."""
    if in_dim <= 0 or out_dim <= 0 or any(int(h) <= 0 for h in hidden):
        raise ValueError(f"build_mlp: sizes must be positive, got in={in_dim}, hidden={list(hidden)}, out={out_dim}")
    act = get_activation(activation)
    layers: list[nn.Module] = []
    prev = int(in_dim)
    for h in hidden:
        layers += [nn.Linear(prev, int(h)), act()]
        prev = int(h)
    layers.append(nn.Linear(prev, int(out_dim)))
    return nn.Sequential(*layers)


class NormalizedMLP(nn.Module):
    """``mlp(cat(x_0, ..., x_k))`` where the inputs flagged in ``normalize`` first go through one
    :class:`RunningNorm` (over their concatenation).

    Args:
        in_dims: last-dim size of each positional input, in order.
        hidden: hidden layer sizes.
        out_dim: output size.
        activation: name from :data:`ACTIVATIONS`.
        normalize: one flag per input (or one bool for all): which inputs are raw observations to
            normalise. Learned latents (``z``, ``gamma``) are usually not normalised.
        clip: normaliser clip (released: 10).
    """

    def __init__(
        self,
        in_dims: Sequence[int],
        hidden: Sequence[int],
        out_dim: int,
        activation: str = "leaky_relu",
        normalize: bool | Sequence[bool] = True,
        clip: float = 10.0,
    ) -> None:
        super().__init__()
        self.in_dims = [int(d) for d in in_dims]
        if not self.in_dims:
            raise ValueError("NormalizedMLP: needs at least one input")
        flags = [bool(normalize)] * len(self.in_dims) if isinstance(normalize, bool) else [bool(f) for f in normalize]
        if len(flags) != len(self.in_dims):
            raise ValueError(f"NormalizedMLP: {len(flags)} normalize flags for {len(self.in_dims)} inputs")
        self.normalize = flags
        self._norm_idx = [i for i, f in enumerate(flags) if f]
        norm_dim = sum(self.in_dims[i] for i in self._norm_idx)
        self.norm = RunningNorm(norm_dim, clip=clip) if norm_dim else None
        self.mlp = build_mlp(sum(self.in_dims), hidden, out_dim, activation)

    @property
    def normalized_indices(self) -> list[int]:
        """Positions of the inputs that go through the normaliser."""
        return list(self._norm_idx)

    def _check(self, xs: Sequence[torch.Tensor | None]) -> None:
        if len(xs) != len(self.in_dims):
            raise ValueError(f"NormalizedMLP: expected {len(self.in_dims)} inputs, got {len(xs)}")
        for i, (x, d) in enumerate(zip(xs, self.in_dims)):
            if x is not None and x.shape[-1] != d:
                raise ValueError(f"NormalizedMLP: input {i} has last dim {x.shape[-1]}, expected {d}")

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        self._check(xs)
        parts = list(xs)
        if self.norm is not None:
            normed = self.norm(torch.cat([xs[i] for i in self._norm_idx], -1))
            chunks = normed.split([self.in_dims[i] for i in self._norm_idx], -1)
            for i, c in zip(self._norm_idx, chunks):
                parts[i] = c
        return self.mlp(torch.cat(parts, -1) if len(parts) > 1 else parts[0])

    @torch.no_grad()
    def update_stats(self, *xs: torch.Tensor | None) -> bool:
        """Feed the normalised inputs' samples to the normaliser (see :meth:`RunningNorm.update`).

        Inputs that are not normalised may be passed as ``None``."""
        if self.norm is None:
            return False
        self._check(xs)
        if any(xs[i] is None for i in self._norm_idx):
            raise ValueError(f"NormalizedMLP.update_stats: inputs {self._norm_idx} are normalised and must be given")
        return self.norm.update(torch.cat([xs[i] for i in self._norm_idx], -1))
