"""``g_i`` at the camera's rate: frame stack, IMU history, and the latest ``gamma_{t+dt}`` for the policy.

It keeps what :class:`torchloco.modules.vision_producer.VisionProducer` keeps for one robot, in
numpy: the last ``2k + 1`` frames (``k`` = frame spacing), pushed when a frame's counter is new, so
that ``g_i`` sees ``[current, -k, -2k]``; and the last ``history`` readings of ``[roll, pitch,
command (4)]``, pushed by the control loop every tick. The first frame fills the whole stack and
the first reading the whole history; before the first frame the latent is the target mean.

Two ways to run it:

* ``thread``: its own thread wakes at ``camera_rate``, takes the robot's latest frame and publishes
  the result; the control loop reads the newest value without waiting (a reference swap: a tuple
  assigned in one step, which Python makes atomic);
* ``inline``: the control loop calls :meth:`VisionLoop.poll` every tick, and a new frame is
  processed before that tick's policy call, as the training env's producer does. Deterministic:
  what a replay uses so its latents can be compared with a log's.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import cv2
import numpy as np

from torchloco.data.frames import fit_frame
from torchloco.deploy.interface import Frame
from torchloco.deploy.networks import VisionSpec
from torchloco.deploy.timing import LoopTimer

IMU_WIDTH = 6


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 ``[H, W]`` from a grey or BGR image; anything else is a ValueError naming its shape."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"camera frame has dtype {img.dtype}; expected uint8 (grey [H, W] or BGR [H, W, 3])")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    raise ValueError(f"camera frame has shape {img.shape}; expected grey [H, W] or BGR [H, W, 3]")


class VisionLoop:
    """``g_i`` behind its frame stack and IMU history.

    Args:
        spec: the loaded vision module (:class:`~torchloco.deploy.networks.VisionSpec`).
        on_frame: called with every new frame (grey, as the robot gave it) and its counter and time,
            e.g. by the recorder; runs on the vision thread in ``thread`` mode.
    """

    def __init__(self, spec: VisionSpec, on_frame: Callable[[np.ndarray, int, float], None] | None = None) -> None:
        self.spec = spec
        self.on_frame = on_frame
        k = spec.frame_spacing
        self.slots = 2 * k + 1
        self._frames = np.zeros((self.slots, spec.height, spec.width), np.uint8)
        self._count = 0
        self._imu = np.zeros((spec.history, IMU_WIDTH), np.float32)
        self._imu_fresh = True
        self._imu_lock = threading.Lock()  # held only to copy 6 values in, or the history out
        self._last_counter: int | None = None
        mean_gamma = spec.mean[spec.gamma_column : spec.gamma_column + 1].copy()
        self.latest: tuple[np.ndarray, np.ndarray, int] = (mean_gamma, np.zeros_like(spec.mean), -1)
        """``(gamma_ahead [1], z-scored prediction [D], frame counter)``: replaced whole, never mutated."""
        self.timer = LoopTimer("vision", 1.0 / spec.camera_rate)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.priority: int | None = None
        """Real-time priority of the thread (set by the runtime; None: normal)."""

    def warmup(self, calls: int = 5) -> None:
        """Run ``g_i`` on zeros (see :meth:`~torchloco.deploy.control.Controller.warmup`)."""
        sp = self.spec
        for _ in range(calls):
            sp.net(np.zeros((1, 3, sp.height, sp.width), np.uint8), np.zeros((1, sp.history, IMU_WIDTH), np.float32))

    # --- control-loop side -------------------------------------------------------------------------
    def push_imu(self, roll_pitch: np.ndarray, command: np.ndarray) -> None:
        reading = np.concatenate([np.asarray(roll_pitch, np.float32), np.asarray(command, np.float32)])
        with self._imu_lock:
            if self._imu_fresh:
                self._imu[:] = reading
                self._imu_fresh = False
            else:
                self._imu[:-1] = self._imu[1:]
                self._imu[-1] = reading

    def gamma_ahead(self) -> np.ndarray:
        if self.error is not None:
            raise RuntimeError(f"the vision loop stopped: {type(self.error).__name__}: {self.error}") from self.error
        return self.latest[0]

    def poll(self, frame: Frame | None) -> bool:
        """Process ``frame`` if its counter is new (``inline`` mode); returns whether it was."""
        if frame is None or frame.counter == self._last_counter:
            return False
        t0 = time.perf_counter()
        self._process(frame)
        dt = time.perf_counter() - t0
        self.timer.add(dt, dt)
        return True

    # --- the work --------------------------------------------------------------------------------
    def _process(self, frame: Frame) -> None:
        if self._last_counter is not None and frame.counter < self._last_counter:
            raise ValueError(f"camera frame counter went back: {frame.counter} after {self._last_counter}")
        self._last_counter = int(frame.counter)
        gray = to_gray(frame.image)
        if self.on_frame is not None:
            self.on_frame(gray, int(frame.counter), float(frame.time))
        fitted = fit_frame(gray, self.spec.height, self.spec.width)
        if self._count == 0:
            self._frames[:] = fitted
        else:
            self._frames[:-1] = self._frames[1:]
            self._frames[-1] = fitted
        self._count += 1
        s, k = self.slots - 1, self.spec.frame_spacing
        stack = self._frames[[s, s - k, s - 2 * k]][None]  # [1, 3, H, W]: current, -k, -2k
        with self._imu_lock:
            imu = self._imu[None].copy()
        pred = self.spec.net(stack, imu)[0].astype(np.float32)
        c = self.spec.gamma_column
        gamma = pred[c : c + 1] * self.spec.std[c : c + 1] + self.spec.mean[c : c + 1]
        self.latest = (gamma, pred, int(frame.counter))

    # --- thread mode ---------------------------------------------------------------------------------
    def start(self, latest_frame: Callable[[], Frame | None]) -> None:
        """Run on a daemon thread, polling ``latest_frame`` at the camera rate, until :meth:`stop`."""
        if self._thread is not None:
            raise RuntimeError("the vision loop is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(latest_frame,), name="torchloco-vision", daemon=True)
        self._thread.start()

    def _run(self, latest_frame: Callable[[], Frame | None]) -> None:
        from torchloco.deploy.timing import set_priority

        set_priority(self.priority, warn=False)
        period = self.timer.period
        start = time.perf_counter()
        k = 0
        try:
            while not self._stop.is_set():
                due = start + k * period
                wait = due - time.perf_counter()
                if wait > 0 and self._stop.wait(wait):
                    break
                t0 = time.perf_counter()
                frame = latest_frame()
                if frame is not None and frame.counter != self._last_counter:
                    self._process(frame)
                    t1 = time.perf_counter()
                    self.timer.add(t1 - t0, t1 - t0, max(0.0, t0 - due))
                k += 1
                behind = int((time.perf_counter() - start) / period) - k
                if behind > 0:  # no burst of catch-up calls: skip to the next due time
                    self.timer.skip(behind)
                    k += behind
        except BaseException as err:  # surfaced to the control loop at its next read
            self.error = err

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
