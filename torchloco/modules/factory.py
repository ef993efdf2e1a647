"""Build the stage's networks from a config (Hydra ``conf/model/*.yaml``, a dict or :class:`ModelConfig`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor, ValueOperator

from torchloco.modules.encoders import make_delta_net, make_latent_encoder, make_mu
from torchloco.modules.freeze import freeze
from torchloco.modules.policy import make_actor_head, make_critic, make_policy
from torchloco.configutil import dataclass_from


@dataclass
class ModelConfig:
    """Network sizes; defaults are the released code's (``conf/model/released.yaml``)."""

    proprio_dim: int = 42
    """Base observation size (``keys.PROPRIO``)."""
    extrinsics_dim: int = 23
    """``e_t`` size (``keys.EXTRINSICS``)."""
    terrain_dim: int = 2
    """``h_t`` / ``h_{t+dt}`` size."""
    action_dim: int = 12
    z_dim: int = 8
    gamma_dim: int = 1
    activation: str = "leaky_relu"
    mu_hidden: list[int] = field(default_factory=lambda: [256, 128])
    mu_ignores: list[str] = field(default_factory=list)
    """Parts of ``e_t`` that ``mu`` reads at their running mean (names in ``keys.EXTRINSICS_PARTS``; released:
    none). The critic still reads all of ``e_t``."""
    delta_hidden: list[int] = field(default_factory=lambda: [64, 16])
    actor_hidden: list[int] = field(default_factory=lambda: [128, 128])
    """Blind actor ``pi_blind`` hidden sizes."""
    lookahead_actor_hidden: list[int] = field(default_factory=lambda: [128, 128])
    """Lookahead actor ``pi`` hidden sizes (paper: [256, 128])."""
    critic_hidden: list[int] = field(default_factory=lambda: [128, 128])
    critic_inputs: list[str] = field(default_factory=lambda: ["proprio", "extrinsics", "h_t", "h_ahead"])
    """Names from ``torchloco.modules.policy.CRITIC_INPUTS``."""
    init_std: float | list[float] = 0.3
    """Initial action standard deviation, per unit action at ``std_reference_scale`` (or one value per joint)."""
    min_std: float | list[float] = 0.2
    """Floor on the action standard deviation, in the same units."""
    std_reference_scale: float | None = 0.45
    """[rad] The action scale ``init_std`` and ``min_std`` were tuned for (released: 0.45 on every joint).
    The trainer divides them per joint by ``env.action_scale / std_reference_scale`` (:func:`resolve_action_std`),
    so the exploration noise in radians stays the released one whatever the scale; ``None``: action units as given."""
    tanh_mean: bool = True
    obs_clip: float = 10.0
    """Normalised observations are clipped to +-obs_clip."""
    normalize_privileged: bool = True
    """Normalise ``e_t`` and ``h`` in front of ``mu`` and ``delta`` (the released code normalises every observation)."""

    def input_dims(self) -> dict[str, int]:
        """Last-dim size of each named input (critic input names)."""
        return {
            "proprio": self.proprio_dim,
            "extrinsics": self.extrinsics_dim,
            "h_t": self.terrain_dim,
            "h_ahead": self.terrain_dim,
            "command": 4,
            "base_lin_vel": 3,
        }


def model_config(cfg: Any) -> ModelConfig:
    """Turn a ``ModelConfig``, a mapping or an OmegaConf node into a :class:`ModelConfig`.

    Unknown keys raise (a typo would otherwise silently keep a default); ``name`` is ignored.
    """
    return dataclass_from(ModelConfig, cfg, "model config", ignore=("name",), sequences=list)


def resolve_action_std(cfg: Any, joint_scale: list[float]) -> dict:
    """The model config (as a dict) with ``init_std`` / ``min_std`` per joint for actions of ``joint_scale`` [rad]
    per unit: ``value * std_reference_scale / scale``, then ``std_reference_scale`` = None (resolved).

    At (0.45, 0.8, 0.8) rad the thigh and calf get a floor of 0.2 * 0.45 / 0.8 = 0.11 units (the released
    0.09 rad); a 0.2-unit floor there (0.16 rad) gave a policy that walked only with the noise on
    (docs/blind.md#what-an-action-means)."""
    c = model_config(cfg)
    out = dataclasses.asdict(c)
    if c.std_reference_scale is None:
        return out
    if len(joint_scale) != c.action_dim:
        raise ValueError(f"resolve_action_std: {len(joint_scale)} joint scales for action_dim {c.action_dim}")
    for key in ("init_std", "min_std"):
        value = getattr(c, key)
        values = value if isinstance(value, list) else [value] * c.action_dim
        out[key] = [float(v) * c.std_reference_scale / s for v, s in zip(values, joint_scale)]
    out["std_reference_scale"] = None
    return out


