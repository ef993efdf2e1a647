"""The in-memory rollout log: two time-stamped streams of one run, and their schema.

A run is what a robot (or a simulated world) records between switching the logger on and off. It
holds two streams because the camera is slower than the controller:

* ``steps`` (control / proprioception rate, e.g. 90-100 Hz), a TensorDict ``[T]``;
* ``frames`` (camera rate, e.g. 15 Hz), a TensorDict ``[F]``.

Each step row carries ``CAMERA_COUNTER``, the counter of the latest frame received at that step, so
frames are matched to rows by counter, never by file order. Both readers (native memmap and the
authors' CSV + JPEG format) return a :class:`RolloutLog`; both writers take one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict

from torchloco import keys as K

# key -> (trailing shape, dtype); the leading dim is the stream's length.
STEP_REQUIRED: dict[Any, tuple[tuple[int, ...], torch.dtype]] = {
    K.RUN_TIME: ((), torch.float64),  # [s] since the run began
    K.EPISODE_ID: ((), torch.int64),
    K.CAMERA_COUNTER: ((), torch.int64),  # latest frame's counter, -1 before the first
    K.ROLL_PITCH: ((2,), torch.float32),  # [rad]
    K.COMMAND: ((4,), torch.float32),  # [m/s, m/s, rad/s, -]
    K.LATENT_Z: ((8,), torch.float32),  # proprioceptive estimate (g_0)
    K.LATENT_GAMMA_NOW: ((1,), torch.float32),  # proprioceptive terrain estimate (g_0)
}
"""Columns every step stream has."""

STEP_OPTIONAL: dict[Any, tuple[tuple[int, ...], torch.dtype]] = {
    K.LATENT_GAMMA_AHEAD: ((1,), torch.float32),
    K.PROPRIO: ((42,), torch.float32),
    K.BASE_LIN_VEL: ((3,), torch.float32),  # [m/s], body frame
    K.ODOMETRY: ((1,), torch.float32),  # [m] along the heading
}
"""Columns a step stream may have; when present they must have this shape and dtype."""

FRAME_KEYS = {"gray": K.CAMERA_GRAY, "depth": K.CAMERA_DEPTH_U8}
"""Frame kind -> pixel key. Pixels are uint8 ``[H, W]``."""


class LogFormatError(ValueError):
    """A log (or a file of one) does not have the expected content."""


@dataclass
class RolloutLog:
    """One run: a step stream, a frame stream and a little metadata.

    Attributes:
        steps: TensorDict ``[T]`` with at least the :data:`STEP_REQUIRED` columns.
        frames: TensorDict ``[F]`` with ``RUN_TIME`` [s], ``CAMERA_COUNTER`` and the pixel key of
            ``frame_kind`` (uint8 ``[F, H, W]``).
        name: the run's name (its directory name when read from disk).
        frame_kind: ``"gray"`` or ``"depth"``.
        meta: free-form metadata (rates [Hz], depth scale [m per unit], source format, ...).
    """

    steps: TensorDict
    frames: TensorDict
    name: str = "run"
    frame_kind: str = "gray"
    meta: dict = field(default_factory=dict)

    @property
    def frame_key(self):
        """The TensorDict key holding the pixels."""
        return FRAME_KEYS[self.frame_kind]

    def __len__(self) -> int:
        return int(self.steps.batch_size[0])


def _name(key) -> str:
    return ".".join(key) if isinstance(key, tuple) else str(key)


def _check_column(td: TensorDict, key, shape, dtype, where: str) -> None:
    value = td.get(key)
    n = td.batch_size[0]
    expected = (n, *shape)
    if tuple(value.shape) != expected:
        raise LogFormatError(f"{where}: column {_name(key)!r} has shape {tuple(value.shape)}, expected {expected}")
    if value.dtype != dtype:
        raise LogFormatError(f"{where}: column {_name(key)!r} has dtype {value.dtype}, expected {dtype}")


def check_strictly_increasing(values: torch.Tensor, what: str) -> None:
    """Raise :class:`LogFormatError` naming the first row where ``values`` does not increase."""
    if values.numel() < 2:
        return
    bad = torch.nonzero(values[1:] <= values[:-1])
    if bad.numel():
        i = int(bad[0, 0]) + 1
        raise LogFormatError(
            f"{what} is not strictly increasing: row {i} has {values[i].item()!r} after {values[i - 1].item()!r}"
        )


def validate_log(log: RolloutLog) -> RolloutLog:
    """Check a log's schema and ordering; return it unchanged or raise :class:`LogFormatError`."""
    where = f"log {log.name!r}"
    if log.frame_kind not in FRAME_KEYS:
        raise LogFormatError(f"{where}: frame_kind {log.frame_kind!r}, expected one of {sorted(FRAME_KEYS)}")
    if log.steps.batch_dims != 1 or log.frames.batch_dims != 1:
        raise LogFormatError(
            f"{where}: streams must have one batch dim, got {log.steps.batch_size}, {log.frames.batch_size}"
        )
    have = set(log.steps.keys(include_nested=True, leaves_only=True))
    missing = [_name(k) for k in STEP_REQUIRED if k not in have]
    if missing:
        raise LogFormatError(f"{where}: steps lack required columns {missing}")
    for key, (shape, dtype) in STEP_REQUIRED.items():
        _check_column(log.steps, key, shape, dtype, where + " steps")
    for key, (shape, dtype) in STEP_OPTIONAL.items():
        if key in have:
            _check_column(log.steps, key, shape, dtype, where + " steps")
    fhave = set(log.frames.keys(include_nested=True, leaves_only=True))
    for key in (K.RUN_TIME, K.CAMERA_COUNTER, log.frame_key):
        if key not in fhave:
            raise LogFormatError(f"{where}: frames lack column {_name(key)!r}")
    _check_column(log.frames, K.RUN_TIME, (), torch.float64, where + " frames")
    _check_column(log.frames, K.CAMERA_COUNTER, (), torch.int64, where + " frames")
    pix = log.frames.get(log.frame_key)
    if pix.dim() != 3 or pix.dtype != torch.uint8:
        raise LogFormatError(
            f"{where}: frames {_name(log.frame_key)!r} are {pix.dtype} {tuple(pix.shape)}, expected uint8 [F, H, W]"
        )
    check_strictly_increasing(log.steps.get(K.RUN_TIME), f"{where}: step time")
    check_strictly_increasing(log.frames.get(K.RUN_TIME), f"{where}: frame time")
    check_strictly_increasing(log.frames.get(K.CAMERA_COUNTER), f"{where}: frame counter")
    counter = log.steps.get(K.CAMERA_COUNTER)
    if counter.numel() and int(counter.min()) < -1:
        raise LogFormatError(f"{where}: step frame counter has {int(counter.min())}, expected >= -1")
    if counter.numel() > 1 and bool((counter[1:] < counter[:-1]).any()):
        i = int(torch.nonzero(counter[1:] < counter[:-1])[0, 0]) + 1
        raise LogFormatError(
            f"{where}: step frame counter goes back at row {i}: {int(counter[i])} after {int(counter[i - 1])}"
        )
    return log
