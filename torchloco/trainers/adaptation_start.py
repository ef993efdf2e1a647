"""Where an adaptation run starts: the checkpoint it resumes and the teacher it trains on, checked against
the run's settings before anything is built, and where its ``g_0`` starts: at random (the released
recipe) or from the ``g_0`` of an earlier adaptation run (``adaptation.init_g0_from``).

``g_0`` estimates the latents of the frozen ``mu`` and ``delta``. A lookahead policy trained from a
blind policy keeps that policy's ``mu`` and ``delta``, so the blind policy's ``g_0`` already estimates
the latents it reads: a short run on the lookahead teacher then fits ``g_0`` to the states that
policy visits, instead of training it from scratch (millions of frames). The start is only allowed
when the encoders really are the same, weight for weight.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from torchloco import keys
from torchloco.checkpoint import CheckpointError, is_torchscript, load_checkpoint
from torchloco.modules.adaptation import AdaptationConfig, make_adaptation_module
from torchloco.trainers.teacher import Teacher, load_teacher, teacher_from_state


STAGE = "adaptation"


def load_resume(path: str, model: AdaptationConfig) -> dict[str, Any]:
    """The adaptation checkpoint ``path`` (``train.resume``); refused when it is another stage's or holds a
    ``g_0`` of other settings than ``model`` (``adaptation.model``)."""
    state = load_checkpoint(path, stage=STAGE)
    saved = AdaptationConfig.from_mapping(state["adaptation"])
    if saved != model:
        raise CheckpointError(
            f"checkpoint {path!r} holds g_0 of {saved.to_dict()}; this run's adaptation.model is {model.to_dict()}"
        )
    return state


def check_teacher_fits(model: AdaptationConfig, teacher: Teacher) -> None:
    """Raise a ValueError when ``g_0``'s sizes are not the ones the teacher reads (proprio, ``z``, ``gamma_t``)."""
    mc = teacher.model_cfg
    if (model.obs_dim, model.z_dim, model.gamma_dim) != (
        int(mc["proprio_dim"]),
        int(mc["z_dim"]),
        int(mc["gamma_dim"]),
    ):
        raise ValueError(
            f"adaptation.model has obs_dim={model.obs_dim}, z_dim={model.z_dim}, gamma_dim={model.gamma_dim}; "
            f"the teacher {teacher.source!r} reads proprio {mc['proprio_dim']} and latents z {mc['z_dim']}, "
            f"gamma {mc['gamma_dim']}"
        )


def check_history(spec: Any, model: AdaptationConfig) -> None:
    """Raise a ValueError when the env's observation ``spec`` has no proprio history of the shape ``g_0`` reads."""
    if keys.PROPRIO_HISTORY not in spec.keys(True, True):
        raise ValueError(
            f"the env produces no proprio_history; set env.proprio_history={model.history} "
            "(conf/stage/adaptation.yaml does)"
        )
    shape = tuple(spec[keys.PROPRIO_HISTORY].shape[-2:])
    if shape != (model.history, model.obs_dim):
        raise ValueError(
            f"env.proprio_history gives histories of shape {shape}; g_0 is built for "
            f"({model.history}, {model.obs_dim}) (adaptation.model.history)"
        )


def trained_on(path: Path, source: str, what: str = "adaptation.init_g0_from") -> tuple[str, dict]:
    """The teacher that the ``g_0`` of ``path`` (given as ``what=source``) was trained on, and that teacher's
    encoder weights (``{"mu": ..., "delta": ...}``)."""
    if is_torchscript(path):  # an export names its teacher in its layout
        teacher = (json.loads(path.with_suffix(".json").read_text()).get("source") or {}).get("teacher")
        if not teacher:
            raise CheckpointError(
                f"{what}={source!r}: its layout ({path.with_suffix('.json')}) does not say which "
                "teacher its g_0 was trained on (source.teacher), so its encoders cannot be checked"
            )
        return str(teacher), load_teacher(teacher).models.encoders_state_dict()
    state = load_checkpoint(path)["teacher"]  # an adaptation checkpoint carries its teacher
    return str(state.get("source")), teacher_from_state(state).models.encoders_state_dict()


