"""PPO on TorchRL: ``ClipPPOLoss`` + ``GAE`` configured from ``conf/algo/*.yaml``, and the imitation term.

Conventions (TorchRL 0.15, checked in its sources):

* the sampled action's log-probability is ``keys.SAMPLE_LOG_PROB == "action_log_prob"``;
* ``GAE`` (``generalized_advantage_estimate``) bootstraps with ``gamma * V(next_obs)`` unless
  ``("next", "terminated")``, and cuts the lambda-trace at ``("next", "done")``: on a truncated
  step (``done & ~terminated``) the value of the real next observation is used, so the env must
  put the pre-reset observation under ``"next"`` (TorchRL's rollout/collector do);
* ``ClipPPOLoss(clip_value=eps)`` is the clipped value loss ``max((V - R)^2, (V_old + clip(V - V_old,
  -eps, eps) - R)^2)``, with ``V_old`` read from ``"state_value"`` (written by GAE).

The loss is built with ``functional=False`` so that the policy's own parameters are used directly
(the imitation term and the KL below run the same module).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchloco import keys
from torchloco.configutil import dataclass_from, to_container


@dataclass
class ImitationConfig:
    """The regression of the actions towards a reference (flat-ground) policy (released: on
    fractal and up-stairs envs, loss = 0.3 * RL + 0.7 * MSE)."""

    enabled: bool = False
    rl_weight: float = 0.3
    """Weight of the PPO surrogate on masked samples (1 elsewhere)."""
    imitation_weight: float = 0.7
    """Weight of the MSE between the policy's and the reference's action means on masked samples."""
    mask_key: Any = keys.IMITATION_MASK
    """bool ``[.., 1]`` per sample: where the term applies."""
    reference_key: Any = keys.IMITATION_LOC
    """Reference action means ``[.., A]`` (written by :func:`annotate_reference`)."""
    release_key: Any = None
    """An input (e.g. ``priv/h_ahead``) whose samples with any non-zero value are released from the term:
    the anchor then holds only where that input shows nothing, so a fine-tune stays free to act on what
    a new input adds (None: the mask alone decides)."""
    reference: str | None = None
    """Checkpoint of the reference policy (used by the trainer), or ``flat_phase``: the trained policy
    itself, copied when the curriculum's flat phase ends (one run instead of a flat run first)."""

    def batch_keys(self) -> list:
        """The batch entries the term reads (mask, reference means and the release input, if any)."""
        return [self.mask_key, self.reference_key, *([self.release_key] if self.release_key is not None else [])]


@dataclass
class PPOConfig:
    """PPO hyperparameters; defaults are the released ones (``conf/algo/ppo_released.yaml``)."""

    num_envs: int | None = 200
    """Envs the preset was tuned for (the stage config passes it to ``env.num_envs``)."""
    steps_per_env: int = 600
    """Rollout length per env per iteration (``frames_per_batch = num_envs * steps_per_env``)."""
    epochs: int = 4
    minibatches: int = 4
    clip_epsilon: float = 0.2
    gamma: float = 0.997
    lmbda: float = 0.95
    critic_coeff: float = 0.5
    entropy_coeff: float = 0.0
    loss_critic_type: str = "l2"
    clip_value: bool = True
    """Clipped value loss with the policy's ``clip_epsilon``."""
    normalize_advantage: str = "batch"
    """``batch`` (over the whole iteration, as the released code), ``minibatch`` or ``none``."""
    lr: float = 5e-4
    lr_schedule: str = "constant"
    """``constant``, ``linear`` (to ``min_lr`` over ``train.max_frames``) or ``adaptive`` (KL)."""
    min_lr: float = 1e-5
    max_lr: float = 1e-2
    desired_kl: float = 0.01
    """Target KL(old || new) per minibatch for the adaptive schedule."""
    max_grad_norm: float = 0.5
    imitation: ImitationConfig = field(default_factory=ImitationConfig)


