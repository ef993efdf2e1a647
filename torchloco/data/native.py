"""The native rollout-log format: one directory per run, appended in committed chunks.

Layout of a run directory::

    run_dir/
      log.json               format tag, frame kind, free-form metadata (written once, atomically)
      chunk_000000/          one committed chunk
        steps/               TensorDict memmap of the chunk's step rows (absent when it has none)
        frames/              TensorDict memmap of the chunk's frames (absent when it has none)
        COMMIT.json          row counts and the byte size of every file: written last
      chunk_000001/ ...
      .chunk_000002.tmp/     a chunk being written (ignored by readers)

A chunk is written into a hidden temp directory, its ``COMMIT.json`` marker is written last and
fsynced, then the directory is renamed into place (atomic on POSIX). A crash therefore loses at most
the chunk being written; a chunk whose marker is missing or whose files do not match the marker
(truncated) is dropped on read when it is the last one, and is an error when it is not.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from pathlib import Path

import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.configutil import write_json
from torchloco.data.log import FRAME_KEYS, LogFormatError, RolloutLog, validate_log

FORMAT_TAG = "torchloco-rollout-v1"
LOG_JSON = "log.json"
COMMIT = "COMMIT.json"
_CHUNK_RE = re.compile(r"^chunk_(\d{6})$")


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def is_native_run(path) -> bool:
    """True when ``path`` is a native run directory (has ``log.json`` with our format tag)."""
    p = Path(path) / LOG_JSON
    if not p.is_file():
        return False
    try:
        return json.loads(p.read_text()).get("format") == FORMAT_TAG
    except (OSError, json.JSONDecodeError):
        return False


def _file_sizes(root: Path) -> dict[str, int]:
    return {
        str(p.relative_to(root)): p.stat().st_size for p in sorted(root.rglob("*")) if p.is_file() and p.name != COMMIT
    }


class RolloutWriter:
    """Append-only writer of a native run directory.

    Rows are buffered in memory and written as one committed chunk every ``chunk_steps`` step rows
    (and on :meth:`flush` / :meth:`close`). Usage::

        with RolloutWriter(run_dir, frame_kind="gray", meta={"control_hz": 100}) as w:
            w.append_steps(steps_td)     # TensorDict [n] with the STEP_REQUIRED columns
            w.append_frames(frames_td)   # TensorDict [m]: RUN_TIME, CAMERA_COUNTER, pixels

    Opening an existing run continues it after its last committed chunk (a leftover temp chunk from
    a crash is removed).
    """

    def __init__(self, run_dir, frame_kind: str = "gray", meta: dict | None = None, chunk_steps: int = 2000):
        if frame_kind not in FRAME_KEYS:
            raise ValueError(f"frame_kind {frame_kind!r}, expected one of {sorted(FRAME_KEYS)}")
        if chunk_steps < 1:
            raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
        self.run_dir = Path(run_dir)
        self.frame_kind = frame_kind
        self.chunk_steps = int(chunk_steps)
        self._steps: list[TensorDict] = []
        self._frames: list[TensorDict] = []
        self._n_steps = 0
        self.run_dir.mkdir(parents=True, exist_ok=True)
        log_json = self.run_dir / LOG_JSON
        if log_json.exists():
            info = json.loads(log_json.read_text())
            if info.get("format") != FORMAT_TAG:
                raise LogFormatError(f"{log_json}: format {info.get('format')!r}, expected {FORMAT_TAG!r}")
            if info.get("frame_kind") != frame_kind:
                raise LogFormatError(f"{log_json}: frame_kind {info.get('frame_kind')!r}, writer has {frame_kind!r}")
        else:
            write_json(
                log_json, {"format": FORMAT_TAG, "frame_kind": frame_kind, "meta": meta or {}}, indent=1, strict=False
            )
        for tmp in self.run_dir.glob(".chunk_*.tmp"):
            shutil.rmtree(tmp)
        done = [int(m.group(1)) for p in self.run_dir.iterdir() if (m := _CHUNK_RE.match(p.name))]
        self._next = max(done) + 1 if done else 0

    def append_steps(self, steps: TensorDict) -> None:
        """Queue step rows ``[n]``; writes a chunk once ``chunk_steps`` rows are queued."""
        steps = steps.reshape(-1) if steps.batch_dims != 1 else steps
        self._steps.append(steps.detach().cpu().clone())
        self._n_steps += steps.batch_size[0]
        if self._n_steps >= self.chunk_steps:
            self.flush()

    def append_frames(self, frames: TensorDict) -> None:
        """Queue frames ``[m]`` (written with the next chunk)."""
        frames = frames.reshape(-1) if frames.batch_dims != 1 else frames
        self._frames.append(frames.detach().cpu().clone())

    def flush(self) -> Path | None:
        """Write the queued rows as one committed chunk; return its path (None if nothing queued)."""
        if not self._steps and not self._frames:
            return None
        name = f"chunk_{self._next:06d}"
        tmp = self.run_dir / f".{name}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        counts = {}
        for part, rows in (("steps", self._steps), ("frames", self._frames)):
            td = torch.cat(rows) if rows else None
            counts[part] = 0 if td is None else int(td.batch_size[0])
            if td is not None and counts[part]:
                td.memmap(tmp / part)
        commit = {"name": name, **counts, "files": _file_sizes(tmp)}
        with open(tmp / COMMIT, "w") as f:
            json.dump(commit, f)
            f.flush()
            os.fsync(f.fileno())
        for p in tmp.rglob("*"):
            if p.is_file():
                with open(p, "rb+") as f:
                    os.fsync(f.fileno())
        os.rename(tmp, self.run_dir / name)
        _fsync_dir(self.run_dir)
        self._steps, self._frames, self._n_steps = [], [], 0
        self._next += 1
        return self.run_dir / name

    def close(self) -> None:
        """Flush what is queued."""
        self.flush()

    def __enter__(self) -> "RolloutWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_native(log: RolloutLog, run_dir, chunk_steps: int = 2000) -> Path:
    """Write a whole :class:`RolloutLog` as a native run (frames go with the chunk of their step)."""
    validate_log(log)
    run_dir = Path(run_dir)
    if run_dir.exists() and any(run_dir.iterdir()):
        raise FileExistsError(f"{run_dir} is not empty; native runs are append-only, pick a new directory")
    t_steps = log.steps.get(K.RUN_TIME)
    t_frames = log.frames.get(K.RUN_TIME)
    with RolloutWriter(run_dir, log.frame_kind, log.meta, chunk_steps=chunk_steps) as w:
        n = len(log)
        for start in range(0, max(n, 1), chunk_steps):
            stop = min(start + chunk_steps, n)
            last = stop >= n
            lo = -float("inf") if start == 0 else float(t_steps[start])
            hi = float("inf") if last else float(t_steps[stop])
            sel = (t_frames >= lo) & (t_frames < hi)
            if sel.any():
                w.append_frames(log.frames[sel])
            w.append_steps(log.steps[start:stop])
            w.flush()
    return run_dir


def _chunk_ok(chunk: Path) -> str | None:
    """Return None when the chunk is complete, else why it is not."""
    marker = chunk / COMMIT
    if not marker.is_file():
        return "no commit marker"
    try:
        commit = json.loads(marker.read_text())
    except json.JSONDecodeError:
        return "unreadable commit marker"
    sizes = _file_sizes(chunk)
    if sizes != commit.get("files"):
        diff = sorted(set(sizes.items()) ^ set(commit.get("files", {}).items()))
        return f"files differ from the commit marker (e.g. {diff[:2]})"
    return None


def read_native(run_dir) -> RolloutLog:
    """Read a native run directory into memory, up to its last complete chunk.

    Raises:
        LogFormatError: not a native run, a chunk is missing, or a chunk other than the last is
            incomplete.
    """
    run_dir = Path(run_dir)
    if not is_native_run(run_dir):
        raise LogFormatError(f"{run_dir} is not a native rollout log (no {LOG_JSON} with format {FORMAT_TAG!r})")
    info = json.loads((run_dir / LOG_JSON).read_text())
    for tmp in run_dir.glob(".chunk_*.tmp"):
        warnings.warn(f"{run_dir}: ignoring uncommitted chunk {tmp.name} (an interrupted write)", stacklevel=2)
    chunks = sorted((int(m.group(1)), p) for p in run_dir.iterdir() if (m := _CHUNK_RE.match(p.name)))
    for expect, (idx, p) in enumerate(chunks):
        if idx != expect:
            raise LogFormatError(f"{run_dir}: chunk_{expect:06d} is missing (found {p.name} next)")
    steps, frames = [], []
    for pos, (_, chunk) in enumerate(chunks):
        why = _chunk_ok(chunk)
        if why is not None:
            if pos == len(chunks) - 1:
                warnings.warn(f"{run_dir}: dropping incomplete last chunk {chunk.name} ({why})", stacklevel=2)
                break
            raise LogFormatError(f"{run_dir}: chunk {chunk.name} is incomplete ({why}) and is not the last one")
        commit = json.loads((chunk / COMMIT).read_text())
        for part, out in (("steps", steps), ("frames", frames)):
            if commit[part]:
                td = TensorDict.load_memmap(chunk / part)
                if td.batch_size[0] != commit[part]:
                    raise LogFormatError(f"{chunk}/{part}: {td.batch_size[0]} rows, commit marker says {commit[part]}")
                out.append(td.clone())  # off the memmap: the log is owned by the caller
    if not steps:
        raise LogFormatError(f"{run_dir}: no complete chunk with step rows")
    frame_kind = info.get("frame_kind", "gray")
    if frames:
        frames_td = torch.cat(frames)
    else:
        raise LogFormatError(f"{run_dir}: no frames in any complete chunk")
    log = RolloutLog(
        steps=torch.cat(steps),
        frames=frames_td,
        name=run_dir.name,
        frame_kind=frame_kind,
        meta={**info.get("meta", {}), "format": "native", "path": str(run_dir)},
    )
    try:
        return validate_log(log)
    except LogFormatError as err:  # runs are often all named "run": say which folder
        raise LogFormatError(f"{run_dir}: {err}") from err
