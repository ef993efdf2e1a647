"""Rebuild ``mu``, ``delta`` and the actor head from an exported privileged policy.

An export (:func:`torchloco.deploy.export.export_policy`) keeps every network's weights and normaliser
statistics under ``nets.<i>.``: for the blind policy ``mu``, ``delta`` and the :class:`ActorNet`, in
that order. That is all a later stage needs of its teacher (the adaptation stage's labels come from
``mu`` and ``delta``; its actions from the head), so a shipped export serves as a teacher without
its training checkpoint. The critic is not exported: the rebuilt one is untrained.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import torch

from torchloco import keys
from torchloco.modules.encoders import MASK, extrinsics_keep
from torchloco.modules.factory import Models, ModelConfig, make_models


def _head_std(head: Mapping[str, torch.Tensor]) -> tuple[Any, list[float]]:
    """``(min_std, init_std)`` of an exported Gaussian head: its std floor (0.2 when the export predates
    it) and its std, never below that floor."""
    min_std = head["head.min_std"].tolist() if "head.min_std" in head else 0.2
    std = head["head.log_std"].exp()
    return min_std, torch.maximum(std, torch.as_tensor(min_std, dtype=std.dtype, device=std.device)).tolist()


def _groups(state: Mapping[str, torch.Tensor]) -> dict[int, dict[str, torch.Tensor]]:
    out: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in state.items():
        m = re.match(r"nets\.(\d+)\.(.+)", key)
        if m:
            out.setdefault(int(m.group(1)), {})[m.group(2)] = value
    return out


def _ignored_parts(keep: torch.Tensor) -> list[str]:
    """The ``e_t`` parts (``keys.EXTRINSICS_PARTS``) that a ``mu`` mask zeroes."""
    names = [n for n, (a, b) in keys.EXTRINSICS_PARTS.items() if not keep[a:b].any()]
    if not torch.equal(extrinsics_keep(names, int(keep.numel())), keep.float()):
        raise ValueError(f"the export's mu mask {keep.tolist()} does not zero whole parts of e_t")
    return names


def _mlp_sizes(net: Mapping[str, torch.Tensor], prefix: str = "mlp.") -> tuple[int, list[int], int]:
    """(input size, hidden sizes, output size) of a ``build_mlp`` stack from its weights."""
    weights = sorted(
        (
            (int(k[len(prefix) :].split(".")[0]), v)
            for k, v in net.items()
            if k.startswith(prefix) and k.endswith(".weight")
        ),
        key=lambda kv: kv[0],
    )
    if not weights:
        raise ValueError("no MLP weights found")
    shapes = [tuple(w.shape) for _, w in weights]
    return shapes[0][1], [s[0] for s in shapes[:-1]], shapes[-1][0]


def models_from_exported(state: Mapping[str, torch.Tensor], lookahead: bool = False) -> tuple[Models, dict]:
    """``(models, model_config_dict)`` whose ``mu``, ``delta`` and head carry the export's weights.

    Args:
        state: ``state_dict()`` of the loaded TorchScript export.
        lookahead: the export is a lookahead policy (its head reads ``gamma_{t+dt}`` too).

    Raises:
        ValueError: the export does not hold the three networks of a privileged policy.
    """
    groups = _groups(state)
    heads = [i for i, g in groups.items() if "head.log_std" in g]
    encoders = [i for i in groups if i not in heads]
    if len(heads) != 1 or len(encoders) < 2:
        raise ValueError(
            f"the export holds {len(groups)} networks; expected mu, delta and one actor head "
            "(a blind or lookahead policy exported with its privileged encoders)"
        )
    head = groups[heads[0]]
    sizes = {i: _mlp_sizes(groups[i]) for i in encoders}
    mu_i = max(encoders, key=lambda i: sizes[i][0])  # e_t (23) is wider than h (2)
    delta_i = min(encoders, key=lambda i: sizes[i][0])
    ext_dim, mu_hidden, z_dim = sizes[mu_i]
    terrain_dim, delta_hidden, gamma_dim = sizes[delta_i]
    actor_in, actor_hidden, action_dim = _mlp_sizes(head, "body.mlp.")
    proprio_dim = int(head["body.norm.mean"].shape[0])
    expected_in = proprio_dim + z_dim + gamma_dim * (2 if lookahead else 1)
    if actor_in != expected_in:
        raise ValueError(
            f"the export's actor reads {actor_in} values; a {'lookahead' if lookahead else 'blind'} head "
            f"reads proprio {proprio_dim} + z {z_dim} + gamma {gamma_dim}{' x 2' if lookahead else ''}"
        )
    min_std, init_std = _head_std(head)
    mu_state = groups[mu_i]
    cfg = ModelConfig(
        proprio_dim=proprio_dim,
        extrinsics_dim=ext_dim,
        terrain_dim=terrain_dim,
        action_dim=action_dim,
        z_dim=z_dim,
        gamma_dim=gamma_dim,
        mu_hidden=mu_hidden,
        mu_ignores=_ignored_parts(mu_state[MASK]) if MASK in mu_state else [],
        delta_hidden=delta_hidden,
        actor_hidden=actor_hidden,
        lookahead_actor_hidden=actor_hidden,
        init_std=init_std,
        min_std=min_std,
        std_reference_scale=None,
    )
    models = make_models(cfg, lookahead=lookahead)
    models.mu.module.load_state_dict(mu_state)
    models.delta.load_state_dict(groups[delta_i])
    models.head.module.load_state_dict({k: v for k, v in head.items() if k != "head.min_std"})
    from dataclasses import asdict

    return models, asdict(cfg)


def deployable_from_exported(state: Mapping[str, torch.Tensor], layout: Mapping) -> tuple:
    """``(policy, model_config_dict, adaptation_config_dict)``: the deployable policy of an export behind
    ``g_0`` (``[proprio, proprio_history(, priv/h_ahead)]``) rebuilt as TensorDict modules.

    An export only maps observations to actions; rebuilt, ``g_0`` writes ``LATENT_Z`` and
    ``LATENT_GAMMA_NOW`` into the TensorDict, where a collection logs them. The export keeps ``g_0``, the
    lookahead policy's ``delta`` on ``h_{t+dt}`` (when it reads ``priv/h_ahead``) and the actor head under
    ``nets.<i>.``, in that order. Sizes are read from the weights; ``gamma`` is taken 1-dim for a blind
    head (its input cannot tell ``z`` from ``gamma``) and the activations are the released ones (``g_0``'s
    settings come from the layout's ``g0`` when it has one), so the caller should compare the rebuilt
    policy's actions with the export's.

    Raises:
        ValueError: the export is not a policy behind ``g_0``.
    """
    from dataclasses import asdict

    from torchloco.modules.adaptation import AdaptationConfig, deployable_policy, make_adaptation_module

    names = [s["key"] for s in layout.get("inputs", [])]
    hist = next((s for s in layout.get("inputs", []) if s["key"] == "proprio_history"), None)
    if names[:2] != ["proprio", "proprio_history"] or names[2:] not in ([], ["priv/h_ahead"]) or not hist.get("shape"):
        raise ValueError(
            f"the export reads {names}; expected a policy behind g_0: [proprio, proprio_history] "
            "(+ priv/h_ahead for a lookahead policy)"
        )
    lookahead = names[2:] == ["priv/h_ahead"]
    groups = _groups(state)
    g0_i = [i for i, g in groups.items() if "embed.0.weight" in g and "out.weight" in g]
    head_i = [i for i, g in groups.items() if "head.log_std" in g]
    delta_i = [i for i in groups if i not in g0_i + head_i]
    if len(g0_i) != 1 or len(head_i) != 1 or len(delta_i) != int(lookahead):
        raise ValueError(
            f"the export holds {len(groups)} networks; expected g_0, {'delta, ' if lookahead else ''}and one actor head"
        )
    g0_state, head = groups[g0_i[0]], groups[head_i[0]]
    history, obs_dim = (int(v) for v in hist["shape"])
    out_dim = int(g0_state["out.weight"].shape[0])
    actor_in, actor_hidden, action_dim = _mlp_sizes(head, "body.mlp.")
    proprio_dim = int(head["body.norm.mean"].shape[0])
    terrain_dim, delta_hidden, gamma_dim = _mlp_sizes(groups[delta_i[0]]) if lookahead else (2, [64, 16], 1)
    z_dim = out_dim - gamma_dim
    expected_in = proprio_dim + z_dim + gamma_dim * (2 if lookahead else 1)
    if z_dim < 1 or actor_in != expected_in:
        raise ValueError(
            f"the export's actor reads {actor_in} values; g_0 writes {out_dim} (z + gamma_t) and a "
            f"{'lookahead' if lookahead else 'blind'} head reads proprio {proprio_dim} + those"
            f"{f' + gamma_ahead {gamma_dim}' if lookahead else ''}"
        )
    min_std, init_std = _head_std(head)
    cfg = ModelConfig(
        proprio_dim=proprio_dim,
        terrain_dim=terrain_dim,
        action_dim=action_dim,
        z_dim=z_dim,
        gamma_dim=gamma_dim,
        delta_hidden=delta_hidden,
        actor_hidden=actor_hidden,
        lookahead_actor_hidden=actor_hidden,
        init_std=init_std,
        min_std=min_std,
        std_reference_scale=None,
    )
    models = make_models(cfg, lookahead=lookahead)
    models.head.module.load_state_dict({k: v for k, v in head.items() if k != "head.min_std"})
    if lookahead:
        models.delta.load_state_dict(groups[delta_i[0]])
    # the layout records g_0's settings (activation, windows: what the weights cannot show); an export
    # written before it did has the released ones, and its sizes are read from the weights
    acfg = (
        AdaptationConfig.from_mapping(layout["g0"])
        if layout.get("g0")
        else AdaptationConfig(
            history=history,
            obs_dim=obs_dim,
            embed_dim=int(g0_state["embed.0.weight"].shape[0]),
            z_dim=z_dim,
            gamma_dim=gamma_dim,
        )
    )
    g0 = make_adaptation_module(acfg)
    g0.module.load_state_dict(g0_state)
    policy = deployable_policy(models.policy, g0, models.delta if lookahead else None)
    return policy, asdict(cfg), acfg.to_dict()