def ppo_config(cfg: Any = None) -> PPOConfig:
    """A :class:`PPOConfig` from a mapping / OmegaConf node (unknown keys raise)."""
    if isinstance(cfg, PPOConfig):
        return cfg
    values = dict(to_container(cfg) or {})
    imitation = values.pop("imitation", None)
    out = dataclass_from(PPOConfig, values, "algo config", ignore=("name",))
    if isinstance(imitation, ImitationConfig):
        out.imitation = imitation
    elif imitation is not None:
        # keys come as lists from Hydra; nested TensorDict keys are tuples
        out.imitation = dataclass_from(
            ImitationConfig, imitation, "algo.imitation config", ignore=("name",), sequences=tuple
        )
    if out.normalize_advantage not in ("batch", "minibatch", "none"):
        raise ValueError(
            f"algo.normalize_advantage={out.normalize_advantage!r}; expected 'batch', 'minibatch' or 'none'"
        )
    if out.lr_schedule not in ("constant", "linear", "adaptive"):
        raise ValueError(f"algo.lr_schedule={out.lr_schedule!r}; expected 'constant', 'linear' or 'adaptive'")
    for name in ("epochs", "minibatches", "steps_per_env"):
        if int(getattr(out, name)) < 1:
            raise ValueError(f"algo.{name} must be >= 1, got {getattr(out, name)}")
    # out of range these train without an error and learn nothing (a negative lr climbs the loss)
    for name, ok, expected in (
        ("lr", out.lr > 0, "> 0"),
        ("clip_epsilon", out.clip_epsilon > 0, "> 0"),
        ("gamma", 0 <= out.gamma <= 1, "in [0, 1]"),
        ("lmbda", 0 <= out.lmbda <= 1, "in [0, 1]"),
        ("max_grad_norm", out.max_grad_norm > 0, "> 0"),
        ("min_lr", 0 < out.min_lr <= out.max_lr, f"in (0, algo.max_lr = {out.max_lr}]"),
    ):
        if not ok:
            raise ValueError(f"algo.{name} = {getattr(out, name)!r}; expected {expected}")
    return out


def make_gae(value: nn.Module, cfg: Any = None) -> GAE:
    """``GAE(gamma, lmbda)`` over ``value``; writes ``advantage``, ``value_target``, ``state_value``."""
    c = ppo_config(cfg)
    return GAE(gamma=c.gamma, lmbda=c.lmbda, value_network=value, average_gae=False, differentiable=False)


def make_ppo_loss(policy: nn.Module, value: nn.Module, cfg: Any = None) -> TensorDictModuleBase:
    """``ClipPPOLoss`` with the configured coefficients (wrapped in :class:`PPOImitationLoss` when
    ``cfg.imitation.enabled``). The sum of the output's ``loss_*`` entries is the loss to minimise."""
    c = ppo_config(cfg)
    loss = ClipPPOLoss(
        policy,
        value,
        clip_epsilon=c.clip_epsilon,
        entropy_bonus=True,  # entropy is logged even with a zero coefficient
        entropy_coeff=c.entropy_coeff,
        critic_coeff=c.critic_coeff,
        loss_critic_type=c.loss_critic_type,
        normalize_advantage=c.normalize_advantage == "minibatch",
        clip_value=c.clip_epsilon if c.clip_value else None,
        functional=False,
        reduction="none" if c.imitation.enabled else "mean",
    )
    loss.set_keys(sample_log_prob=keys.SAMPLE_LOG_PROB, action=keys.ACTION, value=keys.STATE_VALUE)
    if c.imitation.enabled:
        return PPOImitationLoss(loss, policy, c.imitation)
    return loss


@torch.no_grad()
def compute_advantages(gae: GAE, batch: TensorDictBase, normalize: bool = True) -> TensorDictBase:
    """Run ``gae`` on ``batch`` (``[*B, T]``, time last) in place; optionally standardise the
    advantage over the whole batch (``(A - mean) / (std + 1e-8)``)."""
    gae(batch)
    if normalize:
        adv = batch.get(keys.ADVANTAGE)
        batch.set(keys.ADVANTAGE, (adv - adv.mean()) / (adv.std() + 1e-8))
    return batch


def total_loss(loss_td: TensorDictBase) -> torch.Tensor:
    """Sum of every ``loss_*`` entry of a loss module's output."""
    terms = [v for k, v in loss_td.items() if isinstance(k, str) and k.startswith("loss_")]
    if not terms:
        raise KeyError(f"total_loss: no 'loss_*' entries in {list(loss_td.keys())}")
    return sum(terms)


def gaussian_kl(
    old_loc: torch.Tensor, old_scale: torch.Tensor, new_loc: torch.Tensor, new_scale: torch.Tensor
) -> torch.Tensor:
    """KL(old || new) of diagonal Gaussians, summed over the last (action) dim: ``[..., A] -> [...]``."""
    ratio = (old_scale / new_scale).pow(2)
    return 0.5 * (ratio + ((old_loc - new_loc) / new_scale).pow(2) - 1.0 - ratio.log()).sum(-1)


