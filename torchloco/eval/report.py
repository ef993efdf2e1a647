"""What an evaluation reports: the metrics averaged over episodes, per terrain kind, climbing success on
up-hill terrain, and one CSV row per episode."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import torch

from torchloco.configutil import write_json
from torchloco.eval import metrics
from torchloco.sim.config import TERRAIN_KINDS  # names of the ``log/terrain_kind`` values, in order

METRICS = (
    "success_rate",
    "time_to_fall",
    "distance",
    "vx_error",
    "smoothness",
    "energy",
    "episode_length",
    "fall_rate",
)
UP_KINDS = ("stairs_up", "incline_up")
CLIMB_MIN = 0.05
"""[m] terrain height an up-hill episode must gain to count as climbing (the first tread of a riser of
5 cm or more). A blind robot that walks to the first riser and stands there survives its episode, and
``success`` alone scores that as a success."""


def climbing_success(per: dict[str, torch.Tensor]) -> torch.Tensor | None:
    """``success``, but an up-hill episode (``UP_KINDS``) must also have gained ``CLIMB_MIN`` of height
    ``[E]``; None without ``height_change`` (an env without terrain heights)."""
    if "height_change" not in per:
        return None
    return per["success"] * (~up_hill(per) | (per["height_change"] >= CLIMB_MIN)).float()


def up_hill(per: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.isin(per["terrain_kind"], torch.tensor([TERRAIN_KINDS.index(k) for k in UP_KINDS]))


def mean_metrics(per: dict[str, torch.Tensor]) -> dict[str, float]:
    names = {"success_rate": "success", "fall_rate": "fell"}
    out = {m: float(per[names.get(m, m)].mean()) for m in METRICS}
    if "yaw_rate_error" in per:
        out["yaw_rate_error"] = float(per["yaw_rate_error"].mean())
    return out


def by_kind(per: dict[str, torch.Tensor]) -> dict[str, dict[str, float]]:
    out = {}
    for k in per["terrain_kind"].unique().tolist():
        sel = per["terrain_kind"] == k
        name = TERRAIN_KINDS[k] if 0 <= k < len(TERRAIN_KINDS) else str(k)
        out[name] = {
            "episodes": int(sel.sum()),
            "success_rate": float(per["success"][sel].mean()),
            "time_to_fall": float(per["time_to_fall"][sel].mean()),
            "distance": float(per["distance"][sel].mean()),
        }
        if "height_change" in per:
            out[name]["height_change"] = float(per["height_change"][sel].mean())
            if name in UP_KINDS:
                out[name]["climbed"] = float((per["height_change"][sel] >= CLIMB_MIN).float().mean())
                out[name]["climbing_success_rate"] = float(climbing_success(per)[sel].mean())
        if "cause" in per:
            out[name]["fall_causes"] = metrics.cause_shares(per["cause"][sel])
    return out


def write_csv(path: str, per: dict[str, torch.Tensor]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    numeric = ["time_to_fall", "distance", "vx_error", "smoothness", "energy"] + [
        k for k in ("yaw_rate_error", "height_change") if k in per
    ]
    cols = ["episode", "env", "terrain_kind", "success", "fell", "episode_length", *numeric] + (
        ["fall_cause"] if "cause" in per else []
    )
    with open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(len(per["success"])):
            k = int(per["terrain_kind"][i])
            w.writerow(
                [
                    i,
                    int(per["env"][i]),
                    TERRAIN_KINDS[k] if 0 <= k < len(TERRAIN_KINDS) else k,
                    int(per["success"][i]),
                    int(per["fell"][i]),
                    int(per["episode_length"][i]),
                    *(f"{float(per[c][i]):.6g}" for c in numeric),
                    *([metrics.cause_names(int(per["cause"][i]))] if "cause" in per else []),
                ]
            )


def write_summary(path: str | os.PathLike, summary: dict[str, Any]) -> Path:
    """``summary`` as JSON at ``path``: a temp file beside it, then a rename, so a crash (or a second
    evaluation killed mid-write) leaves the previous file whole or none, never half of one."""
    return write_json(path, summary, strict=False)
