"""What a PPO run exports at its end: the final policy, or with ``train.export_average=K`` the mean of its
last K checkpoints (:mod:`~torchloco.trainers.averaging`), saved beside them as ``average_lastK.pt``, or
with a ``select:`` node the checkpoint a screen chose (:mod:`torchloco.eval.select`).

Single checkpoints swing by tens of points from one to the next (docs/benchmarks.md#time-to-walk), so a
recipe may make the averaged tail or a screened choice its result; it says so in its summary
(``export_averaged_from``, ``export_selected``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Callable

import torch

__all__ = [
    "export_run",
    "RUN_BUDGETS",
    "earlier_checkpoints",
    "export_selection",
    "run_candidates",
    "select_for_export",
]

RUN_BUDGETS = ("max_frames", "max_total_minutes")
"""The stops that end a run (not a segment of it, ``train.max_minutes``): only they run the screen."""


def export_selection(node: Any, tc: Any) -> Any:
    """The run's ``select:`` node as a :class:`~torchloco.eval.select.SelectConfig` (``None``: none), checked
    against ``tc`` (the ``train`` config): a screen and ``train.export_average`` exclude each other."""
    from torchloco.eval.select import select_config

    sc = select_config(node)
    if sc is not None and tc.export_average >= 2:
        raise ValueError(
            f"train.export_average = {tc.export_average} and a select: node; choose one way to pick the export"
        )
    return sc


def earlier_checkpoints(resumed: dict[str, Any] | None, resume_path: Any) -> list[Path]:
    """The kept checkpoints of the run's earlier segments that still exist, oldest first: the ones the
    resumed checkpoint lists (``run_checkpoints``) and itself. They are candidates for the export (average or
    screen) but never pruned: they may lie in another run's folder."""
    if resumed is None:
        return []
    from torchloco.pretrained import resolve

    listed = [Path(p) for p in resumed.get("run_checkpoints", [])] + [Path(resolve(resume_path))]
    return [p for p in dict.fromkeys(listed) if p.is_file()]


def run_candidates(earlier: list[Path], kept: list[Path], keep_last: int) -> list[Path]:
    """The run's kept checkpoints over its segments, oldest first (the newest ``keep_last``; 0: all): what
    the export may average or screen."""
    out = list(dict.fromkeys([*earlier, *kept]))
    return out[-keep_last:] if keep_last > 0 else out


def select_for_export(
    sc: Any,
    candidates: list[Path],
    stopped_by: str,
    cfg: Any,
    device: Any,
    run_dir: Path,
    say: Callable[[str], None],
) -> Path | None:
    """The checkpoint to export by the screen ``sc`` (a :class:`~torchloco.eval.select.SelectConfig`) over
    ``candidates`` (oldest first); ``None``: no screen (none configured, or the stop is not the run's end)."""
    if sc is None:
        return None
    if stopped_by not in RUN_BUDGETS:
        say(f"select: stopped by {stopped_by}, not the run's budget; the screen runs at the run's end")
        return None
    from torchloco.configutil import cfg_get, to_container
    from torchloco.eval.select import choose, screen, write_screen

    shown = candidates[-sc.last :]
    say(f"select: screening the newest {len(shown)} checkpoints on {sorted(sc.tests)} (seed {sc.seed})")
    try:
        rows = screen(shown, to_container(cfg_get(cfg, "env")) or {}, cfg_get(cfg, "model"), str(device), sc, say)
    except (RuntimeError, ValueError, OSError) as err:  # the trained run is not lost to a failed screen
        say(f"select: the screen failed ({type(err).__name__}: {err}); exporting the final policy")
        return None
    chosen = choose(rows, sc)
    path = write_screen(run_dir / "select.json", rows, chosen, sc)
    say(f"select: exporting {chosen['checkpoint']} ({path})")
    return Path(chosen["checkpoint"])


def export_run(
    policy: torch.nn.Module,
    run_dir: Path,
    checkpoints: list[Path],
    average: int,
    actuation: dict,
    commands: dict,
    say: Callable[[str], None],
    selected: Path | None = None,
) -> tuple[Path, dict[str, Any] | None]:
    """Write ``<run_dir>/export/policy.pt``; returns its path and the averaged checkpoint's state (``None``:
    the final policy or the ``selected`` checkpoint's was exported, with ``average`` < 2 or fewer than two
    checkpoints kept)."""
    from torchloco.checkpoint import load_checkpoint
    from torchloco.deploy.export import export_policy
    from torchloco.trainers.averaging import save_average

    averaged = None
    if selected is not None:  # never beside an average (export_selection refuses both)
        policy = copy.deepcopy(policy)
        policy.load_state_dict(load_checkpoint(selected)["policy"])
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
