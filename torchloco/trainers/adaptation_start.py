"""Where an adaptation run's ``g_0`` starts: at random (the released recipe) or from the ``g_0`` of an
earlier adaptation run (``adaptation.init_g0_from``).

``g_0`` estimates the latents of the frozen ``mu`` and ``delta``. A lookahead policy trained from a
blind policy keeps that policy's ``mu`` and ``delta``, so the blind policy's ``g_0`` already estimates
the latents it reads: a short run on the lookahead teacher then fits ``g_0`` to the states that
policy visits, instead of training it from scratch (millions of frames). The start is only allowed
when the encoders really are the same, weight for weight.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import torch

from torchloco.checkpoint import CheckpointError, load_checkpoint
from torchloco.modules.adaptation import AdaptationConfig, AdaptationNet
from torchloco.trainers.teacher import Teacher, load_teacher, teacher_from_state


def _g0_of_export(path: Path, source: str) -> tuple[dict, dict, str]:
    """``(g_0 state, its AdaptationConfig dict, the teacher it was trained on)`` of a deployable export."""
    from tensordict.nn import TensorDictModule

    from torchloco.modules.exported import deployable_from_exported

    layout = json.loads(path.with_suffix(".json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scripted = torch.jit.load(str(path), map_location="cpu")
    try:
        policy, _, adaptation = deployable_from_exported(scripted.state_dict(), layout)
    except (ValueError, RuntimeError, KeyError) as err:
        raise CheckpointError(f"adaptation.init_g0_from={source!r}: not a policy behind g_0 ({err})") from err
    g0 = [m for m in policy.modules() if isinstance(m, TensorDictModule) and isinstance(m.module, AdaptationNet)]
    teacher = (layout.get("source") or {}).get("teacher")
    if not teacher:
        raise CheckpointError(
            f"adaptation.init_g0_from={source!r}: its layout ({path.with_suffix('.json')}) does not say which "
            "teacher its g_0 was trained on (source.teacher), so its encoders cannot be checked"
        )
    return g0[0].state_dict(), adaptation, str(teacher)


def g0_start(source: str, teacher: Teacher, model: AdaptationConfig) -> dict[str, Any]:
    """The state of ``g_0`` to start from: the ``g_0`` of ``source`` (an adaptation checkpoint, its export
    or ``pretrained:NAME``), checked to fit ``model`` and to estimate the latents of ``teacher``'s encoders.

    Raises:
        CheckpointError: ``source`` is missing or holds no ``g_0``.
        ValueError: its ``g_0`` has another architecture, or was trained on other encoders.
    """
    from torchloco.pretrained import resolve

    path = Path(resolve(source))
    if not path.is_file():
        raise CheckpointError(
            f"adaptation.init_g0_from={source!r} does not exist; expected an adaptation checkpoint, its export "
            "or pretrained:NAME (e.g. pretrained:blind_stairs_g0)"
        )
    if path.with_suffix(".json").is_file():
        state, arch, trained_on = _g0_of_export(path, source)
        encoders = load_teacher(trained_on).models.encoders_state_dict()
    else:
        ckpt = load_checkpoint(path)
        if ckpt.get("stage") != "adaptation":
            raise CheckpointError(
                f"adaptation.init_g0_from={source!r} is a checkpoint of stage {ckpt.get('stage')!r}; expected "
                "an adaptation checkpoint (or its export)"
            )
        state, arch = ckpt["g0"], ckpt["adaptation"]
        trained_on = str(ckpt["teacher"].get("source"))
        encoders = teacher_from_state(ckpt["teacher"]).models.encoders_state_dict()
    if AdaptationConfig.from_mapping(arch) != model:
        raise ValueError(
            f"adaptation.init_g0_from={source!r} holds g_0 of {AdaptationConfig.from_mapping(arch).to_dict()}; "
            f"this run's adaptation.model is {model.to_dict()}"
        )
    ours = teacher.models.encoders_state_dict()
    differ = [
        f"{net}.{k}"
        for net in ("mu", "delta")
        for k, v in ours[net].items()
        if k not in encoders[net]
        or encoders[net][k].shape != v.shape
        or not torch.equal(encoders[net][k].cpu(), v.cpu())
    ]
    if differ:
        raise ValueError(
            f"adaptation.init_g0_from={source!r}: its g_0 was trained on the encoders of {trained_on!r}, and the "
            f"teacher {teacher.source!r} has other ones ({differ[:3]} differ); its estimates would be of other "
            "latents. Start g_0 at random (adaptation.init_g0_from=null) or from a g_0 of this teacher's blind policy"
        )
    return state
