"""How a student run (``+stage=student``) starts: PPO goes on training the deployable policy of an adaptation
run, ``g_0`` behind its teacher's head, on its own reward.

DAgger (the adaptation stage) teaches ``g_0`` to estimate the teacher's latents, but the head was trained on
the exact latents: where ``g_0`` can only guess (the riser the feet have not touched yet) the head acts on a
wrong ``gamma_t`` it never met. Here the head learns to act on ``g_0``'s estimates. ``g_0`` stays frozen, so
its latents keep meaning the teacher's ``z_t`` and ``gamma_t``: they are the labels of cross-modal
supervision, and the vision module ``g_i`` is trained to predict them. Because ``g_0`` is frozen the PPO loss
runs the head alone on the latents the collector logged (``LATENT_Z``, ``LATENT_GAMMA_NOW``) instead of
running ``g_0`` on every history again. The critic reads privileged state (``model.critic_inputs``); an
export carries none, so a fresh one warms up first (``train.critic_warmup_iterations``). The stage holds the
head to a frozen copy of its start (``algo.imitation.reference=start``, ``conf/stage/student.yaml``): on its
own reward alone the stairs student learned to stand still.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from torchloco.checkpoint import CheckpointError, is_torchscript, load_checkpoint
from torchloco.modules import Models, freeze, make_models, make_policy
from torchloco.modules.adaptation import AdaptationConfig, deployable_policy, make_adaptation_module
from torchloco.modules.factory import policy_from_checkpoint
from torchloco.pretrained import resolve
from torchloco.trainers.imitation_reference import FLAT_PHASE, START

STAGE = "student"
SOURCE_STAGES = ("adaptation", STAGE)
"""Checkpoints a student run starts from: an adaptation run's, or another student run's."""
OWN_REFERENCES = (START, FLAT_PHASE)
"""``algo.imitation.reference`` values a student run takes: a copy of its head as its loss runs it."""
_EXPECTED = (
    "expected a deployable policy behind g_0 (an adaptation or student checkpoint, its export, or pretrained:NAME)"
)


@dataclass
class StudentStart:
    """The deployable policy a student run starts from, and what it was trained under."""

    policy: torch.nn.Module
    """``g_0 -> head`` (a lookahead head also has the teacher's ``delta`` on ``h_{t+dt}``)."""
    model_cfg: dict
    """The head's ``ModelConfig`` as a dict (std resolved)."""
    adaptation_cfg: dict
    """``g_0``'s :class:`~torchloco.modules.adaptation.AdaptationConfig` as a dict."""
    lookahead: bool
    teacher: dict[str, Any]
    """``{"stage": blind | lookahead, "source": the teacher g_0 was distilled from (None: not recorded)}``."""
    actuation: dict[str, Any] | None
    commands: dict[str, Any] | None
    source: str

    def record(self) -> dict[str, Any]:
        """What a student checkpoint keeps to rebuild the policy (read by ``policy_from_checkpoint``)."""
        return {"adaptation": dict(self.adaptation_cfg), "teacher": dict(self.teacher)}


def _from_export(path: Path, source: str) -> StudentStart:
    from torchloco.deploy.export import check_same_actions, load_exported_with_layout
    from torchloco.modules.exported import deployable_from_exported

    scripted, layout = load_exported_with_layout(path, f"train.init_from={source!r}")
    try:
        policy, model_cfg, adaptation_cfg = deployable_from_exported(scripted.state_dict(), layout)
    except (ValueError, KeyError, RuntimeError) as err:
        raise CheckpointError(f"train.init_from={source!r}: {_EXPECTED}; {err}") from err
    check_same_actions(policy, scripted, int(layout["obs_dim"]), source)
    lookahead = any(s["key"] == "priv/h_ahead" for s in layout["inputs"])
    teacher = {"stage": "lookahead" if lookahead else "blind", "source": (layout.get("source") or {}).get("teacher")}
    return StudentStart(
        policy, model_cfg, adaptation_cfg, lookahead, teacher, layout.get("actuation"), layout.get("commands"), source
    )


def student_from_state(state: dict[str, Any], source: str) -> StudentStart:
    """The :class:`StudentStart` of an adaptation or student checkpoint's ``state``."""
    if state["stage"] not in SOURCE_STAGES:
        raise CheckpointError(f"train.init_from={source!r} is a {state['stage']} checkpoint; {_EXPECTED}")
    teacher = {"stage": str(state["teacher"]["stage"]), "source": state["teacher"].get("source")}
    return StudentStart(
        policy_from_checkpoint(state, where=source),
        dict(state["model"]),
        dict(state["adaptation"]),
        teacher["stage"] == "lookahead",
        teacher,
        state.get("actuation"),
        state.get("commands"),
        source,
    )


def load_student(source: str | os.PathLike) -> StudentStart:
    """The deployable policy ``source`` names (``train.init_from``), rebuilt as TensorDict modules.

    Raises:
        CheckpointError: ``source`` is missing, unreadable, or not a policy behind ``g_0`` (a blind or
            lookahead policy, a vision checkpoint); the message names it and what was expected.
    """
    if not source:
        raise ValueError(f"the student stage needs train.init_from: {_EXPECTED}")
    path = Path(resolve(source))
    if not path.is_file():
        raise CheckpointError(f"train.init_from={str(source)!r} does not exist (or is not a file); {_EXPECTED}")
    if is_torchscript(path):
        return _from_export(path, str(source))
    return student_from_state(load_checkpoint(path), str(source))


def student_models(start: StudentStart) -> Models:
    """The networks a student run trains: the head behind a frozen ``g_0`` (``policy``), a fresh critic
    (``value``), with ``start``'s weights. ``mu`` and ``delta`` are the blind models' (untrained, unused) but
    for a lookahead head's ``delta`` on ``h_{t+dt}``, which comes with the start and stays frozen."""
    models = make_models(start.model_cfg, lookahead=start.lookahead)
    g0 = freeze(make_adaptation_module(AdaptationConfig.from_mapping(start.adaptation_cfg)))
    policy = deployable_policy(models.policy, g0, models.delta if start.lookahead else None)
    policy.load_state_dict(start.policy.state_dict())
    return dataclasses.replace(models, encoder=g0, policy=policy)


def loss_policy(models: Models) -> torch.nn.Module:
    """The policy the PPO loss runs: the head alone (same weights), reading the latents the collector
    logged; ``g_0`` is frozen, so running it again on each minibatch would give the same values."""
    return make_policy(models.head)


def student_start(stage: str, algo: Any, resume: dict[str, Any] | None, train_cfg: Any) -> StudentStart | None:
    """The policy a run of ``stage`` trains when it is a student run (``None`` otherwise): its checkpoint's
    when it resumes, else ``train.init_from``'s.

    Raises:
        ValueError: ``algo.imitation`` names a policy other than a copy of the run's own (a checkpoint's or
            ``init_from``'s reads other inputs than a student's), or no ``train.init_from`` is given.
        CheckpointError: see :func:`load_student`.
    """
    if stage != STAGE:
        return None
    if algo.imitation.enabled and algo.imitation.reference not in OWN_REFERENCES:
        raise ValueError(
            f"algo.imitation.reference={algo.imitation.reference!r}: a student run is held to a copy of its own "
            f"policy; expected one of {list(OWN_REFERENCES)} (a checkpoint or init_from names a policy with other inputs)"
        )
    if resume is not None:
        return student_from_state(resume, str(train_cfg.resume))
    return load_student(train_cfg.init_from)


def check_student_env(collection: Any, start: StudentStart, record: dict | None, say: Any) -> dict[str, Any]:
    """Check that the env gives the history ``g_0`` reads; returns the run's ``init_from`` record (``record``,
    a resumed run's, or a new one, announced with ``say``)."""
    from torchloco.trainers.adaptation_start import check_history

    check_history(collection.observation_spec, AdaptationConfig.from_mapping(start.adaptation_cfg))
    if record is not None:
        return record
    say(f"started from the deployable policy {start.source}: its head trains behind a frozen g_0")
    return {"source": start.source, "student": True}