@torch.no_grad()
def policy_kl(policy: nn.Module, td: TensorDictBase) -> torch.Tensor:
    """Mean KL(behaviour || current) on ``td``, which must hold the behaviour policy's ``LOC`` and
    ``SCALE`` (written by the policy during collection)."""
    old_loc, old_scale = td.get(keys.LOC), td.get(keys.SCALE)
    out = policy(td.select(*policy.in_keys, strict=False).copy())
    return gaussian_kl(old_loc, old_scale, out.get(keys.LOC), out.get(keys.SCALE)).mean()


@torch.no_grad()
def annotate_reference(reference: nn.Module, td: TensorDictBase, out_key: Any = keys.IMITATION_LOC) -> TensorDictBase:
    """Write the reference policy's action mean on ``td`` under ``out_key`` (in place)."""
    out = reference(td.select(*reference.in_keys, strict=False).copy())
    td.set(out_key, out.get(keys.LOC).detach())
    return td


class PPOImitationLoss(TensorDictModuleBase):
    """PPO with the released imitation term, per sample::

        masked:   rl_weight * L_ppo + imitation_weight * mean_j (loc_j - ref_loc_j)^2
        unmasked: L_ppo

    where a sample is masked when ``mask_key`` is set and, with a ``release_key``, that input is all zero;
    ``L_ppo`` is the clipped surrogate; the critic and entropy terms are unweighted.
    Outputs ``loss_objective``, ``loss_imitation``, ``loss_critic``, ``loss_entropy`` (means) and
    the ClipPPOLoss diagnostics, plus ``imitation_mse`` (on masked samples) and ``imitation_fraction``.

    Args:
        ppo_loss: a ``ClipPPOLoss`` built with ``reduction="none"``.
        policy: the actor whose ``LOC`` is regressed (the same module ``ppo_loss`` trains).
        cfg: weights and keys (:class:`ImitationConfig`).
    """

    def __init__(self, ppo_loss: ClipPPOLoss, policy: nn.Module, cfg: ImitationConfig | None = None) -> None:
        super().__init__()
        if getattr(ppo_loss, "reduction", None) != "none":
            raise ValueError(f"PPOImitationLoss: the PPO loss must use reduction='none', got {ppo_loss.reduction!r}")
        self.ppo = ppo_loss
        self.policy = policy
        self.cfg = cfg or ImitationConfig(enabled=True)
        self.in_keys = list(dict.fromkeys([*ppo_loss.in_keys, *self.cfg.batch_keys()]))
        self.out_keys = ["loss_objective", "loss_imitation", "loss_critic", "loss_entropy"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.ppo(tensordict)
        mask = tensordict.get(self.cfg.mask_key, None)
        if mask is None:
            raise KeyError(f"PPOImitationLoss: mask {self.cfg.mask_key!r} is not in the batch")
        ref = tensordict.get(self.cfg.reference_key, None)
        if ref is None:
            raise KeyError(
                f"PPOImitationLoss: reference means {self.cfg.reference_key!r} are not in the batch (see annotate_reference)"
            )
        m = mask.reshape(tensordict.shape).to(ref.dtype)
        if self.cfg.release_key is not None:
            shown = tensordict.get(self.cfg.release_key, None)
            if shown is None:
                raise KeyError(f"PPOImitationLoss: release_key {self.cfg.release_key!r} is not in the batch")
            m = m * shown.reshape(*tensordict.shape, -1).eq(0).all(-1).to(m.dtype)
        loc = self.policy(tensordict.select(*self.policy.in_keys, strict=False).copy()).get(keys.LOC)
        mse = (loc - ref).pow(2).mean(-1)
        obj = out.get("loss_objective").reshape(tensordict.shape)
        w = 1.0 + (self.cfg.rl_weight - 1.0) * m
        result = TensorDict(
            {
                "loss_objective": (w * obj).mean(),
                "loss_imitation": (self.cfg.imitation_weight * m * mse).mean(),
                "imitation_mse": ((m * mse).sum() / m.sum().clamp_min(1.0)).detach(),
                "imitation_fraction": m.mean().detach(),
            }
        )
        for k, v in out.items():
            if k == "loss_objective":
                continue
            result.set(k, v.mean() if isinstance(k, str) and k.startswith("loss_") else v)
        return result
