"""Record a runtime's run in both log formats, on a writer thread, committed in chunks.

    out_dir/native/    torchloco.data.native run: a chunk of ``chunk_steps`` steps is committed at a time
    out_dir/authors/   the authors' format: CSV lines fsynced every ``flush_rows`` rows, images before
                       the rows that name them

The control loop only copies the tick's values into a queue; the writer thread does the file work,
so a chunk written to disk never delays a tick. A crash loses at most the chunk (native) or rows
(authors) not yet committed; both readers read what was committed. Step rows hold what the
training logs hold (``RolloutLog``'s schema: time, roll/pitch, command, ``g_0``'s latents, the
vision latent when there is one, ``proprio``) plus the action and joint targets; the authors' CSV
gets the logger's columns (joint angles and velocities, torques, last action, foot forces, IMU).

``last_action`` in a row is ``a_{t-1}``, the action inside that row's ``proprio`` (so a row alone
gives the policy's input and a replay reproduces the latents); ``action`` (native) is ``a_t``.
"""

from __future__ import annotations

import queue
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data.authors_writer import AuthorsRunWriter
from torchloco.data.native import RolloutWriter
from torchloco.deploy.control import TickResult
from torchloco.deploy.interface import RobotState

FORMATS = ("native", "authors")
_STOP = object()


def _zeros_if_none(v: Any, n: int) -> np.ndarray:
    return np.zeros(n, np.float32) if v is None else np.asarray(v, np.float32).reshape(n)


