"""Record a runtime's run in both log formats, in a writer process, committed in chunks.

    out_dir/native/    torchloco.data.native run: a chunk of ``chunk_steps`` steps is committed at a time
    out_dir/authors/   the authors' format: CSV lines fsynced every ``flush_rows`` rows, images before
                       the rows that name them

The control loop only copies the tick's values into a queue; a writer process does the file work,
so a chunk written to disk never delays a tick (not even through the interpreter lock). A crash loses at most the chunk (native) or rows
(authors) not yet committed; both readers read what was committed. Step rows hold what the
training logs hold (``RolloutLog``'s schema: time, roll/pitch, command, ``g_0``'s latents, the
vision latent when there is one, ``proprio``) plus the action and joint targets; the authors' CSV
gets the logger's columns (joint angles and velocities, torques, last action, foot forces, IMU).

``last_action`` in a row is ``a_{t-1}``, the action inside that row's ``proprio`` (so a row alone
gives the policy's input and a replay reproduces the latents); ``action`` (native) is ``a_t``.
"""

from __future__ import annotations

import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time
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
_STOP = "stop"
# The writer is a fresh interpreter started with ``-c`` (not multiprocessing's spawn, which re-runs
# a user's script that lacks a ``__main__`` guard); items travel pickled over its stdin.
_CHILD = "from torchloco.deploy.recorder import _writer_main; _writer_main()"


def _zeros_if_none(v: Any, n: int) -> np.ndarray:
    return np.zeros(n, np.float32) if v is None else np.asarray(v, np.float32).reshape(n)


