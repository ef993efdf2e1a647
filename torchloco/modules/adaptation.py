"""The adaptation module ``g_0`` (RMA phase 2): ``z_t`` and ``gamma_t`` from proprioception alone.

=====================  ====================================  ==============================================
module                 in_keys                               out_keys
=====================  ====================================  ==============================================
``g_0``                ``keys.PROPRIO_HISTORY`` [.., L, 42]   ``keys.LATENT_Z`` [.., 8], ``keys.LATENT_GAMMA_NOW`` [.., 1]
=====================  ====================================  ==============================================

Released architecture: each of the ``L = 50`` observations is normalised and embedded by
``Linear(42, 32)``; three 1-D convolutions over time (``k=8, s=4``; ``k=5``; ``k=5``; 32 channels)
leave ``32 x 3 = 96`` values, and a ``Linear(96, 9)`` gives ``[z (8), gamma_t (1)]``. The output has no
activation: it regresses latents of any sign and scale.

Put it in front of a policy head with :func:`torchloco.modules.with_latent_producer`: the blind
policy then reads only ``PROPRIO`` and ``PROPRIO_HISTORY``. The lookahead head also reads
``LATENT_GAMMA_AHEAD``, which another producer (the vision module ``g_i``) writes.

The normaliser is the teacher's: :func:`copy_proprio_stats` copies the policy head's proprio
statistics and freezes them (the released DAgger trainer normalises the history with the expert's
running mean and variance), so ``g_0`` sees the inputs the teacher saw.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchloco import keys
from torchloco.configutil import dataclass_from
from torchloco.modules.mlp import get_activation
from torchloco.modules.normalizer import RunningNorm

CONVS = ((8, 4), (5, 1), (5, 1))
"""``(kernel, stride)`` of the released convolutions over time."""


@dataclass
class AdaptationConfig:
    """Sizes of ``g_0`` (``adaptation.model`` in ``conf/stage/adaptation.yaml``); defaults are the released ones."""

    history: int = 50
    """Observations read [control steps]; the convolutions need at least 40."""
    obs_dim: int = 42
    """Size of one base observation (``keys.PROPRIO``)."""
    embed_dim: int = 32
    """Per-step embedding and convolution channels."""
    z_dim: int = 8
    gamma_dim: int = 1
    activation: str = "leaky_relu"
    """Hidden activation (released: LeakyReLU, as the policy's)."""
    obs_clip: float = 10.0
    align_newest: bool = False
    """Let the strided convolution's windows end at the newest observation (True) rather than start at the
    oldest (False, the released layout: with ``history=50`` its windows skip the two newest steps)."""

    def __post_init__(self) -> None:
        for name in ("history", "obs_dim", "embed_dim", "z_dim", "gamma_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"adaptation.model.{name} = {value!r}; expected an integer >= 1")
        if not isinstance(self.align_newest, bool):
            raise ValueError(f"adaptation.model.align_newest = {self.align_newest!r}; expected true or false")
        if conv_length(self.history) < 1:
            raise ValueError(
                f"adaptation.model.history = {self.history}; the released convolutions "
                f"(kernel, stride) {CONVS} need at least {min_history()} observations"
            )
        get_activation(self.activation)

    @classmethod
    def from_mapping(cls, values: Any) -> "AdaptationConfig":
        return dataclass_from(cls, values, "adaptation.model")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def conv_length(history: int) -> int:
    """Time steps left after the convolutions for a history of ``history`` observations."""
    n = int(history)
    for k, s in CONVS:
        n = (n - k) // s + 1 if n >= k else 0
    return n


def used_length(history: int) -> int:
    """Observations the strided first convolution covers out of ``history`` (the rest fall between windows)."""
    k, s = CONVS[0]
    return (int(history) - k) // s * s + k


def min_history() -> int:
    n = 1
    while conv_length(n) < 1:
        n += 1
    return n


class AdaptationNet(nn.Module):
    """``history [..., L, D] -> (z [..., z_dim], gamma_t [..., gamma_dim])``."""

    def __init__(self, cfg: AdaptationConfig | None = None) -> None:
        super().__init__()
        c = cfg or AdaptationConfig()
        self.cfg = c
        act = get_activation(c.activation)
        self.norm = RunningNorm(c.obs_dim, clip=c.obs_clip)
        self.embed = nn.Sequential(nn.Linear(c.obs_dim, c.embed_dim), act())
        layers: list[nn.Module] = []
        for k, s in CONVS:
            layers += [nn.Conv1d(c.embed_dim, c.embed_dim, kernel_size=k, stride=s), act()]
        self.convs = nn.Sequential(*layers)
        self.out = nn.Linear(c.embed_dim * conv_length(c.history), c.z_dim + c.gamma_dim)
        self.in_shapes = [(c.history, c.obs_dim)]
        """Shape of each input after the batch dimensions (the exporter flattens and restores it)."""
        self.in_dims = [c.history * c.obs_dim]
        self._first = c.history - used_length(c.history) if c.align_newest else 0
        """First observation the windows read (0: the released layout, which leaves out the newest ones)."""

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        c = self.cfg
        if tuple(history.shape[-2:]) != (c.history, c.obs_dim):
            raise ValueError(
                f"g_0 was built for a history of shape ({c.history}, {c.obs_dim}), got "
                f"{tuple(history.shape[-2:])}: set env.proprio_history={c.history}"
            )
        lead = history.shape[:-2]
        history = history.reshape(-1, c.history, c.obs_dim)[:, self._first :]
        x = self.embed(self.norm(history))  # [B, L, E]
        x = self.convs(x.transpose(1, 2)).flatten(1)  # [B, E * L']
        out = self.out(x).reshape(*lead, c.z_dim + c.gamma_dim)
        return out[..., : c.z_dim], out[..., c.z_dim :]


def make_adaptation_module(cfg: AdaptationConfig | Any = None) -> TensorDictModule:
    """``g_0`` as a TensorDictModule: ``PROPRIO_HISTORY -> LATENT_Z, LATENT_GAMMA_NOW``."""
    net = AdaptationNet(AdaptationConfig.from_mapping(cfg) if cfg is not None else AdaptationConfig())
    return TensorDictModule(net, in_keys=[keys.PROPRIO_HISTORY], out_keys=[keys.LATENT_Z, keys.LATENT_GAMMA_NOW])


def adaptation_net(module: nn.Module) -> AdaptationNet:
    """The :class:`AdaptationNet` inside ``module`` (a TensorDictModule or a policy holding one)."""
    nets = [m for m in module.modules() if isinstance(m, AdaptationNet)]
    if len(nets) != 1:
        raise ValueError(f"expected exactly one adaptation network (g_0), found {len(nets)}")
    return nets[0]


@torch.no_grad()
def copy_proprio_stats(g0: nn.Module, head: nn.Module) -> None:
    """Give ``g_0``'s normaliser the policy head's ``PROPRIO`` statistics and freeze it."""
    from torchloco.modules.policy import find_actor_head

    net = adaptation_net(g0)
    body = find_actor_head(head).module.body
    if body.norm is None or body.normalized_indices != [0]:
        raise ValueError("the policy head does not normalise PROPRIO alone; cannot share its statistics with g_0")
    if body.norm.dim != net.norm.dim:
        raise ValueError(f"the policy head normalises {body.norm.dim} proprio values, g_0 reads {net.norm.dim}")
    net.norm.load_state_dict(body.norm.state_dict())
    net.norm.frozen = True


def deployable_policy(policy: nn.Module, g0: TensorDictModule, ahead_delta: nn.Module | None = None):
    """``policy``'s head behind ``g_0``: reads ``PROPRIO`` and ``PROPRIO_HISTORY`` (same weights as ``policy``).

    A lookahead head also needs ``gamma_{t+dt}``: pass ``ahead_delta`` (the teacher's ``delta``) to
    compute it from the privileged ``h_{t+dt}`` -- what the vision module replaces on a robot.
    """
    from tensordict.nn import TensorDictSequential

    from torchloco.modules.encoders import apply_delta
    from torchloco.modules.policy import with_latent_producer

    producer = g0
    if ahead_delta is not None:
        producer = TensorDictSequential(g0, apply_delta(ahead_delta, keys.TERRAIN_AHEAD, keys.LATENT_GAMMA_AHEAD))
    return with_latent_producer(policy, producer)
