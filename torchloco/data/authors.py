"""Reader and writer for the rollout logs of the authors' released logger (``utils/src/logging.cpp``).

One folder per run (``rollout_YY-MM-DD_HH-MM-SS/``) with ``proprioception.csv`` and ``img/``. The
logger's header, in its order (z_dim = 10 and n_g1 = 1 in the released configuration: 89 columns)::

    time_from_start, rpy_0, rpy_1, joint_angles_0..11, joint_vel_0..11, torque_0..11,
    last_action_0..11, foot_force_0..3, command_0..3, prop_latent_0..(z_dim-1),
    control_latent_0..(z_dim+n_g1-2), imu_g_0..2, imu_a_0..2, fall_prob, frame_counter,
    depth_frame_counter, front_frame_counter

Columns are read by name (the latent groups take as many columns as the run has; extra columns are
ignored); a file without a header must have exactly the 89 released columns. Images, each named by
its counter column: ``img/frame_%08d.jpg`` (colour, BGR, 424 x 240 as released; read as grey),
``img/depth_%08d.tiff`` (uint16, mm) and ``img/front_frame_%08d.jpg``. The logger's counters start
at 0 and are incremented *before* the image is written, so the first colour image is
``frame_00000001.jpg`` and the rows logged before it carry 0: steps without a frame.

In a :class:`RolloutLog` the chosen camera's counter is the native convention, the 0-based index of
the latest image and -1 before the first: the file's counter minus 1. A run whose ``img/`` holds an
image numbered 0 (a logger counting from 0, as earlier torchloco versions wrote) is read with the
counters as they are. ``prop_latent`` is ``g_0``'s estimate in the order of ``keys.LATENT_ALL``:
``[z (8), gamma_t (1), gamma_{t+dt} (1)]``. A frame's time is that of the first row carrying its
counter -- never the sorted order of the files. A run is one episode; it has no base-velocity
estimate, so the CMS labels fall back to time mode (or commanded velocity, see ``data.labels``).
"""

from __future__ import annotations

import csv
import logging
import os
import re
import warnings
from pathlib import Path

import cv2
import numpy as np
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data.authors_table import read_table
from torchloco.data.log import LogFormatError, RolloutLog, validate_log

_logger = logging.getLogger(__name__)

CSV_NAME = "proprioception.csv"
IMG_DIR = "img"
FRAME_PATTERN = "frame_{:08d}.jpg"
CAMERAS: dict[str, tuple[str, str]] = {
    "color": ("frame_counter", FRAME_PATTERN),
    "depth": ("depth_frame_counter", "depth_{:08d}.tiff"),
    "front": ("front_frame_counter", "front_frame_{:08d}.jpg"),
}
"""Camera -> (its counter column, its image file pattern in ``img/``)."""

_HEAD = [("time_from_start", 1), ("rpy", 2), ("joint_angles", 12), ("joint_vel", 12), ("torque", 12),
         ("last_action", 12), ("foot_force", 4), ("command", 4)]  # fmt: skip
_TAIL = [("imu_g", 3), ("imu_a", 3), ("fall_prob", 1), ("frame_counter", 1), ("depth_frame_counter", 1),
         ("front_frame_counter", 1)]  # fmt: skip
_LATENTS = ("prop_latent", "control_latent")
_SCALAR = {"time_from_start", "fall_prob", "frame_counter", "depth_frame_counter", "front_frame_counter"}
_COUNTERS = ("frame_counter", "depth_frame_counter", "front_frame_counter")
# Kept under LOG_EXTRA (no module reads them, but a round trip must keep them).
_EXTRA = [g for g, _ in _HEAD + _TAIL if g not in {"time_from_start", "rpy", "command"}] + list(_LATENTS)
# Columns of earlier torchloco versions, read as their released names.
_ALIASES = {f"joint_angle_{i}": f"joint_angles_{i}" for i in range(12)}
_MIN_PROP = 9  # z (8) and gamma_t: the latent columns every log has