class RunRecorder:
    """The runtime's recorder (pass it as ``Runtime(..., recorder=RunRecorder(out_dir))``).

    The files are written by a separate process: a chunk commit (stacking rows, memory-mapping,
    fsync) holds Python's interpreter lock for tens of milliseconds in all, which a thread of the
    control process would take from the control loop in slices (measured: ticks 2-3 ms late and
    missed deadlines at every commit). The control loop only puts the tick's values on a queue; a
    sender thread pickles them down a pipe to the writer.

    Args:
        out_dir: folder of the run (``native/`` and ``authors/`` go inside; must not hold them yet).
        formats: which of ``("native", "authors")`` to write.
        chunk_steps: steps per committed native chunk (500: every 5 s at 100 Hz).
        flush_rows: rows between fsyncs of the authors' CSV.
        meta: free-form metadata for the native log (rates, the system, the robot).
        queue_size: items the queue holds before a row is dropped (counted in ``dropped``) rather
            than block the control loop.
        start_timeout: [s] how long to wait for the writer process to start (it imports torch).
    """

    def __init__(
        self,
        out_dir,
        formats=FORMATS,
        chunk_steps: int = 500,
        flush_rows: int = 100,
        meta: dict | None = None,
        queue_size: int = 10_000,
        start_timeout: float = 120.0,
    ) -> None:
        bad = [f for f in formats if f not in FORMATS]
        if bad or not formats:
            raise ValueError(f"formats = {list(formats)}; expected some of {list(FORMATS)}")
        if int(chunk_steps) < 1 or int(flush_rows) < 1:
            raise ValueError(f"chunk_steps = {chunk_steps!r}, flush_rows = {flush_rows!r}; expected integers >= 1")
        self.out_dir = Path(out_dir)
        taken = [f for f in formats if (self.out_dir / f).exists() and any((self.out_dir / f).iterdir())]
        if taken:
            raise FileExistsError(f"{str(self.out_dir)!r} already holds a recording ({taken}); pick a new folder")
        self.formats = tuple(formats)
        self.chunk_steps = int(chunk_steps)
        self.rows = self.frames = self.dropped = 0
        self.error: BaseException | None = None
        self._closed = False
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._results: queue.Queue = queue.Queue()
        self._failed = threading.Event()
        root = str(Path(__file__).resolve().parents[2])  # torchloco importable as in this process
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
        self._process = subprocess.Popen(
            [sys.executable, "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env
        )
        pickle.dump((self.out_dir, self.formats, self.chunk_steps, int(flush_rows), meta or {}), self._process.stdin)
        self._process.stdin.flush()
        threading.Thread(target=self._read_reports, name="torchloco-recorder-reports", daemon=True).start()
        status = self._result(start_timeout, "start")
        if status[0] != "ready":
            self._process.kill()
            self._process.wait()
            raise self._error_from(status)
        self._sender = threading.Thread(target=self._send, name="torchloco-recorder-sender", daemon=True)
        self._sender.start()

    # --- called by the runtime (control and vision threads) ------------------------------------------
    def _put(self, item: Any) -> None:
        if self._failed.is_set():
            if self.error is None:
                self.error = self._error_from(self._result(10.0, "report its failure"))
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

    # --- the pipe to the writer process ---------------------------------------------------------------
    def _send(self) -> None:
        pipe = self._process.stdin
        while True:
            item = self._queue.get()
            try:
                pickle.dump(item, pipe, protocol=pickle.HIGHEST_PROTOCOL)
                if item == _STOP or self._queue.empty():
                    pipe.flush()
            except (BrokenPipeError, OSError, ValueError):  # the writer died; its report says why
                self._failed.set()
                return
            if item == _STOP:
                pipe.close()
                return

    def _read_reports(self) -> None:
        while True:
            try:
                report = pickle.load(self._process.stdout)
            except (EOFError, OSError, pickle.UnpicklingError):
                return
            if report[0] == "error":
                self._failed.set()
            self._results.put(report)

    def _result(self, timeout: float, what: str) -> tuple:
        """The writer process's next report, or ("died", why) when it ended without one."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self._results.get(timeout=0.2)
            except queue.Empty:
                code = self._process.poll()
                if code is not None and self._results.empty():
                    return ("died", f"the writer process ended (exit code {code}) before it could {what}")
                if time.monotonic() > deadline:
                    return ("died", f"the writer process did not {what} within {timeout:.0f} s")

    @staticmethod
    def _error_from(status: tuple) -> BaseException:
        if status[0] == "error":
            err = status[1]
            return err if isinstance(err, BaseException) else RuntimeError(str(err))
        return RuntimeError(status[1] if len(status) > 1 else f"unexpected report {status!r}")

    def close(self, timeout: float = 300.0) -> dict:
        """Commit what is queued and close the files; returns what was written (paths and counts)."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            status = self._result(timeout, "commit its last rows")
            if status[0] == "done":
                self.rows, self.frames = status[1]["rows"], status[1]["frames"]
            elif self.error is None:
                self.error = self._error_from(status)
            try:
                self._process.wait(10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
            if self.rows and not self.frames and self.error is None:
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


# --- the writer process -------------------------------------------------------------------------------
def _writer_main() -> None:
    """Entry point of the writer process: items pickled on stdin, reports pickled on stdout.

    Ctrl-C in a terminal reaches the whole process group: the writer ignores it and commits what
    the control process sends before its ``stop`` (or before its pipe closes, if that process died).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    reports = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a stray print goes to stderr, not into the reports
    items = sys.stdin.buffer

    def report(*msg) -> None:
        pickle.dump(msg, reports)
        reports.flush()

    try:
        files = _RunFiles(*pickle.load(items))
    except BaseException as err:
        report("error", _picklable(err))
        return
    report("ready")
    try:
        while True:
            try:
                item = pickle.load(items)
            except EOFError:  # the control process died: keep what came
                break
            if item == _STOP:
                break
            if item[0] == "frame":
                files.frame(*item[1:])
            else:
                files.step(item[1])
        files.close()
    except BaseException as err:
        report("error", _picklable(err))
        os._exit(1)
    report("done", {"rows": files.rows, "frames": files.frames})
    reports.close()
    os._exit(0)  # everything is committed: skip the interpreter's teardown (a second with torch loaded)


def _picklable(err: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(err))
        return err
    except Exception:
        return RuntimeError(f"{type(err).__name__}: {err}")


class _RunFiles:
    """The files of one recording (lives in the writer process)."""

    def __init__(self, out_dir: Path, formats: tuple, chunk_steps: int, flush_rows: int, meta: dict) -> None:
        self.native = (
            RolloutWriter(out_dir / "native", "gray", {"source": "torchloco.deploy", **meta}, chunk_steps)
            if "native" in formats
            else None
        )
        self.authors = AuthorsRunWriter(out_dir / "authors", flush_rows=flush_rows) if "authors" in formats else None
        self.chunk_steps = chunk_steps
        self._steps: list[dict] = []
        self._frames: list[dict] = []
        self.rows = self.frames = 0

    def close(self) -> None:
        self._commit_native()
        if self.authors is not None:
            self.authors.close()

    def frame(self, gray: np.ndarray, counter: int, t: float) -> None:
        self.frames += 1
        if self.authors is not None:
            self.authors.add_frame(gray, counter)
        if self.native is not None:
            self._frames.append({"t": t, "counter": counter, "gray": gray})

    def step(self, r: dict) -> None:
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
