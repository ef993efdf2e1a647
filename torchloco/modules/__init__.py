"""Networks: encoders (mu, delta), actors, critic, normaliser; all TensorDictModules keyed by ``torchloco.keys``.

``modules`` never imports ``sim`` or ``envs``: networks meet the environment only through keys.
"""

from torchloco.modules.encoders import ConcatLatent, apply_delta, make_delta_net, make_latent_encoder, make_mu
from torchloco.modules.factory import (
    Models,
    ModelConfig,
    make_blind_models,
    make_lookahead_models,
    make_models,
    model_config,
)
from torchloco.modules.freeze import freeze, is_frozen, normalizers, unfreeze, update_normalizers
from torchloco.modules.mlp import NormalizedMLP, build_mlp
from torchloco.modules.normalizer import RunningNorm
from torchloco.modules.policy import (
    ActorNet,
    GaussianHead,
    find_actor_head,
    make_actor_head,
    make_critic,
    make_policy,
    with_latent_producer,
)

__all__ = [
    "ActorNet",
    "ConcatLatent",
    "GaussianHead",
    "ModelConfig",
    "Models",
    "NormalizedMLP",
    "RunningNorm",
    "apply_delta",
    "build_mlp",
    "find_actor_head",
    "freeze",
    "is_frozen",
    "make_actor_head",
    "make_blind_models",
    "make_critic",
    "make_delta_net",
    "make_latent_encoder",
    "make_lookahead_models",
    "make_models",
    "make_mu",
    "make_policy",
    "model_config",
    "normalizers",
    "unfreeze",
    "update_normalizers",
    "with_latent_producer",
]
