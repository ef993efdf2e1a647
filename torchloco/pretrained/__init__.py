"""Small trained models shipped with torchloco, loadable by name wherever a checkpoint is read.

    python recipes/evaluate.py --checkpoint pretrained:blind_stairs_g0
    python recipes/train.py +stage=adaptation train.init_from=pretrained:blind_stairs

Each model in this folder is an exported TorchScript file (``NAME.pt``) with its input layout
(``NAME.json``), a PPO checkpoint (``NAME_ckpt.pt``: a start for ``train.init_from``), a CMS checkpoint of
``g_i`` (``NAME.pt``), or a vision system file alone (``NAME.json``, ``eval/system.py``: a lookahead policy
behind ``g_0`` and a ``g_i``, composed by reference).
:data:`MODELS` lists them with what they are; :func:`path` resolves a name, :func:`resolve` turns any
``pretrained:NAME`` string into the file's path and leaves other paths alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PREFIX = "pretrained:"
HERE = Path(__file__).resolve().parent

MODELS: dict[str, str] = {
    "blind_stairs": "Blind policy pi_blind with mu and delta (privileged inputs: e_t, h_t), trained by PPO on one GPU "
    "in 16.8 minutes on stairs (10% flat); the teacher of blind_stairs_g0 (docs/blind.md).",
    "blind_mixed": "blind_stairs trained on for 59 M frames (one GPU, 6.5 minutes) on the paper's terrain: fractal ground, "
    "inclines and stairs, 10% flat (+experiment=blind_mixed_gpu); the 0 cm row and the start of Table I on that "
    "terrain (docs/lookahead.md).",
    "blind_mixed_ckpt": "The PPO checkpoint behind blind_mixed (actor, critic, observation normaliser): the start of "
    "lookahead_15cm and of every Table I run, whose critic needs no warm-up from it (docs/lookahead.md).",
    "blind_stairs_g0": "blind_stairs behind its adaptation module g_0 (DAgger, 55 minutes on a 2-core CPU): reads "
    "proprio and the 50-step proprio history only, deployable on a robot (docs/adaptation.md).",
    "blind_mixed_g0": "blind_mixed behind its own g_0 (DAgger, 60 M frames, 5.6 minutes on one H200, "
    "+experiment=adaptation_blind_mixed): deployable, the day-0 system of the CMS loop on the paper's terrain "
    "(+experiment=lifelong_mixed_cpu; docs/adaptation.md).",
    "blind_flat_cpu": "Blind policy trained on flat ground in 30 minutes on a 2-core CPU (docs/blind.md).",
    "lookahead_stairs_15cm": "Lookahead policy pi(x_t, z_t, gamma_t, gamma_{t+dt}) at d = 15 cm, fine-tuned from "
    "blind_stairs (mu and delta frozen) in 10 minutes on a 2-core CPU; privileged inputs e_t, h_t, h_{t+dt} "
    "(docs/lookahead.md).",
    "lookahead_stairs_15cm_g0": "lookahead_stairs_15cm behind g_0 (blind_stairs_g0's, fitted by 5 minutes of "
    "DAgger): z_t and gamma_t from proprioception; gamma_{t+dt} from the vision module g_i, or from the "
    "simulator when no g_i is given (docs/cms.md).",
    "lookahead_15cm": "Lookahead policy at d = 15 cm on the paper's terrain (fractal ground, inclines, stairs, 10% flat), "
    "fine-tuned from blind_mixed_ckpt (mu and delta frozen) for 35 M frames on one GPU: Table I's 15 cm row "
    "(+experiment=lookahead_15cm model.lookahead_actor_hidden=[128,128]; privileged inputs e_t, h_t, h_{t+dt}; "
    "docs/lookahead.md).",
    "lookahead_15cm_g0": "lookahead_15cm behind its own g_0 (DAgger, 60 M frames, 3.8 minutes on one H100, "
    "+experiment=adaptation_lookahead_15cm): z_t and gamma_t from proprioception, gamma_{t+dt} from g_i or the "
    "simulator; the pair the vision system deploys (docs/adaptation.md).",
    "vision_sim": "The vision system of the simulated CMS loop: lookahead_stairs_15cm_g0 with vision_sim_g_i feeding "
    "gamma_{t+dt} from the egocentric camera (day 2 of +experiment=lifelong_stairs_cpu, seed 0; docs/cms.md).",
    "vision_sim_g_i": "The vision module g_i of vision_sim (ShuffleNetV2 x0.5 on grey frames 48 x 36: the current one, "
    "-4 and -8 at 15 Hz, with the IMU history), a CMS checkpoint: a start for cms.finetune.checkpoint (docs/cms.md).",
}
"""Shipped names and what each is."""


def _file(name: str) -> Path:
    """``NAME.pt`` (an export beside its layout ``NAME.json``, or a CMS checkpoint), else ``NAME.json``
    (a vision system file, which has no ``.pt`` of its own)."""
    pt = HERE / f"{name}.pt"
    return pt if pt.is_file() else HERE / f"{name}.json"


def names() -> list[str]:
    """The shipped models' names whose files are present, sorted."""
    return sorted(n for n in MODELS if _file(n).is_file())


def path(name: str) -> Path:
    """The file of shipped model ``name``.

    Raises:
        KeyError: ``name`` is not a shipped model; the message lists the available names.
    """
    if name not in names():
        raise KeyError(f"no pretrained model {name!r}; available: {', '.join(names()) or 'none'}")
    return _file(name)


def resolve(value: str | os.PathLike) -> str | os.PathLike:
    """``pretrained:NAME`` -> the shipped file's path (as a string); any other value is returned as it is."""
    if isinstance(value, str) and value.startswith(PREFIX):
        return str(path(value[len(PREFIX) :]))
    return value


def describe() -> str:
    """One line per shipped model: name and description."""
    return "\n".join(f"{n}: {MODELS[n]}" for n in names())
