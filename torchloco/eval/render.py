"""Pictures of one evaluated robot: side and top views of trunk and feet, camera frames, video, image strip.

Pure drawing over arrays recorded during a rollout (no simulator here): :class:`Trace` holds what
:func:`torchloco.eval.rollout.record_episode` collected, and the functions below turn it into

* :func:`side_view`: world ``x`` (forward) against height ``z``, with the terrain profile under the
  trunk's path, the trunk's track, a stick figure (trunk to each foot) and the footholds so far;
* :func:`top_view`: ``x`` against ``y`` over a grey height map, with the trunk's track and footholds;
* :func:`write_video`: an mp4 (OpenCV ``mp4v``) at the camera rate, camera frame beside the side view;
* :func:`write_strip`: a PNG with evenly spaced camera frames above the side and top views.

Colours are BGR (OpenCV). Units: metres in, pixels out.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

FOOT_COLORS = ((60, 60, 230), (230, 120, 40), (60, 180, 60), (200, 60, 200))
"""FR, FL, RR, RL (BGR)."""
TRUNK_COLOR = (0, 0, 0)
GROUND_COLOR = (140, 140, 140)
BACKGROUND = (250, 250, 250)


@dataclass
class Trace:
    """One robot's episode, sampled every control step (``T`` steps)."""

    trunk: np.ndarray
    """Trunk position ``[T, 3]`` in its world's frame [m]."""
    feet: np.ndarray
    """Foot positions ``[T, 4, 3]`` [m] (FR, FL, RR, RL)."""
    contact: np.ndarray
    """Foot contacts ``[T, 4]`` (bool)."""
    vx: np.ndarray
    """Forward velocity in the body frame ``[T]`` [m/s]."""
    vx_cmd: np.ndarray
    """Commanded forward velocity ``[T]`` [m/s]."""
    dt: float
    """Control period [s]."""
    profile_x: np.ndarray
    """Terrain profile under the path: positions ``[K]`` [m] ..."""
    profile_z: np.ndarray
    """... and heights ``[K]`` [m]."""
    height_map: np.ndarray | None = None
    """Terrain heights ``[H, W]`` [m] over ``map_extent`` (rows: y, columns: x), for the top view."""
    map_extent: tuple[float, float, float, float] = (0.0, 1.0, -0.5, 0.5)
    """``(x_min, x_max, y_min, y_max)`` [m] of the height map (and of the top view)."""
    frames: list[np.ndarray] = field(default_factory=list)
    """Camera frames (uint8 ``[H, W]``), in order ..."""
    frame_steps: list[int] = field(default_factory=list)
    """... and the control step each was taken at."""
    fell: bool = False
    """The episode ended by a fall."""

    def __post_init__(self) -> None:
        t = len(self.trunk)
        if t < 1:
            raise ValueError("Trace: no steps recorded")
        for name, arr, shape in (
            ("feet", self.feet, (t, 4, 3)),
            ("contact", self.contact, (t, 4)),
            ("vx", self.vx, (t,)),
            ("vx_cmd", self.vx_cmd, (t,)),
        ):
            if tuple(arr.shape) != shape:
                raise ValueError(f"Trace.{name} has shape {tuple(arr.shape)}; expected {shape}")

    @property
    def steps(self) -> int:
        return len(self.trunk)


class _Frame:
    """Maps metres to pixels with equal scale on both axes, centred in a ``w x h`` canvas."""

    def __init__(self, w: int, h: int, u_range: tuple[float, float], v_range: tuple[float, float], margin: int = 8):
        du = max(u_range[1] - u_range[0], 1e-3)
        dv = max(v_range[1] - v_range[0], 1e-3)
        self.scale = min((w - 2 * margin) / du, (h - 2 * margin) / dv)
        self.u0 = u_range[0] - ((w - 2 * margin) / self.scale - du) / 2
        self.v0 = v_range[0] - ((h - 2 * margin) / self.scale - dv) / 2
        self.h, self.margin = h, margin

    def __call__(self, u, v) -> tuple[int, int]:
        x = self.margin + (u - self.u0) * self.scale
        y = self.h - self.margin - (v - self.v0) * self.scale
        return int(round(float(x))), int(round(float(y)))


