"""Actors (blind and lookahead), the Gaussian action head and the critic.

Key layout
----------
===================  =============================================================  ======================
module               in_keys                                                        out_keys
===================  =============================================================  ======================
blind actor head     ``PROPRIO`` [42], ``LATENT_Z`` [8], ``LATENT_GAMMA_NOW`` [1]     ``LOC``, ``SCALE`` [12]
lookahead head       the above + ``LATENT_GAMMA_AHEAD`` [1]                          ``LOC``, ``SCALE`` [12]
policy               producer in_keys + head in_keys                                ``ACTION`` [12],
                                                                                    ``SAMPLE_LOG_PROB``
critic               ``PROPRIO``, ``EXTRINSICS``, ``TERRAIN_NOW``, ``TERRAIN_AHEAD``  ``STATE_VALUE`` [1]
                     (configurable, privileged)
===================  =============================================================  ======================

The actor head reads only ``PROPRIO`` and ``keys.LATENT_*``: whatever produces the latents (``mu``
and ``delta`` here, ``g_0`` or ``g_i`` later) is a separate module put in front of it
(:func:`with_latent_producer`). Only ``PROPRIO`` is normalised inside the head; latents are
learned quantities and enter as they are.

Distribution: a ``Normal`` (``IndependentNormal``, log-prob summed over the 12 joints) whose mean
is ``tanh`` of the MLP output and whose standard deviation is a learned, state-independent vector
with a floor -- as in the released code. We prefer it to ``TanhNormal`` because (1) it is what the
released hyperparameters (std 0.3, floor 0.2, entropy 0) were tuned for, (2) its entropy and KL are
closed-form (the adaptive-KL learning rate needs the KL), and (3) ``TanhNormal``'s log-probability
degenerates for actions near +-1, which joint targets often reach. Samples can leave [-1, 1]; the
environment clips actions to its action spec.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import InteractionType, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.modules.distributions import IndependentNormal

from torchloco import keys
from torchloco.modules.mlp import NormalizedMLP

BLIND_HEAD_KEYS = (keys.PROPRIO, keys.LATENT_Z, keys.LATENT_GAMMA_NOW)
"""in_keys of the blind actor head, in order."""
LOOKAHEAD_HEAD_KEYS = (keys.PROPRIO, keys.LATENT_Z, keys.LATENT_GAMMA_NOW, keys.LATENT_GAMMA_AHEAD)
"""in_keys of the lookahead actor head, in order."""


class GaussianHead(nn.Module):
    """MLP output ``[.., A]`` -> ``(loc, scale)`` of a diagonal Gaussian.

    ``loc = tanh(x)`` (or ``x`` when ``tanh_mean`` is False); ``scale = max(exp(log_std), min_std)``
    broadcast to ``loc``'s shape. The floor is applied with a straight-through clamp: the value
    never goes below ``min_std`` but the gradient still reaches ``log_std``; call :meth:`project_`
    after each optimiser step to keep the parameter itself above the floor (as the released code
    clamps its std after each update).

    Args:
        action_dim: number of action dimensions (12 joints).
        init_std: initial standard deviation (released: 0.3), in action units; one value or one per dimension.
        min_std: floor on the standard deviation (released: 0.2), in action units; one value or one per dimension.
        tanh_mean: squash the mean with ``tanh``.
    """

    def __init__(
        self,
        action_dim: int,
        init_std: float | Sequence[float] = 0.3,
        min_std: float | Sequence[float] = 0.2,
        tanh_mean: bool = True,
    ) -> None:
        super().__init__()
        init, floor = (torch.as_tensor(v, dtype=torch.float32).expand(action_dim).clone() for v in (init_std, min_std))
        if not bool(((0.0 < floor) & (floor <= init)).all()):
            raise ValueError(f"GaussianHead: need 0 < min_std <= init_std, got min_std={min_std}, init_std={init_std}")
        # Not saved with the weights: every construction path passes the floor from the model config.
        self.register_buffer("min_std", floor, persistent=False)
        self.tanh_mean = bool(tanh_mean)
        self.log_std = nn.Parameter(init.log())

    @property
    def std(self) -> torch.Tensor:
        """Current standard deviation (after the floor), ``[A]``."""
        s = self.log_std.exp()
        return s + (torch.maximum(s, self.min_std) - s).detach()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = torch.tanh(x) if self.tanh_mean else x
        return loc, self.std.expand_as(loc)

    @torch.no_grad()
    def project_(self) -> None:
        """Clamp the ``log_std`` parameter to ``>= log(min_std)`` in place."""
        self.log_std.copy_(torch.maximum(self.log_std, self.min_std.log()))


class ActorNet(nn.Module):
    """``(proprio, *latents) -> (loc, scale)``: normalised proprio + latents, MLP, Gaussian head."""

    def __init__(
        self,
        in_dims: Sequence[int],
        hidden: Sequence[int],
        action_dim: int,
        activation: str = "leaky_relu",
        normalize: Sequence[bool] | bool = True,
        clip: float = 10.0,
        init_std: float | Sequence[float] = 0.3,
        min_std: float | Sequence[float] = 0.2,
        tanh_mean: bool = True,
    ) -> None:
        super().__init__()
        self.body = NormalizedMLP(in_dims, hidden, action_dim, activation, normalize=normalize, clip=clip)
        self.head = GaussianHead(action_dim, init_std=init_std, min_std=min_std, tanh_mean=tanh_mean)

    def forward(self, *xs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(self.body(*xs))

    @property
    def normalized_indices(self) -> list[int]:
        return self.body.normalized_indices

    def update_stats(self, *xs: torch.Tensor | None) -> bool:
        return self.body.update_stats(*xs)


def make_actor_head(
    *,
    lookahead: bool,
    proprio_dim: int = 42,
    z_dim: int = 8,
    gamma_dim: int = 1,
    action_dim: int = 12,
    hidden: Sequence[int] = (128, 128),
    activation: str = "leaky_relu",
    clip: float = 10.0,
    init_std: float | Sequence[float] = 0.3,
    min_std: float | Sequence[float] = 0.2,
    tanh_mean: bool = True,
) -> TensorDictModule:
    """Actor head reading :data:`BLIND_HEAD_KEYS` (or :data:`LOOKAHEAD_HEAD_KEYS`) -> ``LOC``, ``SCALE``.

    Only ``PROPRIO`` is normalised.
    """
    in_keys = LOOKAHEAD_HEAD_KEYS if lookahead else BLIND_HEAD_KEYS
    in_dims = [proprio_dim, z_dim, gamma_dim] + ([gamma_dim] if lookahead else [])
    normalize = [True] + [False] * (len(in_dims) - 1)
    net = ActorNet(in_dims, hidden, action_dim, activation, normalize, clip, init_std, min_std, tanh_mean)
    return TensorDictModule(net, in_keys=list(in_keys), out_keys=[keys.LOC, keys.SCALE])


def make_policy(head: TensorDictModule, producer: TensorDictModule | None = None) -> ProbabilisticActor:
    """Stochastic policy ``producer -> head -> IndependentNormal`` writing ``ACTION`` and ``SAMPLE_LOG_PROB``.

    Outside a collector (or an ``set_exploration_type`` context) it returns the mean action
    (``InteractionType.DETERMINISTIC``); collectors sample (``RANDOM``).
    """
    module = TensorDictSequential(producer, head) if producer is not None else head
    return ProbabilisticActor(
        module,
        in_keys=[keys.LOC, keys.SCALE],
        out_keys=[keys.ACTION],
        distribution_class=IndependentNormal,
        return_log_prob=True,
        log_prob_key=keys.SAMPLE_LOG_PROB,
        default_interaction_type=InteractionType.DETERMINISTIC,
    )


def find_actor_head(policy: nn.Module) -> TensorDictModule:
    """The TensorDictModule wrapping the :class:`ActorNet` inside ``policy``."""
    heads = [m for m in policy.modules() if isinstance(m, TensorDictModule) and isinstance(m.module, ActorNet)]
    if len(heads) != 1:
        raise ValueError(f"find_actor_head: expected exactly one ActorNet head in the policy, found {len(heads)}")
    return heads[0]


def with_latent_producer(policy: nn.Module, producer: TensorDictModule | None) -> ProbabilisticActor:
    """A new policy sharing ``policy``'s head (same weights) with ``producer`` in front.

    E.g. ``with_latent_producer(blind_policy, adaptation_module)`` for deployment: the producer must
    write the head's latent in_keys (``LATENT_Z``, ``LATENT_GAMMA_NOW`` [, ``LATENT_GAMMA_AHEAD``]).
    """
    head = find_actor_head(policy)
    if producer is not None:
        missing = [k for k in head.in_keys if k != keys.PROPRIO and k not in producer.out_keys]
        if missing:
            raise ValueError(
                f"with_latent_producer: producer writes {producer.out_keys}, the head also needs {missing}"
            )
    return make_policy(head, producer)


CRITIC_INPUTS: dict[str, object] = {
    "proprio": keys.PROPRIO,
    "extrinsics": keys.EXTRINSICS,
    "h_t": keys.TERRAIN_NOW,
    "h_ahead": keys.TERRAIN_AHEAD,
    "command": keys.COMMAND,
    "base_lin_vel": keys.BASE_LIN_VEL,
}
"""Names usable in ``model.critic_inputs``, mapped to their keys."""


def make_critic(
    inputs: Sequence[str] = ("proprio", "extrinsics", "h_t", "h_ahead"),
    dims: dict[str, int] | None = None,
    hidden: Sequence[int] = (128, 128),
    activation: str = "leaky_relu",
    clip: float = 10.0,
) -> ValueOperator:
    """Critic ``V(inputs) -> STATE_VALUE [.., 1]``; every input is normalised.

    Args:
        inputs: names from :data:`CRITIC_INPUTS` (privileged inputs allowed: the critic is not deployed).
        dims: last-dim size of each input name.
    """
    dims = dict(dims or {})
    unknown = [n for n in inputs if n not in CRITIC_INPUTS]
    if unknown:
        raise ValueError(f"make_critic: unknown critic inputs {unknown}; expected names from {sorted(CRITIC_INPUTS)}")
    missing = [n for n in inputs if n not in dims]
    if missing:
        raise ValueError(f"make_critic: no dimension given for critic inputs {missing}")
    net = NormalizedMLP([dims[n] for n in inputs], hidden, 1, activation, normalize=True, clip=clip)
    return ValueOperator(net, in_keys=[CRITIC_INPUTS[n] for n in inputs], out_keys=[keys.STATE_VALUE])


def hidden_sizes(actor: ActorNet) -> list[int]:
    """The widths of ``actor``'s hidden layers, as its weights have them."""
    return [m.out_features for m in actor.body.mlp if isinstance(m, nn.Linear)][:-1]