@dataclass
class Models:
    """Everything one PPO stage trains or uses."""

    mu: TensorDictModule
    """Extrinsics encoder ``EXTRINSICS -> LATENT_Z``."""
    delta: nn.Module
    """The shared terrain network (``NormalizedMLP``), used on ``h_t`` and ``h_{t+dt}``."""
    encoder: TensorDictSequential
    """Latent producer in front of the head: mu and delta as TensorDictModules."""
    head: TensorDictModule
    """Actor head ``PROPRIO, LATENT_* -> LOC, SCALE``."""
    policy: ProbabilisticActor
    """``encoder -> head -> IndependentNormal``: writes ``ACTION`` and ``SAMPLE_LOG_PROB``."""
    value: ValueOperator
    """Critic ``-> STATE_VALUE``."""
    lookahead: bool
    """True for the lookahead stage (head reads ``LATENT_GAMMA_AHEAD``)."""

    def encoders_state_dict(self) -> dict[str, Any]:
        """Weights and normaliser statistics of ``mu`` and ``delta`` (what the lookahead stage inherits)."""
        return {"mu": self.mu.state_dict(), "delta": self.delta.state_dict()}

    def load_encoders_state_dict(self, state: Mapping[str, Any]) -> None:
        """Load what :meth:`encoders_state_dict` returned."""
        missing = [k for k in ("mu", "delta") if k not in state]
        if missing:
            raise KeyError(f"encoder state lacks {missing}; expected keys 'mu' and 'delta'")
        self.mu.load_state_dict(state["mu"])
        self.delta.load_state_dict(state["delta"])


def make_models(cfg: Any = None, *, lookahead: bool = False, freeze_encoders: bool | None = None) -> Models:
    """Build mu, delta, the actor head, the policy and the critic.

    Args:
        cfg: model config (see :class:`ModelConfig`).
        lookahead: build the lookahead actor (adds ``gamma_{t+dt}``) instead of the blind one.
        freeze_encoders: freeze mu and delta (default: frozen for lookahead, trained for blind).
    """
    c = model_config(cfg)
    mu = make_mu(c.extrinsics_dim, c.mu_hidden, c.z_dim, c.activation, c.normalize_privileged, c.obs_clip, c.mu_ignores)
    delta = make_delta_net(c.terrain_dim, c.delta_hidden, c.gamma_dim, c.activation, c.normalize_privileged, c.obs_clip)
    encoder = make_latent_encoder(mu, delta, lookahead=lookahead)
    head = make_actor_head(
        lookahead=lookahead,
        proprio_dim=c.proprio_dim,
        z_dim=c.z_dim,
        gamma_dim=c.gamma_dim,
        action_dim=c.action_dim,
        hidden=c.lookahead_actor_hidden if lookahead else c.actor_hidden,
        activation=c.activation,
        clip=c.obs_clip,
        init_std=c.init_std,
        min_std=c.min_std,
        tanh_mean=c.tanh_mean,
    )
    policy = make_policy(head, encoder)
    value = make_critic(c.critic_inputs, c.input_dims(), c.critic_hidden, c.activation, c.obs_clip)
    if freeze_encoders if freeze_encoders is not None else lookahead:
        freeze(mu)
        freeze(delta)
    return Models(mu=mu, delta=delta, encoder=encoder, head=head, policy=policy, value=value, lookahead=lookahead)


def make_blind_models(cfg: Any = None) -> tuple[ProbabilisticActor, ValueOperator]:
    """``(policy, value)`` of the blind stage: ``pi_blind(x, z, gamma_t)`` with trainable mu, delta."""
    m = make_models(cfg, lookahead=False)
    return m.policy, m.value


def make_lookahead_models(cfg: Any = None) -> tuple[ProbabilisticActor, ValueOperator]:
    """``(policy, value)`` of the lookahead stage: ``pi(x, z, gamma_t, gamma_{t+dt})``, frozen mu, delta.

    Load the blind stage's encoders with :meth:`Models.load_encoders_state_dict` (use
    :func:`make_models` to keep the handle)."""
    m = make_models(cfg, lookahead=True)
    return m.policy, m.value


def policy_from_checkpoint(state: Mapping[str, Any], model_cfg: Any = None, where: str = "the checkpoint") -> nn.Module:
    """The deployable policy of a checkpoint's state (:func:`torchloco.checkpoint.load_checkpoint`), on the CPU.

    A PPO checkpoint gives its stage's policy; an adaptation checkpoint gives the teacher's head
    behind ``g_0`` (and the lookahead teacher's ``delta``), a student checkpoint that head fine-tuned. ``model_cfg`` stands in for checkpoints
    that record no model config.

    Raises:
        CheckpointError: the saved weights do not fit the networks its model config describes.
    """
    from torchloco.checkpoint import CheckpointError

    if state["stage"] in ("adaptation", "student"):  # the teacher's head (or its PPO fine-tune) behind g_0
        from torchloco.modules.adaptation import deployable_policy, make_adaptation_module

        lookahead = state["teacher"]["stage"] == "lookahead"
        models = make_models(state["model"], lookahead=lookahead)
        policy = deployable_policy(
            models.policy, make_adaptation_module(state["adaptation"]), models.delta if lookahead else None
        )
    else:
        models = make_models(state.get("model", model_cfg), lookahead=state["stage"] == "lookahead")
        policy = models.policy
    try:
        policy.load_state_dict(state["policy"])
    except RuntimeError as err:
        raise CheckpointError(f"the networks in {where} do not match its model config: {err}") from err
    return policy
