"""How a lookahead run starts from a blind policy: read it, check its actor fits, take its encoders
(frozen), actor and critic."""

from __future__ import annotations

from typing import Any

import torch

from torchloco.checkpoint import CheckpointError
from torchloco.modules import Models, freeze, model_config
from torchloco.modules.policy import init_lookahead_actor_from_blind
from torchloco.trainers.teacher import Teacher, load_teacher


def load_blind_policy(source: str) -> Teacher:
    """The blind policy ``source`` (a blind checkpoint, its export or ``pretrained:NAME``) that a lookahead
    run starts from, read with :func:`~torchloco.trainers.teacher.load_teacher`.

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


def check_blind_actor_fits(blind: Teacher, model_cfg: Any, source: str) -> None:
    """Raise a ValueError naming both sizes if the blind actor's hidden sizes differ from the lookahead's."""
    theirs = [int(h) for h in model_config(blind.model_cfg).actor_hidden]
    ours = [int(h) for h in model_config(model_cfg).lookahead_actor_hidden]
    if theirs != ours:
        raise ValueError(
            f"train.init_actor_from_blind: the blind actor of {str(source)!r} has hidden sizes {theirs} but "
            f"model.lookahead_actor_hidden is {ours}; set model.lookahead_actor_hidden={theirs} to start "
            "from its weights, or train.init_actor_from_blind=false to train a fresh actor"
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


def start_from_blind(models: Models, blind: Teacher, source: str, with_actor: bool) -> dict[str, Any]:
    """Load the blind policy's frozen mu and delta and, with ``with_actor`` (``train.init_actor_from_blind``),
    its actor (and critic where it fits) into a lookahead run's ``models``; returns what was taken."""
    try:
        models.load_encoders_state_dict(blind.models.encoders_state_dict())
    except RuntimeError as err:
        raise CheckpointError(f"encoders of {source!r} do not match this model config: {err}") from err
    freeze(models.mu)
    freeze(models.delta)
    record = {"source": str(source), "actor": False, "critic": False}
    if with_actor:
        try:
            init_lookahead_actor_from_blind(models.head.module, blind.models.head.module)
        except ValueError as err:
            raise ValueError(f"train.init_from={source!r}: {err}") from err
        record["actor"] = True
        record["critic"] = _copy_trained_critic(blind.models.value, models.value)
    return record