def _x_range(trace: Trace) -> tuple[float, float]:
    return float(trace.map_extent[0]), float(trace.map_extent[1])


def _paste(img: np.ndarray, tile: np.ndarray, x: int, y: int) -> None:
    """Copy ``tile`` into ``img`` with its top-left corner at pixel ``(x, y)``, clipped to the canvas."""
    h, w = img.shape[:2]
    th, tw = tile.shape[:2]
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + tw, w), min(y + th, h)
    if x1 > x0 and y1 > y0:
        img[y0:y1, x0:x1] = tile[y0 - y : y1 - y, x0 - x : x1 - x]


def side_view(trace: Trace, upto: int | None = None, size: tuple[int, int] = (480, 240)) -> np.ndarray:
    """Side view (``x`` right, ``z`` up) at control step ``upto`` (default: the last), BGR ``[h, w, 3]``."""
    w, h = size
    t = trace.steps - 1 if upto is None else int(np.clip(upto, 0, trace.steps - 1))
    img = np.full((h, w, 3), BACKGROUND, np.uint8)
    zs = np.concatenate([trace.trunk[:, 2], trace.feet[..., 2].ravel(), trace.profile_z])
    f = _Frame(w, h, _x_range(trace), (float(zs.min()) - 0.05, float(zs.max()) + 0.1))
    ground = np.array([f(x, z) for x, z in zip(trace.profile_x, trace.profile_z)], np.int32)
    if len(ground) >= 2:
        poly = np.concatenate([ground, [[ground[-1, 0], h], [ground[0, 0], h]]]).astype(np.int32)
        cv2.fillPoly(img, [poly], (215, 215, 215))
        cv2.polylines(img, [ground], False, GROUND_COLOR, 1, cv2.LINE_AA)
    track = np.array([f(p[0], p[2]) for p in trace.trunk[: t + 1]], np.int32)
    if len(track) >= 2:
        cv2.polylines(img, [track], False, (120, 120, 120), 1, cv2.LINE_AA)
    for leg in range(4):  # footholds so far
        hits = np.flatnonzero(trace.contact[: t + 1, leg])
        for i in hits[:: max(1, len(hits) // 60)]:
            cv2.circle(img, f(trace.feet[i, leg, 0], trace.feet[i, leg, 2]), 1, FOOT_COLORS[leg], -1)
    body = f(trace.trunk[t, 0], trace.trunk[t, 2])
    for leg in range(4):
        foot = f(trace.feet[t, leg, 0], trace.feet[t, leg, 2])
        cv2.line(img, body, foot, FOOT_COLORS[leg], 2, cv2.LINE_AA)
        cv2.circle(img, foot, 3, FOOT_COLORS[leg], -1 if trace.contact[t, leg] else 1, cv2.LINE_AA)
    cv2.circle(img, body, 5, TRUNK_COLOR, -1, cv2.LINE_AA)
    label = f"t {t * trace.dt:5.2f} s  vx {trace.vx[t]:+.2f} / {trace.vx_cmd[t]:.2f} m/s  x {trace.trunk[t, 0]:.2f} m"
    cv2.putText(img, label, (6, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (30, 30, 30), 1, cv2.LINE_AA)
    return img


def top_view(trace: Trace, upto: int | None = None, size: tuple[int, int] = (480, 160)) -> np.ndarray:
    """Top view (``x`` right, ``y`` up) over the height map, BGR ``[h, w, 3]``."""
    w, h = size
    t = trace.steps - 1 if upto is None else int(np.clip(upto, 0, trace.steps - 1))
    img = np.full((h, w, 3), BACKGROUND, np.uint8)
    x0, x1, y0, y1 = trace.map_extent
    f = _Frame(w, h, (x0, x1), (y0, y1))
    if trace.height_map is not None and trace.height_map.size:
        hm = trace.height_map
        lo, hi = float(hm.min()), float(hm.max())
        gray = ((hm - lo) / max(hi - lo, 1e-3) * 120 + 110).astype(np.uint8)  # higher = lighter
        (px0, py0), (px1, py1) = f(x0, y1), f(x1, y0)  # top-left, bottom-right
        if px1 > px0 and py1 > py0:
            tile = cv2.resize(np.flipud(gray), (px1 - px0, py1 - py0), interpolation=cv2.INTER_NEAREST)
            _paste(img, cv2.cvtColor(tile, cv2.COLOR_GRAY2BGR), px0, py0)
    track = np.array([f(p[0], p[1]) for p in trace.trunk[: t + 1]], np.int32)
    if len(track) >= 2:
        cv2.polylines(img, [track], False, TRUNK_COLOR, 1, cv2.LINE_AA)
    for leg in range(4):
        hits = np.flatnonzero(trace.contact[: t + 1, leg])
        for i in hits[:: max(1, len(hits) // 60)]:
            cv2.circle(img, f(trace.feet[i, leg, 0], trace.feet[i, leg, 1]), 1, FOOT_COLORS[leg], -1)
    cv2.circle(img, f(trace.trunk[t, 0], trace.trunk[t, 1]), 4, TRUNK_COLOR, -1, cv2.LINE_AA)
    return img


def _camera_bgr(frame: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    img = cv2.resize(frame, size, interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _video_steps(trace: Trace, fps: float) -> list[int]:
    """Control steps shown by the video: camera frames if any, else one every ``1 / fps`` seconds."""
    if trace.frame_steps:
        return list(trace.frame_steps)
    every = max(1, int(round(1.0 / (fps * trace.dt))))
    return list(range(0, trace.steps, every))


def write_video(trace: Trace, path: str | os.PathLike, fps: float = 15.0, panel: tuple[int, int] = (480, 240)) -> Path:
    """mp4 (``mp4v``) of the episode at ``fps``: the camera frame (scaled to the panel height) beside the
    side view; the side view alone when no frames were recorded. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pw, ph = panel
    cam_w = 0
    if trace.frames:
        fh, fw = trace.frames[0].shape
        cam_w = int(round(fw * ph / fh)) // 2 * 2
    size = (cam_w + pw, ph)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write an mp4v video to {str(path)!r}")
    try:
        frame_at = dict(zip(trace.frame_steps, trace.frames))
        for step in _video_steps(trace, fps):
            parts = [side_view(trace, step, panel)]
            if cam_w:
                parts.insert(0, _camera_bgr(frame_at[step], (cam_w, ph)))
            writer.write(np.ascontiguousarray(np.concatenate(parts, axis=1)))
    finally:
        writer.release()
    if not path.exists() or path.stat().st_size == 0:
        raise RuntimeError(f"OpenCV wrote no video to {str(path)!r} (is its ffmpeg backend available?)")
    return path


def write_strip(trace: Trace, path: str | os.PathLike, num_frames: int = 6, frame_width: int = 160) -> Path:
    """PNG: ``num_frames`` evenly spaced camera frames (if any) above the side view and the top view."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    width = frame_width * num_frames
    rows = []
    if trace.frames:
        fh, fw = trace.frames[0].shape
        cell = (frame_width, int(round(fh * frame_width / fw)))
        pick = np.linspace(0, len(trace.frames) - 1, num_frames).round().astype(int)
        cells = []
        for i in pick:
            c = _camera_bgr(trace.frames[i], cell)
            cv2.putText(
                c,
                f"{trace.frame_steps[i] * trace.dt:.1f} s",
                (4, 12),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                (0, 255, 255),
                1,
                cv2.LINE_AA,
            )
            cells.append(c)
        rows.append(np.concatenate(cells, axis=1))
    rows.append(side_view(trace, None, (width, max(160, width // 5))))
    rows.append(top_view(trace, None, (width, max(120, width // 5))))
    if not cv2.imwrite(str(path), np.concatenate(rows, axis=0)):
        raise RuntimeError(f"OpenCV could not write {str(path)!r}")
    return path
