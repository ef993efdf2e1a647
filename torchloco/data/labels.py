"""The time-shift label rule of cross-modal supervision.

A frame seen at step ``i`` shows terrain ahead of the robot; its label is the proprioceptive terrain
estimate ``gamma_t`` at the step ``j(i)`` when the feet got there:

* ``distance`` mode (default): ``j(i)`` is the first later step at which the robot has travelled
  ``distance`` metres (0.15 m) along its heading, ``s[j] - s[i] >= distance``;
* ``time`` mode (the released rule): the first step with ``t[j] - t[i] >= shift`` (0.8 s).

``j(i)`` never leaves the episode (nor the run) of ``i``; where no such step exists the label is
invalid (``-1``) and the sample is dropped by the CMS buffer.

The travelled distance ``s`` comes from, in order of preference (``velocity_source="auto"``), the
``ODOMETRY`` column, the integrated body-frame forward velocity ``BASE_LIN_VEL[:, 0]``, or -- only when
asked with ``velocity_source="command"`` -- the integrated commanded forward velocity. A log with none
of these falls back to time mode; :func:`label_indices` reports which was used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch

from torchloco import keys as K
from torchloco.data.log import RolloutLog

log = logging.getLogger(__name__)

MODES = ("distance", "time")
VELOCITY_SOURCES = ("auto", "odometry", "base_lin_vel", "command")
DISTANCE_TOL = 1e-6  # [m] slack on the travelled-distance test (float rounding)
TIME_TOL = 1e-6  # [s] slack on the time-shift test


@dataclass
class LabelConfig:
    """How labels are shifted.

    Attributes:
        mode: ``"distance"`` or ``"time"``.
        distance: lookahead distance [m] (distance mode).
        shift: fixed time shift [s] (time mode, and the fallback).
        velocity_source: ``"auto"``, ``"odometry"``, ``"base_lin_vel"`` or ``"command"``.
    """

    mode: str = "distance"
    distance: float = 0.15
    shift: float = 0.8
    velocity_source: str = "auto"

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"label mode {self.mode!r}, expected one of {MODES}")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f"velocity_source {self.velocity_source!r}, expected one of {VELOCITY_SOURCES}")
        if self.distance < 0:
            raise ValueError(f"lookahead distance must be >= 0 m, got {self.distance}")
        if self.shift < 0:
            raise ValueError(f"time shift must be >= 0 s, got {self.shift}")


def episode_segments(episode: torch.Tensor) -> list[tuple[int, int]]:
    """``[start, stop)`` of each maximal run of equal episode ids (a run of rows is one episode)."""
    e = episode.numpy()
    if e.size == 0:
        return []
    cuts = np.nonzero(e[1:] != e[:-1])[0] + 1
    bounds = np.concatenate([[0], cuts, [e.size]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def _integrate(v: np.ndarray, t: np.ndarray, segments) -> np.ndarray:
    """Zero-order-hold integral of ``v`` over ``t``, restarted at each segment [m]."""
    s = np.zeros_like(t)
    for a, b in segments:
        dt = np.diff(t[a:b])
        s[a + 1 : b] = np.cumsum(v[a : b - 1] * dt)
    return s


def travelled_distance(log_: RolloutLog, velocity_source: str = "auto") -> tuple[np.ndarray | None, str]:
    """Distance travelled along the heading at each step [m] (float64), and its source.

    Returns ``(None, "none")`` when ``velocity_source="auto"`` finds no odometry or base velocity.

    Raises:
        ValueError: a named source is not in the log.
    """
    steps = log_.steps
    have = set(steps.keys(True, True))
    t = steps.get(K.RUN_TIME).numpy().astype(np.float64)
    segs = episode_segments(steps.get(K.EPISODE_ID))
    choices = ["odometry", "base_lin_vel"] if velocity_source == "auto" else [velocity_source]
    for src in choices:
        if src == "odometry" and K.ODOMETRY in have:
            return steps.get(K.ODOMETRY)[:, 0].numpy().astype(np.float64), "odometry"
        if src == "base_lin_vel" and K.BASE_LIN_VEL in have:
            return _integrate(steps.get(K.BASE_LIN_VEL)[:, 0].numpy().astype(np.float64), t, segs), "base_lin_vel"
        if src == "command":
            return _integrate(steps.get(K.COMMAND)[:, 0].numpy().astype(np.float64), t, segs), "command"
    if velocity_source != "auto":
        raise ValueError(
            f"log {log_.name!r}: velocity_source {velocity_source!r} needs column "
            f"{'sensors.odometry' if velocity_source == 'odometry' else 'sensors.base_lin_vel'}, which it lacks"
        )
    return None, "none"


def _first_reaching(x: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Index of the first ``x[j] >= target[i]`` for a non-decreasing ``x`` (``len(x)`` if none)."""
    return np.searchsorted(x, target, side="left")


def _first_at_or_after(s: np.ndarray, target: np.ndarray) -> np.ndarray:
    """For each ``i``, the first ``j >= i`` with ``s[j] >= target[i]`` (``len(s)`` if none).

    ``s`` may go down (the robot stepped back). On the running maximum the search is a binary
    search; where that maximum already passed the target before ``i`` the answer is found by a
    forward scan (rare: only after walking backwards).
    """
    n = s.size
    reach = np.maximum.accumulate(s)
    k = _first_reaching(reach, target)
    idx = np.arange(n)
    here = s >= target  # zero lookahead: the step itself
    k[here] = idx[here]
    for i in np.nonzero((k <= idx) & ~here)[0]:
        hit = np.nonzero(s[i:] >= target[i])[0]
        k[i] = i + hit[0] if hit.size else n
    return k


def label_indices(log_: RolloutLog, cfg: LabelConfig) -> tuple[torch.Tensor, dict]:
    """The step index ``j(i)`` whose estimate labels step ``i`` (``-1``: no valid label).

    Returns:
        ``(j, info)``: ``j`` is int64 ``[T]``; ``info`` has ``mode`` (the mode used), ``source`` (the
        distance source, or ``"time"``) and ``valid`` (how many steps have a label).
    """
    steps = log_.steps
    t = steps.get(K.RUN_TIME).numpy().astype(np.float64)
    segs = episode_segments(steps.get(K.EPISODE_ID))
    mode, source = cfg.mode, "time"
    s = None
    if mode == "distance":
        s, source = travelled_distance(log_, cfg.velocity_source)
        if s is None:
            mode, source = "time", "time"
            log.warning(
                "log %r has no odometry or base velocity: CMS labels use time mode (shift %.3f s); "
                "set velocity_source=command to shift by the commanded velocity instead",
                log_.name,
                cfg.shift,
            )
    j = np.full(t.shape, -1, dtype=np.int64)
    for a, b in segs:
        if mode == "distance":
            k = _first_at_or_after(s[a:b], s[a:b] + cfg.distance - DISTANCE_TOL)
        else:
            k = _first_reaching(t[a:b], t[a:b] + cfg.shift - TIME_TOL)
        ok = k < (b - a)
        j[a:b][ok] = k[ok] + a
    info = {"mode": mode, "source": source, "valid": int((j >= 0).sum()), "steps": int(t.size)}
    log.info("log %r: CMS labels by %s (%s), %d of %d steps labelled", log_.name, mode, source, info["valid"], t.size)
    return torch.from_numpy(j), info
