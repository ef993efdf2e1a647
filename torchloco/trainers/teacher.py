"""The teacher of a distillation stage: a blind or lookahead policy with its privileged encoders.

:func:`load_teacher` reads a PPO checkpoint of the blind or lookahead stage, or an export of one
(``recipes/export.py``, the shipped ``pretrained:blind_stairs``), and returns its networks frozen.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchloco.modules import Models, freeze, make_models
from torchloco.pretrained import resolve
from torchloco.checkpoint import CheckpointError, is_torchscript, load_checkpoint

TEACHER_STAGES = ("blind", "lookahead")


@dataclass
class Teacher:
    """A frozen privileged policy and what it was trained under."""

    models: Models
    """``mu``, ``delta``, head, policy (and the critic, untrained when read from an export)."""
    model_cfg: dict
    """Its ``ModelConfig`` as a dict (std resolved)."""
    stage: str
    """``blind`` or ``lookahead``."""
    source: str
    """Where it was read from (the path or ``pretrained:NAME`` as given)."""
    actuation: dict[str, Any] | None
    commands: dict[str, Any] | None

    @property
    def lookahead(self) -> bool:
        return self.stage == "lookahead"


def load_teacher(source: str | os.PathLike, device: str | torch.device = "cpu") -> Teacher:
    """Read the teacher ``source`` (checkpoint, export or ``pretrained:NAME``) and freeze it.

    Raises:
        CheckpointError: the file is missing or unreadable, of another stage than blind / lookahead, or
            an export that lacks the privileged encoders (e.g. an already deployable policy).
    """
    path = Path(resolve(source))
    if not path.is_file():
        raise CheckpointError(
            f"teacher {str(source)!r} does not exist (or is not a file); expected a blind or lookahead "
            "checkpoint (runs/<stage>/<date>/checkpoints/ckpt_*.pt), its export, or pretrained:NAME"
        )
    if is_torchscript(path):
        teacher = _from_export(path, str(source))
    else:
        state = load_checkpoint(path)
        if state["stage"] not in TEACHER_STAGES:
            raise CheckpointError(
                f"teacher {str(source)!r} is a checkpoint of stage {state['stage']!r}; expected a "
                f"policy of stage {' or '.join(TEACHER_STAGES)} (with privileged encoders mu, delta)"
            )
        models = make_models(state["model"], lookahead=state["stage"] == "lookahead")
        try:
            models.policy.load_state_dict(state["policy"])
            models.value.load_state_dict(state["value"])
        except RuntimeError as err:
            raise CheckpointError(f"the networks in {str(source)!r} do not match its model config: {err}") from err
        teacher = Teacher(
            models,
            dict(state["model"]),
            str(state["stage"]),
            str(source),
            state.get("actuation"),
            state.get("commands"),
        )
    for net in (teacher.models.policy, teacher.models.value):
        freeze(net.to(device))
    return teacher


def _from_export(path: Path, source: str) -> Teacher:
    from torchloco.deploy.export import check_same_actions, load_exported_with_layout
    from torchloco.modules.exported import models_from_exported

    scripted, layout = load_exported_with_layout(path, repr(str(path)))
    names = [s["key"] for s in layout.get("inputs", [])]
    blind = ["proprio", "priv/extrinsics", "priv/h_t"]
    if names not in (blind, blind + ["priv/h_ahead"]):
        raise CheckpointError(
            f"teacher {source!r} reads {names}; expected a privileged blind policy ({blind}) or a "
            "lookahead one (+ priv/h_ahead): a policy that already runs behind g_0 cannot teach it"
        )
    lookahead = "priv/h_ahead" in names
    try:
        models, cfg = models_from_exported(scripted.state_dict(), lookahead=lookahead)
    except (ValueError, RuntimeError) as err:
        raise CheckpointError(f"cannot rebuild the networks of {source!r}: {err}") from err
    check_same_actions(models.policy, scripted, int(layout["obs_dim"]), source)
    return Teacher(
        models, cfg, "lookahead" if lookahead else "blind", source, layout.get("actuation"), layout.get("commands")
    )


def teacher_state(teacher: Teacher) -> dict[str, Any]:
    """What a later stage's checkpoint keeps of its teacher, so that it resumes without the original file."""
    return {
        "model": teacher.model_cfg,
        "stage": teacher.stage,
        "source": teacher.source,
        "actuation": teacher.actuation,
        "commands": teacher.commands,
        "policy": teacher.models.policy.state_dict(),
        "value": teacher.models.value.state_dict(),
    }


def teacher_from_state(state: dict[str, Any], device: str | torch.device = "cpu") -> Teacher:
    """The :class:`Teacher` that :func:`teacher_state` saved."""
    models = make_models(state["model"], lookahead=state["stage"] == "lookahead")
    models.policy.load_state_dict(state["policy"])
    models.value.load_state_dict(state["value"])
    for net in (models.policy, models.value):
        freeze(net.to(device))
    return Teacher(
        models,
        dict(state["model"]),
        str(state["stage"]),
        str(state["source"]),
        state.get("actuation"),
        state.get("commands"),
    )
