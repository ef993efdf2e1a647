"""Losses over TensorDicts: PPO (with the optional imitation term)."""

from torchloco.objectives.ppo import (
    PPOConfig,
    PPOImitationLoss,
    annotate_reference,
    compute_advantages,
    gaussian_kl,
    make_gae,
    make_ppo_loss,
    policy_kl,
    ppo_config,
    total_loss,
)

__all__ = [
    "PPOConfig",
    "PPOImitationLoss",
    "annotate_reference",
    "compute_advantages",
    "gaussian_kl",
    "make_gae",
    "make_ppo_loss",
    "policy_kl",
    "ppo_config",
    "total_loss",
]
