"""Reader and writer for the authors' real-robot log format (the released ROS logger).

One folder per run (``rollout_YY-MM-DD_HH-MM-SS/``) with ``proprioception.csv`` and ``img/``
holding ``frame_%08d.jpg`` (the number is the ``frame_counter`` column). The CSV columns, in the
logger's order (89 in all)::

    time_from_start, rpy_0, rpy_1, joint_angle_0..11, joint_vel_0..11, torque_0..11,
    last_action_0..11, foot_force_0..3, command_0..3, prop_latent_0..9, control_latent_0..9,
    imu_g_0..2, imu_a_0..2, fall_prob, frame_counter, depth_frame_counter, front_frame_counter

A header row with these names is read by name (extra columns are ignored); a file without a header
must have exactly these 89 columns in this order. ``prop_latent`` is ``g_0``'s estimate
``[z (8), gamma_t (1), gamma_{t+dt} (1)]``. Frames are matched to rows by ``frame_counter``: the
frame numbered ``c`` is the image ``img/frame_{c:08d}.jpg`` and its time is that of the first row
carrying ``c`` -- never the sorted order of the files. A run is one episode; it has no base-velocity
estimate, so the CMS labels fall back to time mode (or commanded velocity, see ``data.labels``).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import cv2
import numpy as np
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data.log import LogFormatError, RolloutLog, check_strictly_increasing, validate_log

CSV_NAME = "proprioception.csv"
IMG_DIR = "img"
FRAME_PATTERN = "frame_{:08d}.jpg"

GROUPS: list[tuple[str, int]] = [
    ("time_from_start", 1),
    ("rpy", 2),
    ("joint_angle", 12),
    ("joint_vel", 12),
    ("torque", 12),
    ("last_action", 12),
    ("foot_force", 4),
    ("command", 4),
    ("prop_latent", 10),
    ("control_latent", 10),
    ("imu_g", 3),
    ("imu_a", 3),
    ("fall_prob", 1),
    ("frame_counter", 1),
    ("depth_frame_counter", 1),
    ("front_frame_counter", 1),
]
"""Column groups (name, width) in the logger's order; a group of width > 1 is ``name_0 ..``."""

_SCALAR = {"time_from_start", "fall_prob", "frame_counter", "depth_frame_counter", "front_frame_counter"}
COLUMNS: list[str] = [g if g in _SCALAR else f"{g}_{i}" for g, n in GROUPS for i in range(n)]
"""All 89 column names in order."""
_INT_GROUPS = {"frame_counter", "depth_frame_counter", "front_frame_counter"}
# Groups kept under LOG_EXTRA (no module reads them, but a round trip must keep them).
_EXTRA_GROUPS = [g for g, _ in GROUPS if g not in {"time_from_start", "rpy", "command", "prop_latent", "frame_counter"}]

LOG_EXTRA = (K.LOG, "authors")
"""Step-stream group holding the authors' columns that no module reads, by group name."""


def is_authors_run(path) -> bool:
    """True when ``path`` holds a ``proprioception.csv``."""
    return (Path(path) / CSV_NAME).is_file()