LOG_EXTRA = (K.LOG, "authors")
"""Step-stream group holding the logger's columns that no module reads, by group name. It keeps
``prop_latent`` and ``control_latent`` whole and the three counters as the file has them."""


def _names(group: str, width: int) -> list[str]:
    return [group] if group in _SCALAR else [f"{group}_{i}" for i in range(width)]


def released_header(z_dim: int = 10, n_g1: int = 1) -> list[str]:
    """The released logger's header for a run configured with ``z_dim`` and ``n_g1``."""
    if z_dim < 1 or z_dim + n_g1 - 1 < 0:
        raise ValueError(f"z_dim {z_dim}, n_g1 {n_g1}: need z_dim >= 1 and z_dim + n_g1 - 1 >= 0")
    groups = _HEAD + [("prop_latent", z_dim), ("control_latent", z_dim + n_g1 - 1)] + _TAIL
    return [c for g, w in groups for c in _names(g, w)]


COLUMNS: list[str] = released_header()
"""The 89 column names of the released configuration, in order."""


def is_authors_run(path) -> bool:
    """True when ``path`` holds a ``proprioception.csv``."""
    return (Path(path) / CSV_NAME).is_file()


def _locate(header: list[str], path: Path) -> tuple[dict[str, list[int]], list[str]]:
    """Column indices of every group (latents found by name), and the ignored column names."""
    header = [_ALIASES.get(c, c) for c in header]
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise LogFormatError(f"{path}: columns {dup} appear twice (under their released and earlier names)")
    index = {c: j for j, c in enumerate(header)}
    missing = [c for g, w in _HEAD + _TAIL for c in _names(g, w) if c not in index]
    if missing:
        more = " ..." if len(missing) > 8 else ""
        raise LogFormatError(f"{path}: missing columns {missing[:8]}{more} ({len(missing)} in all)")
    cols = {g: [index[c] for c in _names(g, w)] for g, w in _HEAD + _TAIL}
    for g in _LATENTS:
        found = sorted(int(m.group(1)) for c in header if (m := re.fullmatch(rf"{g}_(0|[1-9]\d*)", c)))
        gap = [i for i in range(len(found)) if i not in found]
        if gap:
            raise LogFormatError(
                f"{path}: column {g}_{gap[0]} is missing ({len(found)} {g} columns, up to {g}_{found[-1]})"
            )
        cols[g] = [index[f"{g}_{i}"] for i in range(len(found))]
    if len(cols["prop_latent"]) < _MIN_PROP:
        raise LogFormatError(
            f"{path}: {len(cols['prop_latent'])} prop_latent columns; need at least prop_latent_0..{_MIN_PROP - 1} "
            "(z (8) and gamma_t)"
        )
    used = {j for js in cols.values() for j in js}
    return cols, [c for j, c in enumerate(header) if j not in used]


def _read_image(p: Path, camera: str, depth_scale: float) -> np.ndarray | None:
    if not p.is_file():
        return None
    if camera != "depth":
        return cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    mm = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if mm is None or mm.ndim != 2 or mm.dtype != np.uint16:
        got = "an unreadable file" if mm is None else f"{mm.dtype} {mm.shape}"
        raise LogFormatError(f"{p}: expected a one-channel 16-bit depth image [mm], got {got}")
    return np.clip(np.rint(mm * (0.001 / depth_scale)), 0, 255).astype(np.uint8)


