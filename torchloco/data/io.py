"""Opening rollout logs whatever their format: native memmap runs or the authors' CSV + JPEG runs."""

from __future__ import annotations

from pathlib import Path

from torchloco.data.authors import is_authors_run, read_authors
from torchloco.data.log import LogFormatError, RolloutLog
from torchloco.data.native import is_native_run, read_native


def detect_format(path) -> str | None:
    """``"native"``, ``"authors"`` or None for a directory that is not a run."""
    if is_native_run(path):
        return "native"
    if is_authors_run(path):
        return "authors"
    return None


def read_run(path) -> RolloutLog:
    """Read one run directory, detecting its format."""
    fmt = detect_format(path)
    if fmt == "native":
        return read_native(path)
    if fmt == "authors":
        return read_authors(path)
    raise LogFormatError(
        f"{path} is not a rollout log: expected a native run (log.json) or an authors' run (proprioception.csv)"
    )


def find_runs(paths) -> list[Path]:
    """Expand ``paths`` into run directories: a run stays itself, a folder of runs gives its runs (sorted).

    Raises:
        FileNotFoundError: a path does not exist.
        LogFormatError: a path is neither a run nor a folder holding runs.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    runs: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise FileNotFoundError(f"log path {p} does not exist")
        if detect_format(p):
            runs.append(p)
            continue
        inner = sorted(q for q in p.iterdir() if q.is_dir() and detect_format(q)) if p.is_dir() else []
        if not inner:
            raise LogFormatError(
                f"{p} holds no rollout log (no log.json or proprioception.csv in it or its sub-folders)"
            )
        runs += inner
    names = [r.name for r in runs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise LogFormatError(f"run names must be unique (they key the train/validation split), repeated: {dup}")
    return runs