def differing_weights(ours: dict, theirs: dict, nets: tuple[str, ...]) -> list[str]:
    """``net.key`` of every weight of ``ours[net]`` that ``theirs[net]`` lacks or holds otherwise (encoder states)."""
    return [
        f"{net}.{k}"
        for net in nets
        for k, v in ours[net].items()
        if k not in theirs[net] or theirs[net][k].shape != v.shape or not torch.equal(theirs[net][k].cpu(), v.cpu())
    ]


def check_same_terrain_latents(first: str, second: str, names: tuple[str, str]) -> None:
    """The ``g_0`` of ``first`` and of ``second`` estimate the same ``gamma_t``: their teachers share ``delta``
    (a lookahead teacher keeps its blind policy's). ``names``: the two settings, for the message.

    Raises:
        ValueError: the teachers' ``delta`` differ, naming both teachers.
    """
    from torchloco.pretrained import resolve

    (a, enc_a), (b, enc_b) = (trained_on(Path(resolve(s)), s, n) for s, n in zip((first, second), names))
    if differing_weights(enc_a, enc_b, ("delta",)) or enc_a["delta"].keys() != enc_b["delta"].keys():
        raise ValueError(
            f"{names[0]}={first!r} and {names[1]}={second!r} estimate gamma_t in two latent spaces: their g_0s were "
            f"trained on the terrain encoders (delta) of {a!r} and of {b!r}, which differ; expected the g_0s of one "
            "blind policy and of a lookahead policy trained from it"
        )


def _hydra(value: Any) -> str:
    """``value`` as a Hydra override writes it."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def g0_start(source: str, teacher: Teacher, model: AdaptationConfig) -> dict[str, Any]:
    """The state of ``g_0`` to start from: the ``g_0`` of ``source`` (an adaptation checkpoint, its export
    or ``pretrained:NAME``), checked to fit ``model`` and to estimate the latents of ``teacher``'s encoders.

    Raises:
        CheckpointError: ``source`` is missing or holds no ``g_0``.
        ValueError: its ``g_0`` has another architecture, or was trained on other encoders.
    """
    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.pretrained import resolve

    loaded = tensordict_policy(source)  # an export is rebuilt as TensorDict modules and checked against it
    found = adaptation_module(loaded.module)
    if found is None:
        raise CheckpointError(
            f"adaptation.init_g0_from={source!r} holds no g_0; expected an adaptation checkpoint, its export "
            "or pretrained:NAME (e.g. pretrained:blind_stairs_g0)"
        )
    state = found.state_dict()
    try:
        make_adaptation_module(model).load_state_dict(state)
    except RuntimeError as err:
        raise ValueError(
            f"adaptation.init_g0_from={source!r} holds a g_0 of another architecture than this run's "
            f"adaptation.model {model.to_dict()}: {str(err).splitlines()[0]}"
        ) from err
    # settings the weights' shapes do not show (the windows, the activation): the same weights would compute
    # something else
    theirs, ours = found.module.cfg.to_dict(), model.to_dict()
    differ = [k for k in ours if theirs.get(k) != ours[k]]
    if differ:
        was = ", ".join(f"{k}={theirs.get(k)}" for k in differ)
        fix = " ".join(f"adaptation.model.{k}={_hydra(theirs.get(k))}" for k in differ)
        raise ValueError(
            f"adaptation.init_g0_from={source!r} holds a g_0 built with {was}; this run's adaptation.model has "
            f"{', '.join(f'{k}={ours[k]}' for k in differ)}; set {fix} to continue it"
        )
    teacher_name, encoders = trained_on(Path(resolve(source)), source)
    ours = teacher.models.encoders_state_dict()
    differ = differing_weights(ours, encoders, ("mu", "delta"))
    if differ:
        raise ValueError(
            f"adaptation.init_g0_from={source!r}: its g_0 was trained on the encoders of {teacher_name!r}, and the "
            f"teacher {teacher.source!r} has other ones ({differ[:3]} differ); its estimates would be of other "
            "latents. Start g_0 at random (adaptation.init_g0_from=null) or from a g_0 of this teacher's blind policy"
        )
    return state
