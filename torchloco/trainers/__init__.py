"""Training loops, one small function per stage.

Each stage module exposes ``run(cfg) -> dict`` (a summary that the recipe prints as a JSON line).
Stages are imported lazily so that, e.g., the CMS stage runs without Newton installed.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

STAGES: dict[str, str] = {
    "blind": "torchloco.trainers.ppo",
    "lookahead": "torchloco.trainers.ppo",
    "student": "torchloco.trainers.ppo",
    "eval": "torchloco.eval.run",
    "table1": "torchloco.eval.table1",
    "adaptation": "torchloco.trainers.adaptation",
    "collect": "torchloco.trainers.collect",
    "cms": "torchloco.trainers.cms",
    "lifelong": "torchloco.trainers.lifelong",
    "prism": "torchloco.trainers.prism",
}


def get_stage(name: str) -> Callable[[Any], dict]:
    """Return the ``run(cfg)`` function of stage ``name``."""
    if name not in STAGES:
        raise ValueError(f"unknown stage {name!r}; expected one of {sorted(STAGES)}")
    return importlib.import_module(STAGES[name]).run