class RunRecorder:
    """The runtime's recorder (pass it as ``Runtime(..., recorder=RunRecorder(out_dir))``).

    Args:
        out_dir: folder of the run (``native/`` and ``authors/`` go inside; must not hold them yet).
        formats: which of ``("native", "authors")`` to write.
        chunk_steps: steps per committed native chunk (500: every 5 s at 100 Hz).
        flush_rows: rows between fsyncs of the authors' CSV.
        meta: free-form metadata for the native log (rates, the system, the robot).
    """

    def __init__(
        self,
        out_dir,
        formats=FORMATS,
        chunk_steps: int = 500,
        flush_rows: int = 100,
        meta: dict | None = None,
        queue_size: int = 10_000,
    ) -> None:
        bad = [f for f in formats if f not in FORMATS]
        if bad or not formats:
            raise ValueError(f"formats = {list(formats)}; expected some of {list(FORMATS)}")
        self.out_dir = Path(out_dir)
        taken = [f for f in formats if (self.out_dir / f).exists() and any((self.out_dir / f).iterdir())]
        if taken:
            raise FileExistsError(f"{str(self.out_dir)!r} already holds a recording ({taken}); pick a new folder")
        self.formats = tuple(formats)
        self.native = (
            RolloutWriter(self.out_dir / "native", "gray", {"source": "torchloco.deploy", **(meta or {})}, chunk_steps)
            if "native" in formats
            else None
        )
        self.authors = (
            AuthorsRunWriter(self.out_dir / "authors", flush_rows=flush_rows) if "authors" in formats else None
        )
        self.chunk_steps = int(chunk_steps)
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._steps: list[dict] = []
        self._frames: list[dict] = []
        self.rows = self.frames = self.dropped = 0
        self.error: BaseException | None = None
        self._closed = False
        self.priority: int | None = None
        """Real-time priority of the writer thread (the runtime sets it with its own; None: normal)."""
        self._thread = threading.Thread(target=self._run, name="torchloco-recorder", daemon=True)
        self._thread.start()

    # --- called by the runtime (control and vision threads) ------------------------------------------
    def _put(self, item: Any) -> None:
        if self.error is not None:
            raise RuntimeError(f"the recorder stopped: {type(self.error).__name__}: {self.error}") from self.error
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # the disk cannot keep up: losing a row beats blocking the control loop
            self.dropped += 1

    def add_frame(self, gray: np.ndarray, counter: int, t: float) -> None:
        self._put(("frame", np.array(gray, np.uint8, copy=True), int(counter), float(t)))

    def add_step(self, state: RobotState, out: TickResult, command: np.ndarray, frame_counter: int) -> None:
        last = out.proprio[26:38]
        gamma_ahead = None if out.gamma_ahead is None else np.array(out.gamma_ahead, np.float32).reshape(1)
        self._put(
            (
                "step",
                {
                    "time": float(state.time),
                    "counter": int(frame_counter),
                    "rpy": np.array(state.roll_pitch, np.float32),
                    "command": np.array(command, np.float32),
                    "z": np.array(out.z, np.float32),
                    "gamma_t": np.array(out.gamma_now, np.float32),
                    "gamma_ahead": gamma_ahead,
                    "proprio": out.proprio.copy(),
                    "action": out.action.copy(),
                    "targets": out.joint_targets.astype(np.float32),
                    "q": np.array(state.joint_q, np.float32),
                    "qd": np.array(state.joint_qd, np.float32),
                    "last_action": last,
                    "torque": _zeros_if_none(state.joint_torque, 12),
                    "foot_force": _zeros_if_none(state.foot_force, 4),
                    "imu_g": _zeros_if_none(state.imu_gyro, 3),
                    "imu_a": _zeros_if_none(state.imu_acc, 3),
                },
            )
        )

    # --- the writer thread ------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while True:
                if self.priority is not None:  # set by the runtime after this thread started
                    from torchloco.deploy.timing import set_priority

                    set_priority(self.priority, warn=False)
                    self.priority = None
                item = self._queue.get()
                if item is _STOP:
                    break
                if item[0] == "frame":
                    self._frame(*item[1:])
                else:
                    self._step(item[1])
            self._commit_native()
        except BaseException as err:
            self.error = err

    def _frame(self, gray: np.ndarray, counter: int, t: float) -> None:
        self.frames += 1
        if self.authors is not None:
            self.authors.add_frame(gray, counter)
        if self.native is not None:
            self._frames.append({"t": t, "counter": counter, "gray": gray})

    def _step(self, r: dict) -> None:
        self.rows += 1
        if self.authors is not None:
            latent = np.concatenate(
                [r["z"], r["gamma_t"], r["gamma_ahead"] if r["gamma_ahead"] is not None else np.zeros(1, np.float32)]
            )
            self.authors.add_row(
                {
                    "time_from_start": r["time"],
                    "rpy": r["rpy"],
                    "joint_angles": r["q"],
                    "joint_vel": r["qd"],
                    "torque": r["torque"],
                    "last_action": r["last_action"],
                    "foot_force": r["foot_force"],
                    "command": r["command"],
                    "prop_latent": latent,
                    "control_latent": latent,
                    "imu_g": r["imu_g"],
                    "imu_a": r["imu_a"],
                },
                r["counter"],
            )
        if self.native is not None:
            self._steps.append(r)
            if len(self._steps) >= self.chunk_steps:
                self._commit_native()

    def _commit_native(self) -> None:
        if self.native is None or not self._steps:
            return
        s, n = self._steps, len(self._steps)
        stack = lambda k: torch.from_numpy(np.stack([r[k] for r in s]))  # noqa: E731
        cols = {
            K.RUN_TIME: torch.tensor([r["time"] for r in s], dtype=torch.float64),
            K.EPISODE_ID: torch.zeros(n, dtype=torch.int64),
            K.CAMERA_COUNTER: torch.tensor([r["counter"] for r in s], dtype=torch.int64),
            K.ROLL_PITCH: stack("rpy"),
            K.COMMAND: stack("command"),
            K.LATENT_Z: stack("z"),
            K.LATENT_GAMMA_NOW: stack("gamma_t"),
            K.PROPRIO: stack("proprio"),
            K.ACTION: stack("action"),
            (K.LOG, "joint_targets"): stack("targets"),
        }
        if s[0]["gamma_ahead"] is not None:
            cols[K.LATENT_GAMMA_AHEAD] = stack("gamma_ahead")
        # frames first: append_steps commits the chunk once it is full, frames and steps together
        if self._frames:
            f = self._frames
            self.native.append_frames(
                TensorDict(
                    {
                        K.RUN_TIME: torch.tensor([x["t"] for x in f], dtype=torch.float64),
                        K.CAMERA_COUNTER: torch.tensor([x["counter"] for x in f], dtype=torch.int64),
                        K.CAMERA_GRAY: torch.from_numpy(np.stack([x["gray"] for x in f])),
                    },
                    batch_size=[len(f)],
                )
            )
        self.native.append_steps(TensorDict(cols, batch_size=[n]))
        self.native.flush()
        self._steps, self._frames = [], []

    def close(self) -> dict:
        """Commit what is queued and close the files; returns what was written (paths and counts)."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join()
            if self.authors is not None:
                self.authors.close()
            if self.rows and not self.frames:
                warnings.warn(
                    f"{self.out_dir}: the run recorded no camera frames; the log readers (and the CMS stage) "
                    "need frames, so these logs hold steps only",
                    stacklevel=2,
                )
        if self.error is not None:
            raise RuntimeError(f"the recorder failed: {type(self.error).__name__}: {self.error}") from self.error
        return {
            "dir": str(self.out_dir),
            "formats": list(self.formats),
            "rows": self.rows,
            "frames": self.frames,
            "dropped": self.dropped,
        }