def read_authors(run_dir, frame_time: str = "counter", camera: str = "color", depth_scale: float = 0.01) -> RolloutLog:
    """Read one run of the authors' format.

    Args:
        run_dir: the run folder (holding ``proprioception.csv`` and ``img/``).
        frame_time: ``"counter"`` (a frame's time is the first row that carries its counter).
        camera: which images make the frame stream: ``"color"`` (grey, ``frame_counter``),
            ``"depth"`` (``depth_frame_counter``, quantised to uint8) or ``"front"``. Only that
            camera's images are opened.
        depth_scale: [m per uint8 unit] of the depth frames (0.01: 0 .. 2.55 m, farther is clipped).

    The returned log's ``meta`` says what was found: ``z_dim``, ``n_g1``, ``columns`` (the latent
    column names and the ignored ones), ``counter_offset`` and ``dropped_row`` (a truncated last row).

    Raises:
        LogFormatError: naming the file, line or column: a missing file or column, a value that is not
            a number, time that does not increase, a counter that is not a whole number or goes back,
            a missing or unreadable image named by a counter above 0, images of different sizes.
    """
    if frame_time != "counter":
        raise ValueError(f"frame_time {frame_time!r}: only 'counter' matching is supported for this format")
    if camera not in CAMERAS:
        raise ValueError(f"camera {camera!r}, expected one of {sorted(CAMERAS)}")
    if not depth_scale > 0:
        raise ValueError(f"depth_scale must be > 0 [m per unit], got {depth_scale}")
    run_dir = Path(run_dir)
    csv_path = run_dir / CSV_NAME
    if not csv_path.is_file():
        raise LogFormatError(f"{run_dir}: no {CSV_NAME}")
    table = read_table(csv_path, COLUMNS)
    cols, ignored = _locate(table.header, csv_path)
    data, lines = table.data, table.lines
    group = lambda g: data[:, cols[g]]  # noqa: E731
    if not len(data):
        raise LogFormatError(f"{csv_path}: no data rows")

    t = group("time_from_start")[:, 0].copy()
    bad = np.nonzero(~(np.diff(t) > 0))[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise LogFormatError(
            f"{csv_path}: time_from_start does not increase at line {lines[i]} (data row {i}): "
            f"{float(t[i])!r} after {float(t[i - 1])!r} on line {lines[i - 1]}"
        )
    raw = {}
    for g in _COUNTERS:
        c = group(g)[:, 0]
        bad = np.nonzero(~(c == np.rint(c)))[0]
        if bad.size:
            j = int(bad[0])
            raise LogFormatError(f"{csv_path}: line {lines[j]}, column {g!r}: {float(c[j])!r} is not a whole number")
        back = np.nonzero(np.diff(c) < 0)[0]
        if back.size:
            i = int(back[0]) + 1
            raise LogFormatError(
                f"{csv_path}: line {lines[i]}, column {g!r} goes back: {int(c[i])} after {int(c[i - 1])}"
            )
        raw[g] = c.astype(np.int64)

    counter_col, pattern = CAMERAS[camera]
    img_dir = run_dir / IMG_DIR
    # the released logger's first image is 1; a logger counting from 0 leaves an image numbered 0
    offset = 0 if (img_dir / pattern.format(0)).is_file() else 1
    counter = np.maximum(raw[counter_col] - offset, -1)
    n = len(t)
    f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    prop = group("prop_latent")
    steps = TensorDict(
        {
            K.RUN_TIME: torch.from_numpy(t),
            K.EPISODE_ID: torch.zeros(n, dtype=torch.int64),
            K.CAMERA_COUNTER: torch.from_numpy(counter),
            K.ROLL_PITCH: f32(group("rpy")),
            K.COMMAND: f32(group("command")),
            K.LATENT_Z: f32(prop[:, :8]),
            K.LATENT_GAMMA_NOW: f32(prop[:, 8:9]),
        },
        batch_size=[n],
    )
    if prop.shape[1] >= 10:
        steps.set(K.LATENT_GAMMA_AHEAD, f32(prop[:, 9:10]))
    if prop.shape[1] > 10:
        warnings.warn(
            f"{csv_path}: {prop.shape[1]} prop_latent columns; prop_latent_0..9 are read as [z (8), gamma_t, gamma_ahead], "
            f"all {prop.shape[1]} are kept under {'.'.join(LOG_EXTRA)}.prop_latent",
            stacklevel=2,
        )
    for g in _EXTRA:
        steps.set((*LOG_EXTRA, g), torch.from_numpy(raw[g]) if g in raw else f32(group(g)))

    # frames: each distinct counter >= 0, at the time of its first row
    new = np.ones(n, dtype=bool)
    new[1:] = counter[1:] != counter[:-1]
    rows = np.nonzero(new & (counter >= 0))[0]
    counters = counter[rows]
    if not rows.size:
        raise LogFormatError(
            f"{csv_path}: column {counter_col!r} names no image (it stays at {int(raw[counter_col][-1])})"
        )
    images, missing = [], []
    for k in counters:
        p = img_dir / pattern.format(int(k) + offset)
        img = _read_image(p, camera, depth_scale)
        if img is None:
            missing.append(p)
        images.append(img)
    if missing:
        raise LogFormatError(
            f"{run_dir}: {len(missing)} of {len(counters)} images named by {counter_col} are missing or unreadable "
            f"(first: {missing[0]}; {[p.name for p in missing[:3]]})"
        )
    shape0 = images[0].shape
    other = next((i for i, im in enumerate(images) if im.shape != shape0), None)
    if other is not None:
        names = [pattern.format(int(counters[i]) + offset) for i in (0, other)]
        raise LogFormatError(
            f"{img_dir}: {names[1]} is {images[other].shape}, {names[0]} is {shape0}: frames have different sizes"
        )
    kind = "depth" if camera == "depth" else "gray"
    frames = TensorDict(
        {
            K.RUN_TIME: torch.from_numpy(t[rows]),
            K.CAMERA_COUNTER: torch.from_numpy(counters),
            (K.CAMERA_DEPTH_U8 if kind == "depth" else K.CAMERA_GRAY): torch.from_numpy(np.stack(images)),
        },
        batch_size=[len(rows)],
    )
    dt = np.diff(t)
    latent_names = {g: [table.header[j] for j in cols[g]] for g in _LATENTS}
    z_dim = len(cols["prop_latent"])
    meta = {
        "format": "authors",
        "path": str(run_dir),
        "control_hz": float(1.0 / np.median(dt)) if len(dt) else None,
        "camera": camera,
        "z_dim": z_dim,
        "n_g1": len(cols["control_latent"]) - z_dim + 1,
        "columns": {**latent_names, "ignored": ignored},
        "counter_offset": offset,
        "dropped_row": table.dropped,
    }
    if kind == "depth":
        meta["depth_scale"] = float(depth_scale)
    _logger.info(
        "%s: %d rows, %d %s frames; z_dim %d (%d prop_latent, %d control_latent columns)%s", csv_path, n, len(rows),
        camera, z_dim, z_dim, len(cols["control_latent"]), f"; ignored {ignored}" if ignored else "",
    )  # fmt: skip
    return validate_log(RolloutLog(steps=steps, frames=frames, name=run_dir.name, frame_kind=kind, meta=meta))


def _fmt(v: np.ndarray, is_int: bool) -> list[str]:
    if is_int:
        return [str(int(x)) for x in v]
    return [repr(float(x)) for x in v]


def _fit(a: np.ndarray | None, n: int, width: int) -> np.ndarray:
    """``a`` cut or zero-padded to ``width`` columns (zeros when the log lacks it)."""
    out = np.zeros((n, width))
    if a is not None:
        m = min(width, a.shape[1])
        out[:, :m] = a[:, :m]
    return out


def write_authors(
    log: RolloutLog, run_dir, jpeg_quality: int = 95, z_dim: int | None = None, n_g1: int | None = None
) -> Path:
    """Write a :class:`RolloutLog` as the released logger does (one episode per run folder).

    The header is :func:`released_header` of ``z_dim`` and ``n_g1`` (by default the widths of the
    log's own ``prop_latent`` / ``control_latent``, else the released 10 and 1). A grey log's frames
    are ``img/frame_%08d.jpg``, a depth log's ``img/depth_%08d.tiff`` (uint16 mm, from the log's
    ``depth_scale``), numbered by the counter + 1 as the logger numbers them; the other cameras'
    counters are written as 0 (no image). Columns the log lacks (e.g. joint angles of a synthetic
    log) are written as 0. Floats are written with ``repr`` so a read-back gives the same values;
    JPEG frames are lossy.
    """
    validate_log(log)
    if torch.unique(log.steps.get(K.EPISODE_ID)).numel() > 1:
        raise ValueError("the authors' format holds one episode per run folder; split the log by episode first")
    depth = log.frame_kind == "depth"
    if depth and not log.meta.get("depth_scale"):
        raise ValueError("a depth log needs meta['depth_scale'] [m per unit] to be written as millimetres")
    s = log.steps
    n = len(log)
    have = set(s.keys(True, True))
    extra = {g: s.get((*LOG_EXTRA, g)).numpy().reshape(n, -1) for g in _EXTRA if (*LOG_EXTRA, g) in have}
    prop_x, ctrl_x = extra.get("prop_latent"), extra.get("control_latent")
    if z_dim is None:
        z_dim = prop_x.shape[1] if prop_x is not None else 10
    if z_dim < _MIN_PROP:
        raise ValueError(f"z_dim {z_dim}: prop_latent must hold at least z (8) and gamma_t")
    if n_g1 is None:
        n_g1 = ctrl_x.shape[1] - z_dim + 1 if ctrl_x is not None else 1
    header = released_header(z_dim, n_g1)
    gamma_ahead = s.get(K.LATENT_GAMMA_AHEAD) if K.LATENT_GAMMA_AHEAD in have else torch.zeros(n, 1)
    known = torch.cat([s.get(K.LATENT_Z), s.get(K.LATENT_GAMMA_NOW), gamma_ahead], -1).numpy()
    prop = _fit(prop_x, n, z_dim)
    prop[:, : min(z_dim, 10)] = known[:, : min(z_dim, 10)]
    counter = s.get(K.CAMERA_COUNTER).numpy() + 1
    cols: dict[str, np.ndarray] = {
        "time_from_start": s.get(K.RUN_TIME).numpy()[:, None],
        "rpy": s.get(K.ROLL_PITCH).numpy(),
        "command": s.get(K.COMMAND).numpy(),
        "prop_latent": prop,
        "control_latent": _fit(ctrl_x, n, z_dim + n_g1 - 1),
        "frame_counter": (np.zeros(n, np.int64) if depth else counter)[:, None],
        "depth_frame_counter": (counter if depth else np.zeros(n, np.int64))[:, None],
        "front_frame_counter": np.zeros((n, 1), np.int64),
    }
    for g, w in _HEAD + _TAIL:
        if g not in cols:
            a = extra.get(g)
            if a is not None and a.shape[1] != w:
                key = ".".join((*LOG_EXTRA, g))
                raise ValueError(f"log column {key} has {a.shape[1]} values per row, the format has {w}")
            cols[g] = _fit(a, n, w)
    groups = _HEAD + [("prop_latent", z_dim), ("control_latent", z_dim + n_g1 - 1)] + _TAIL
    run_dir = Path(run_dir)
    (run_dir / IMG_DIR).mkdir(parents=True, exist_ok=True)
    tmp = run_dir / f".{CSV_NAME}.tmp"
    with open(tmp, "w", newline="") as f:
        wr = csv.writer(f, lineterminator="\n")  # the logger ends rows with "\n"
        wr.writerow(header)
        for i in range(n):
            wr.writerow([v for g, _ in groups for v in _fmt(cols[g][i], g in _COUNTERS)])
        f.flush()
        os.fsync(f.fileno())
    pix = log.frames.get(log.frame_key).numpy()
    pattern = CAMERAS["depth" if depth else "color"][1]
    for k, img in zip(log.frames.get(K.CAMERA_COUNTER).tolist(), pix):
        p = run_dir / IMG_DIR / pattern.format(int(k) + 1)
        ptmp = p.with_name(f".{p.name}.tmp{p.suffix}")
        if depth:
            mm = np.clip(np.rint(img.astype(np.float64) * (1000.0 * float(log.meta["depth_scale"]))), 0, 65535)
            ok = cv2.imwrite(str(ptmp), mm.astype(np.uint16))
        else:
            ok = cv2.imwrite(str(ptmp), img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        if not ok:
            raise OSError(f"could not write {ptmp}")
        os.replace(ptmp, p)
    os.replace(tmp, run_dir / CSV_NAME)  # the CSV last: a run folder with a CSV is complete
    return run_dir
