"""How a PPO run starts from a blind policy (``train.init_from``): read it, check its actor fits, and take
its networks. A lookahead run takes its encoders (frozen), actor and critic; a blind run (a fine-tune)
takes all of them and goes on training them, ``mu`` with its own ``model.mu_ignores`` mask."""

from __future__ import annotations

from typing import Any

import torch

from torchloco.checkpoint import CheckpointError
from torchloco.modules import Models, freeze, model_config
from torchloco.modules.encoders import MASK
from torchloco.modules.policy import can_widen, hidden_sizes, init_lookahead_actor_from_blind
from torchloco.trainers.teacher import Teacher, load_teacher

MU_MASK = f"module.{MASK}"
"""Where a masked mu (``model.mu_ignores``) keeps its mask in its state dict."""


def load_blind_policy(source: str) -> Teacher:
    """The blind policy ``source`` (a blind checkpoint, its export or ``pretrained:NAME``) that a run starts
    from, read with :func:`~torchloco.trainers.teacher.load_teacher`.

    Raises:
        CheckpointError: ``source`` is missing, unreadable or not a blind policy (a lookahead or
            adaptation checkpoint, a vision checkpoint, a deployable export); the message names it.
    """
    expected = "expected a blind policy (a blind-stage checkpoint, its export, or pretrained:NAME)"
    try:
        blind = load_teacher(source)
    except CheckpointError as err:
        raise CheckpointError(f"train.init_from={str(source)!r}: {expected}; {err}") from err
    if blind.stage != "blind":
        raise CheckpointError(f"train.init_from={str(source)!r} is a {blind.stage} policy; {expected}")
    return blind


def check_blind_actor_fits(blind: Teacher, model_cfg: Any, source: str, lookahead: bool = True) -> None:
    """Raise a ValueError naming both sizes if the blind actor cannot start this run's actor: a blind run
    (``model.actor_hidden``) takes it as it is, a lookahead run (``model.lookahead_actor_hidden``) as it
    is or widened (the same depth, each layer at least as wide; ``init_lookahead_actor_from_blind``)."""
    theirs = [int(h) for h in model_config(blind.model_cfg).actor_hidden]
    c = model_config(model_cfg)
    ours = [int(h) for h in (c.lookahead_actor_hidden if lookahead else c.actor_hidden)]
    if theirs == ours:
        return
    if not lookahead:
        raise ValueError(
            f"train.init_from: the blind actor of {str(source)!r} has hidden sizes {theirs} but "
            f"model.actor_hidden is {ours}; set model.actor_hidden={theirs} to go on training it"
        )
    if can_widen(theirs, ours):
        return
    raise ValueError(
        f"train.init_actor_from_blind: the blind actor of {str(source)!r} has hidden sizes {theirs} but "
        f"model.lookahead_actor_hidden is {ours}; expected {len(theirs)} layers, each at least as wide "
        f"(e.g. {theirs}), to start from its weights, or train.init_actor_from_blind=false to train a fresh actor"
    )


def takes_actor(stage: str, train_cfg: Any) -> bool:
    """Whether a run of ``stage`` started from a blind policy takes its actor: always for a blind run (a
    fine-tune), with ``train.init_actor_from_blind`` for a lookahead run."""
    return stage == "blind" or bool(train_cfg.init_actor_from_blind)


def taken(record: dict[str, Any], lookahead: bool) -> str:
    """What :func:`start_from_blind` took, for the progress output."""
    actor = "actor (gamma_ahead weights at zero)" if lookahead else "actor"
    if record.get("actor_widened_from"):
        actor = f"actor (gamma_ahead weights at zero, widened from {record['actor_widened_from']})"
    return (
        f"mu and delta{' (frozen)' if lookahead else ''}, {actor if record['actor'] else 'a fresh actor'}, "
        f"{'critic' if record['critic'] else 'a fresh critic'}"
    )


def _copy_trained_critic(src: torch.nn.Module, dst: torch.nn.Module) -> bool:
    """Copy the critic ``src`` into ``dst`` when every tensor has the same shape and ``src`` has seen data
    (an export carries no critic: the one rebuilt from it is untrained); returns whether it did."""
    theirs, ours = src.state_dict(), dst.state_dict()
    if theirs.keys() != ours.keys() or any(theirs[k].shape != ours[k].shape for k in ours):
        return False
    counts = [v for k, v in theirs.items() if k.endswith("norm.count")]
    if not counts or not all(float(c) > 0 for c in counts):
        return False
    dst.load_state_dict(theirs)
    return True


def _load_encoders(models: Models, blind: Teacher, source: str) -> None:
    """Load the blind policy's mu and delta into ``models``; a mu mask (``model.mu_ignores``) is this run's."""
    state = blind.models.encoders_state_dict()
    mask = models.mu.state_dict().get(MU_MASK)
    if mask is not None and MU_MASK not in state["mu"]:  # an unmasked mu, read through this run's mask
        state = {**state, "mu": {**state["mu"], MU_MASK: mask}}
    elif mask is not None and not torch.equal(state["mu"][MU_MASK].to(mask), mask):
        raise CheckpointError(
            f"train.init_from={str(source)!r}: its mu reads another part of e_t than this run's model.mu_ignores"
        )
    try:
        models.load_encoders_state_dict(state)
    except RuntimeError as err:
        raise CheckpointError(
            f"encoders of {source!r} do not match this model config (model.mu_ignores included): {err}"
        ) from err


def start_from_blind(models: Models, blind: Teacher, source: str, with_actor: bool) -> dict[str, Any]:
    """Start a run's ``models`` from the blind policy; returns what was taken.

    Lookahead models (``models.lookahead``): its mu and delta, frozen, and with ``with_actor``
    (``train.init_actor_from_blind``) its actor and the critic where it fits. Blind models: mu, delta,
    actor and the critic where it fits, all left to train."""
    _load_encoders(models, blind, source)
    record = {"source": str(source), "actor": False, "critic": False}
    if not models.lookahead:
        try:
            models.head.module.load_state_dict(blind.models.head.module.state_dict())
        except RuntimeError as err:
            raise CheckpointError(f"train.init_from={str(source)!r}: its actor does not fit this run's: {err}") from err
        record["actor"] = True
        record["critic"] = _copy_trained_critic(blind.models.value, models.value)
        return record
    freeze(models.mu)
    freeze(models.delta)
    if with_actor:
        try:
            init_lookahead_actor_from_blind(models.head.module, blind.models.head.module)
        except ValueError as err:
            raise ValueError(f"train.init_from={source!r}: {err}") from err
        record["actor"] = True
        theirs = hidden_sizes(blind.models.head.module)
        if theirs != hidden_sizes(models.head.module):
            record["actor_widened_from"] = theirs
        record["critic"] = _copy_trained_critic(blind.models.value, models.value)
    return record
