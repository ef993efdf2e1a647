"""TorchRL loggers of a training run (``train.loggers``: csv, tensorboard, ...) and how every stage writes to them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable


def make_loggers(log_dir: str | Path, kinds: Iterable[str], name: str | None = None) -> list:
    """One ``torchrl.record.loggers`` logger per kind, each writing under ``log_dir/<name>`` (default: the kind)."""
    from torchrl.record.loggers import get_logger

    made = (get_logger(kind, logger_name=str(log_dir), experiment_name=name or kind) for kind in kinds)
    return [lg for lg in made if lg is not None]


def log_scalars(loggers: Iterable, values: dict[str, Any], step: int) -> None:
    """Every finite number of ``values`` to every logger at ``step`` (text, lists and NaN are left out)."""
    scalars = {k: float(v) for k, v in values.items() if isinstance(v, (int, float)) and math.isfinite(float(v))}
    for lg in loggers:
        for k, v in scalars.items():
            lg.log_scalar(k, v, step=step)
