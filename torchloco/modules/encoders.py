"""Privileged encoders: extrinsics encoder ``mu`` and the shared terrain encoder ``delta``.

=====================  ==============================  ===========================
module                 in_keys                         out_keys
=====================  ==============================  ===========================
``mu``                 ``keys.EXTRINSICS`` [.., 23]     ``keys.LATENT_Z`` [.., 8]
``delta`` (now)        ``keys.TERRAIN_NOW`` [.., 2]     ``keys.LATENT_GAMMA_NOW`` [.., 1]
``delta`` (ahead)      ``keys.TERRAIN_AHEAD`` [.., 2]   ``keys.LATENT_GAMMA_AHEAD`` [.., 1]
concat (optional)      z, gamma_t, gamma_ahead         ``keys.LATENT_ALL`` [.., 10]
=====================  ==============================  ===========================

Both ``delta`` modules wrap the *same* :class:`~torchloco.modules.mlp.NormalizedMLP` instance: one
set of weights (and one normaliser) for ``h_t`` and ``h_{t+dt}``, as in the method.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from torchloco import keys
from torchloco.modules.mlp import NormalizedMLP


MASK = "input_keep"
"""The name of a masked network's mask in its state dict (:class:`MaskedMLP`)."""


class MaskedMLP(NormalizedMLP):
    """A :class:`NormalizedMLP` of one input that never sees the input's values where ``keep`` is 0: they
    reach the MLP as 0 after the normaliser, the normaliser's running mean. A network trained with those
    values in (a policy's ``mu`` started from one that read them) so sees them held at their mean.

    The mask is a persistent buffer (``input_keep``), so a checkpoint or an export carries it: a policy
    trained blind to a part of ``e_t`` stays blind to it wherever it is loaded."""

    def __init__(self, keep: torch.Tensor, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if keep.shape != (self.in_dims[0],):
            raise ValueError(f"MaskedMLP: mask of shape {tuple(keep.shape)} for an input of {self.in_dims[0]} values")
        self.register_buffer(MASK, keep.float().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self._check((x,))
        return self.mlp((self.norm(x) if self.norm is not None else x) * self.input_keep)


def extrinsics_keep(ignores: Sequence[str], extrinsics_dim: int = 23) -> torch.Tensor:
    """``[extrinsics_dim]`` mask, 0 on the parts of ``e_t`` named in ``ignores`` (``keys.EXTRINSICS_PARTS``)."""
    unknown = [n for n in ignores if n not in keys.EXTRINSICS_PARTS]
    if unknown:
        raise ValueError(
            f"model.mu_ignores: unknown parts {unknown}; expected names from {list(keys.EXTRINSICS_PARTS)}"
        )
    if extrinsics_dim != 23:
        raise ValueError(f"model.mu_ignores needs the released 23-value e_t, got extrinsics_dim {extrinsics_dim}")
    keep = torch.ones(extrinsics_dim)
    for name in ignores:
        start, end = keys.EXTRINSICS_PARTS[name]
        keep[start:end] = 0.0
    return keep


def make_mu(
    extrinsics_dim: int = 23,
    hidden: Sequence[int] = (256, 128),
    z_dim: int = 8,
    activation: str = "leaky_relu",
    normalize: bool = True,
    clip: float = 10.0,
    ignores: Sequence[str] = (),
) -> TensorDictModule:
    """Extrinsics encoder ``z_t = mu(e_t)``: ``keys.EXTRINSICS`` -> ``keys.LATENT_Z``.

    ``ignores`` names parts of ``e_t`` (``keys.EXTRINSICS_PARTS``) that ``mu`` reads at their running mean:
    what no robot measures (the base velocity) then cannot shape ``z_t``, which ``g_0`` must estimate from
    proprioception."""
    if ignores:
        keep = extrinsics_keep(ignores, extrinsics_dim)
        net = MaskedMLP(keep, [extrinsics_dim], hidden, z_dim, activation, normalize=normalize, clip=clip)
    else:
        net = NormalizedMLP([extrinsics_dim], hidden, z_dim, activation, normalize=normalize, clip=clip)
    return TensorDictModule(net, in_keys=[keys.EXTRINSICS], out_keys=[keys.LATENT_Z])


def make_delta_net(
    terrain_dim: int = 2,
    hidden: Sequence[int] = (64, 16),
    gamma_dim: int = 1,
    activation: str = "leaky_relu",
    normalize: bool = True,
    clip: float = 10.0,
) -> NormalizedMLP:
    """The terrain encoder network ``delta``: ``h [.., 2] [m]`` -> ``gamma [.., 1]``."""
    return NormalizedMLP([terrain_dim], hidden, gamma_dim, activation, normalize=normalize, clip=clip)


def apply_delta(delta_net: nn.Module, in_key=keys.TERRAIN_NOW, out_key=keys.LATENT_GAMMA_NOW) -> TensorDictModule:
    """Wrap the shared ``delta_net`` as a TensorDictModule reading ``in_key`` and writing ``out_key``."""
    return TensorDictModule(delta_net, in_keys=[in_key], out_keys=[out_key])


class ConcatLatent(nn.Module):
    """``[z (8), gamma_t (1), gamma_{t+dt} (1)] -> latent (10)``: the target of ``g_0`` and ``g_i``."""

    def forward(self, z: torch.Tensor, gamma_now: torch.Tensor, gamma_ahead: torch.Tensor) -> torch.Tensor:
        return torch.cat([z, gamma_now, gamma_ahead], -1)


def make_latent_encoder(
    mu: TensorDictModule,
    delta_net: nn.Module,
    *,
    lookahead: bool,
    with_all: bool | None = None,
) -> TensorDictSequential:
    """The privileged latent producer put in front of a policy head.

    Args:
        mu: the extrinsics encoder (:func:`make_mu`).
        delta_net: the shared terrain network (:func:`make_delta_net`).
        lookahead: also write ``keys.LATENT_GAMMA_AHEAD = delta(keys.TERRAIN_AHEAD)``.
        with_all: also write ``keys.LATENT_ALL`` (defaults to ``lookahead``; needs ``lookahead``).
    """
    with_all = lookahead if with_all is None else with_all
    if with_all and not lookahead:
        raise ValueError("make_latent_encoder: with_all=True needs lookahead=True (gamma_ahead is part of LATENT_ALL)")
    parts: list[TensorDictModule] = [mu, apply_delta(delta_net, keys.TERRAIN_NOW, keys.LATENT_GAMMA_NOW)]
    if lookahead:
        parts.append(apply_delta(delta_net, keys.TERRAIN_AHEAD, keys.LATENT_GAMMA_AHEAD))
    if with_all:
        parts.append(
            TensorDictModule(
                ConcatLatent(),
                in_keys=[keys.LATENT_Z, keys.LATENT_GAMMA_NOW, keys.LATENT_GAMMA_AHEAD],
                out_keys=[keys.LATENT_ALL],
            )
        )
    return TensorDictSequential(*parts)