def _read_table(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    if not rows:
        raise LogFormatError(f"{path}: empty file")
    first = [c.strip() for c in rows[0]]
    try:
        [float(c) for c in first]
        header = None
    except ValueError:
        header = first
        rows = rows[1:]
    if header is None:
        if len(first) != len(COLUMNS):
            raise LogFormatError(
                f"{path}: no header row and {len(first)} columns; expected a header or exactly {len(COLUMNS)} "
                f"columns in the logger's order ({COLUMNS[0]}, ..., {COLUMNS[-1]})"
            )
        header = list(COLUMNS)
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise LogFormatError(f"{path}: missing columns {missing[:8]}{' ...' if len(missing) > 8 else ''} ({len(missing)} in all)")
    width = len(header)
    data = np.empty((len(rows), width), dtype=np.float64)
    for i, r in enumerate(rows):
        if len(r) != width:
            raise LogFormatError(f"{path}: data row {i} has {len(r)} values, header has {width}")
        try:
            data[i] = [float(c) for c in r]
        except ValueError as err:
            raise LogFormatError(f"{path}: data row {i}: {err}") from None
    return header, data


def read_authors(run_dir, frame_time: str = "counter") -> RolloutLog:
    """Read one run of the authors' format.

    Args:
        run_dir: the run folder (holding ``proprioception.csv`` and ``img/``).
        frame_time: ``"counter"`` (a frame's time is the first row that carries its counter).

    Raises:
        LogFormatError: missing file / columns / images, non-numeric values, time not increasing.
    """
    if frame_time != "counter":
        raise ValueError(f"frame_time {frame_time!r}: only 'counter' matching is supported for this format")
    run_dir = Path(run_dir)
    csv_path = run_dir / CSV_NAME
    if not csv_path.is_file():
        raise LogFormatError(f"{run_dir}: no {CSV_NAME}")
    header, data = _read_table(csv_path)
    col = {name: header.index(name) for name in COLUMNS}

    def group(name: str, width: int) -> np.ndarray:
        names = [name] if name in _SCALAR else [f"{name}_{i}" for i in range(width)]
        return data[:, [col[c] for c in names]]

    t = torch.from_numpy(group("time_from_start", 1)[:, 0].copy())
    check_strictly_increasing(t, f"{csv_path}: time_from_start")
    n = len(t)
    f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    prop = group("prop_latent", 10)
    counter = torch.from_numpy(group("frame_counter", 1)[:, 0].astype(np.int64))
    steps = TensorDict(
        {
            K.RUN_TIME: t,
            K.EPISODE_ID: torch.zeros(n, dtype=torch.int64),
            K.CAMERA_COUNTER: counter,
            K.ROLL_PITCH: f32(group("rpy", 2)),
            K.COMMAND: f32(group("command", 4)),
            K.LATENT_Z: f32(prop[:, :8]),
            K.LATENT_GAMMA_NOW: f32(prop[:, 8:9]),
            K.LATENT_GAMMA_AHEAD: f32(prop[:, 9:10]),
        },
        batch_size=[n],
    )
    for g, w in GROUPS:
        if g in _EXTRA_GROUPS:
            a = group(g, w)
            steps.set((*LOG_EXTRA, g), torch.from_numpy(a.astype(np.int64)) if g in _INT_GROUPS else f32(a))

    # frames: each distinct counter >= 0, at the time of its first row
    c = counter.numpy()
    new = np.ones(n, dtype=bool)
    new[1:] = c[1:] != c[:-1]
    new &= c >= 0
    rows = np.nonzero(new)[0]
    counters = c[rows]
    img_dir = run_dir / IMG_DIR
    images, missing = [], []
    for k in counters:
        p = img_dir / FRAME_PATTERN.format(int(k))
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) if p.is_file() else None
        if img is None:
            missing.append(p.name)
        images.append(img)
    if missing:
        raise LogFormatError(
            f"{run_dir}: {len(missing)} of {len(counters)} frames named by frame_counter are missing or unreadable "
            f"in {img_dir} (first: {missing[:3]})"
        )
    if not images:
        raise LogFormatError(f"{csv_path}: no row has a frame_counter >= 0")
    shapes = {im.shape for im in images}
    if len(shapes) != 1:
        raise LogFormatError(f"{img_dir}: frames have different sizes {sorted(shapes)}")
    frames = TensorDict(
        {
            K.RUN_TIME: t[torch.from_numpy(rows)],
            K.CAMERA_COUNTER: torch.from_numpy(counters.astype(np.int64)),
            K.CAMERA_GRAY: torch.from_numpy(np.stack(images)),
        },
        batch_size=[len(rows)],
    )
    dt = np.diff(t.numpy())
    meta = {"format": "authors", "path": str(run_dir), "control_hz": float(1.0 / np.median(dt)) if len(dt) else None}
    return validate_log(RolloutLog(steps=steps, frames=frames, name=run_dir.name, frame_kind="gray", meta=meta))


def _fmt(v: np.ndarray, is_int: bool) -> list[str]:
    if is_int:
        return [str(int(x)) for x in v]
    return [repr(float(x)) for x in v]


def write_authors(log: RolloutLog, run_dir, jpeg_quality: int = 95) -> Path:
    """Write a :class:`RolloutLog` in the authors' format (one episode per run folder).

    Columns the log lacks (e.g. joint angles of a synthetic log) are written as 0. Floats are written
    with ``repr`` so a read-back gives the same float32/float64 values; frames are JPEG (lossy).
    """
    validate_log(log)
    if log.frame_kind != "gray":
        raise ValueError(f"the authors' format stores grayscale/colour JPEG frames, log has {log.frame_kind!r}")
    if torch.unique(log.steps.get(K.EPISODE_ID)).numel() > 1:
        raise ValueError("the authors' format holds one episode per run folder; split the log by episode first")
    run_dir = Path(run_dir)
    (run_dir / IMG_DIR).mkdir(parents=True, exist_ok=True)
    s = log.steps
    n = len(log)
    gamma_ahead = s.get(K.LATENT_GAMMA_AHEAD) if K.LATENT_GAMMA_AHEAD in s.keys(True, True) else torch.zeros(n, 1)
    cols: dict[str, tuple[np.ndarray, bool]] = {
        "time_from_start": (s.get(K.RUN_TIME).numpy()[:, None], False),
        "rpy": (s.get(K.ROLL_PITCH).numpy(), False),
        "command": (s.get(K.COMMAND).numpy(), False),
        "prop_latent": (torch.cat([s.get(K.LATENT_Z), s.get(K.LATENT_GAMMA_NOW), gamma_ahead], -1).numpy(), False),
        "frame_counter": (s.get(K.CAMERA_COUNTER).numpy()[:, None], True),
    }
    have = set(s.keys(True, True))
    for g, w in GROUPS:
        if g in cols:
            continue
        key = (*LOG_EXTRA, g)
        a = s.get(key).numpy().reshape(n, w) if key in have else np.zeros((n, w))
        cols[g] = (a, g in _INT_GROUPS)
    tmp = run_dir / f".{CSV_NAME}.tmp"
    with open(tmp, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(COLUMNS)
        for i in range(n):
            row: list[str] = []
            for g, _ in GROUPS:
                a, is_int = cols[g]
                row += _fmt(a[i], is_int)
            wr.writerow(row)
        f.flush()
        os.fsync(f.fileno())
    pix = log.frames.get(log.frame_key).numpy()
    for k, img in zip(log.frames.get(K.CAMERA_COUNTER).tolist(), pix):
        p = run_dir / IMG_DIR / FRAME_PATTERN.format(int(k))
        ptmp = p.with_name(f".{p.name}.tmp.jpg")
        if not cv2.imwrite(str(ptmp), img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]):
            raise OSError(f"could not write {ptmp}")
        os.replace(ptmp, p)
    os.replace(tmp, run_dir / CSV_NAME)  # the CSV last: a run folder with a CSV is complete
    return run_dir
