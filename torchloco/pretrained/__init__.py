"""Small trained models shipped with torchloco, loadable by name wherever a checkpoint is read.

    python recipes/evaluate.py --checkpoint pretrained:blind_stairs_g0
    python recipes/train.py +stage=adaptation train.init_from=pretrained:blind_stairs

Each model is an exported TorchScript file (``NAME.pt``) with its input layout (``NAME.json``) in this
folder. :data:`MODELS` lists them with what they are; :func:`path` resolves a name,
:func:`resolve` turns any ``pretrained:NAME`` string into the file's path and leaves other paths alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PREFIX = "pretrained:"
HERE = Path(__file__).resolve().parent

MODELS: dict[str, str] = {
    "blind_stairs": "Blind policy pi_blind with mu and delta (privileged inputs: e_t, h_t), trained by PPO on one GPU "
    "in 16.8 minutes on stairs (10% flat); the teacher of blind_stairs_g0 (docs/blind.md).",
    "blind_stairs_g0": "blind_stairs behind its adaptation module g_0 (DAgger, 55 minutes on a 2-core CPU): reads "
    "proprio and the 50-step proprio history only, deployable on a robot (docs/adaptation.md).",
    "blind_flat_cpu": "Blind policy trained on flat ground in 30 minutes on a 2-core CPU (docs/blind.md).",
    "lookahead_stairs_15cm": "Lookahead policy pi(x_t, z_t, gamma_t, gamma_{t+dt}) at d = 15 cm, fine-tuned from "
    "blind_stairs (mu and delta frozen) in 10 minutes on a 2-core CPU; privileged inputs e_t, h_t, h_{t+dt} "
    "(docs/lookahead.md).",
    "lookahead_stairs_15cm_g0": "lookahead_stairs_15cm behind g_0 (blind_stairs_g0's, fitted by 5 minutes of "
    "DAgger): z_t and gamma_t from proprioception; gamma_{t+dt} from the vision module g_i, or from the "
    "simulator when no g_i is given (docs/cms.md).",
}
"""Shipped names and what each is."""


def names() -> list[str]:
    """The shipped models' names whose files are present, sorted."""
    return sorted(n for n in MODELS if (HERE / f"{n}.pt").is_file())


def path(name: str) -> Path:
    """The file of shipped model ``name``.

    Raises:
        KeyError: ``name`` is not a shipped model; the message lists the available names.
    """
    if name not in names():
        raise KeyError(f"no pretrained model {name!r}; available: {', '.join(names()) or 'none'}")
    return HERE / f"{name}.pt"


def resolve(value: str | os.PathLike) -> str | os.PathLike:
    """``pretrained:NAME`` -> the shipped file's path (as a string); any other value is returned as it is."""
    if isinstance(value, str) and value.startswith(PREFIX):
        return str(path(value[len(PREFIX) :]))
    return value


def describe() -> str:
    """One line per shipped model: name and description."""
    return "\n".join(f"{n}: {MODELS[n]}" for n in names())
