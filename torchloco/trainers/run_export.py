"""What a PPO run exports at its end: the final policy, or with ``train.export_average=K`` the mean of its
last K checkpoints (:mod:`~torchloco.trainers.averaging`), saved beside them as ``average_lastK.pt``.

Single checkpoints swing by tens of points from one to the next (docs/benchmarks.md#time-to-walk), so a
recipe may make the averaged tail its result; it says so in its summary (``export_averaged_from``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Callable

import torch

__all__ = ["export_run"]


def export_run(
    policy: torch.nn.Module,
    run_dir: Path,
    checkpoints: list[Path],
    average: int,
    actuation: dict,
    commands: dict,
    say: Callable[[str], None],
) -> tuple[Path, dict[str, Any] | None]:
    """Write ``<run_dir>/export/policy.pt``; returns its path and the averaged checkpoint's state (``None``:
    the final policy was exported, with ``average`` < 2 or fewer than two checkpoints kept)."""
    from torchloco.deploy.export import export_policy
    from torchloco.trainers.averaging import save_average

    averaged = None
    tail = checkpoints[-average:] if average >= 2 else []
    if average >= 2 and len(tail) < 2:
        say(f"train.export_average={average}: only {len(tail)} checkpoint kept; exporting the final policy")
    elif tail:
        out = run_dir / "checkpoints" / f"average_last{average}.pt"
        averaged = save_average(tail, out, overwrite=True)
        say(f"exporting the mean of the last {len(tail)} checkpoints ({out})")
        policy = copy.deepcopy(policy)
        policy.load_state_dict(averaged["policy"])
    path = run_dir / "export" / "policy.pt"
    export_policy(policy, path, actuation=actuation, commands=commands)
    return path, averaged