def can_widen(blind: Sequence[int], lookahead: Sequence[int]) -> bool:
    """Whether a blind actor of hidden sizes ``blind`` can start a lookahead actor of ``lookahead``
    (:func:`init_lookahead_actor_from_blind`): the same depth, each layer at least as wide."""
    return len(blind) == len(lookahead) and all(int(d) >= int(s) for s, d in zip(blind, lookahead))


@torch.no_grad()
def init_lookahead_actor_from_blind(lookahead: ActorNet, blind: ActorNet) -> None:
    """Copy the blind actor ``blind`` into the lookahead actor ``lookahead`` so that it acts the same.

    The lookahead head reads ``[proprio, z, gamma_t, gamma_{t+dt}]``, the blind one the first three:
    the first layer's weights for ``gamma_{t+dt}`` (its last ``gamma_dim`` input columns) are set to
    zero and every other weight, the proprio normaliser's statistics and ``log_std`` are copied, so
    the new input starts out ignored and PPO begins from where the blind policy stands.

    A lookahead actor with wider hidden layers (the same depth; the paper's ``[256, 128]`` from the
    released ``[128, 128]``) is widened around the copy, function-preserving (Net2Net): the copied
    units read only what they read in the blind actor (zero weights from the new units and from
    ``gamma_{t+dt}``), the new units keep their fresh initialisation and read every input,
    ``gamma_{t+dt}`` included, and the next layer reads them through zero weights. The actor acts
    exactly as the blind one, and the gradient reaches the new units from the first update.

    Raises:
        ValueError: the two actors differ in anything but that input and wider hidden layers (depth,
            a narrower layer, proprio, latent or action sizes); the message names both shapes.
    """
    src, dst = blind.body, lookahead.body
    if len(dst.in_dims) != len(src.in_dims) + 1 or dst.in_dims[:-1] != src.in_dims:
        raise ValueError(
            f"init_lookahead_actor_from_blind: the lookahead actor reads inputs of sizes {dst.in_dims}, "
            f"expected the blind actor's {src.in_dims} plus gamma_ahead"
        )
    src_lin = [m for m in src.mlp if isinstance(m, nn.Linear)]
    dst_lin = [m for m in dst.mlp if isinstance(m, nn.Linear)]
    src_sizes, dst_sizes = hidden_sizes(blind), hidden_sizes(lookahead)
    if not can_widen(src_sizes, dst_sizes) or src_lin[-1].out_features != dst_lin[-1].out_features:
        raise ValueError(
            f"init_lookahead_actor_from_blind: the blind actor's hidden sizes are {src_sizes} "
            f"({src_lin[-1].out_features} actions), the lookahead actor's {dst_sizes} "
            f"({dst_lin[-1].out_features} actions); they must have the same depth and actions, each "
            "lookahead layer at least as wide, to copy the weights"
        )
    if [type(m) for m in src.mlp] != [type(m) for m in dst.mlp]:
        raise ValueError(
            "init_lookahead_actor_from_blind: the actors use different activations "
            f"({[type(m).__name__ for m in src.mlp]} vs {[type(m).__name__ for m in dst.mlp]})"
        )
    if blind.head.tanh_mean != lookahead.head.tanh_mean:
        raise ValueError(
            f"init_lookahead_actor_from_blind: tanh_mean is {blind.head.tanh_mean} in the blind actor, "
            f"{lookahead.head.tanh_mean} in the lookahead one"
        )
    if (src.norm is None) != (dst.norm is None):
        raise ValueError(
            "init_lookahead_actor_from_blind: one actor normalises its proprio input and the other does not"
        )
    for a, b in zip(src_lin, dst_lin):
        rows, cols = a.weight.shape
        b.weight[:rows].zero_()  # copied units: nothing from the new inputs (gamma_{t+dt}, the new units)
        b.weight[:rows, :cols].copy_(a.weight)
        b.bias[:rows].copy_(a.bias)
    if src.norm is not None:
        dst.norm.load_state_dict(src.norm.state_dict())
    lookahead.head.log_std.copy_(blind.head.log_std)
