"""Log replay as a robot: a recorded run (native or the authors' format) behind
:class:`~torchloco.deploy.interface.RobotInterface`, and the comparison of a replay's latents with
the log's.

    robot = ReplayRobot("runs/rollout_23-05-01_10-00-00")
    report = Runtime(system, robot, RuntimeConfig(pace="fast"), recorder=RunRecorder(out)).run()
    compare_latents(read_run(out / "native"), robot.log)

Each control tick reads the next row: roll/pitch, joint angles and velocities, the command and the
logged previous action (so the policy's input is the logged one and ``g_0`` sees the history the
robot saw), and the row's camera frame. The joint targets the runtime sends are kept
(:attr:`ReplayRobot.targets`); the log's rows do not react to them (open loop). The run ends at the
log's last row (:class:`~torchloco.deploy.interface.RobotStopped`).

A native row gives its state through ``proprio`` (``[rp, q - q_default, qd, a_{t-1}, command]``);
an authors' row through ``joint_angles``, ``joint_vel`` and ``last_action``.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from torchloco import keys as K
from torchloco.data.authors import LOG_EXTRA
from torchloco.data.io import read_run
from torchloco.data.log import LogFormatError, RolloutLog
from torchloco.deploy.control import A1_DEFAULT_JOINT_Q
from torchloco.deploy.interface import Frame, RobotState, RobotStopped

LATENT_KEYS = {"z": K.LATENT_Z, "gamma_t": K.LATENT_GAMMA_NOW, "gamma_ahead": K.LATENT_GAMMA_AHEAD}


def _np(log: RolloutLog, key: Any) -> np.ndarray:
    return log.steps.get(key).numpy()


class ReplayRobot:
    """A recorded run played back row by row (see the module docstring).

    Args:
        log: a :class:`RolloutLog` or a run folder (native or authors', detected).
        default_joint_q: [rad] the pose ``proprio``'s joint angles are offsets from (native logs).
    """

    def __init__(self, log: RolloutLog | str | os.PathLike, default_joint_q=A1_DEFAULT_JOINT_Q) -> None:
        self.log = log if isinstance(log, RolloutLog) else read_run(log)
        lg, name = self.log, f"log {self.log.name!r} ({self.log.meta.get('path', 'in memory')})"
        have = set(lg.steps.keys(True, True))
        q0 = np.asarray(default_joint_q, np.float32)
        self.time = _np(lg, K.RUN_TIME)
        self.roll_pitch = _np(lg, K.ROLL_PITCH)
        self.command = _np(lg, K.COMMAND)
        if K.PROPRIO in have:
            p = _np(lg, K.PROPRIO)
            self.q, self.qd, self.last_action = p[:, 2:14] + q0, p[:, 14:26], p[:, 26:38]
        elif (*LOG_EXTRA, "joint_angles") in have:
            self.q = _np(lg, (*LOG_EXTRA, "joint_angles")).astype(np.float32)
            self.qd = _np(lg, (*LOG_EXTRA, "joint_vel")).astype(np.float32)
            self.last_action = _np(lg, (*LOG_EXTRA, "last_action")).astype(np.float32)
        else:
            raise LogFormatError(
                f"{name} has neither 'proprio' (native) nor the authors' joint columns: the runtime "
                "cannot rebuild the policy's input from it"
            )
        self.counter = _np(lg, K.CAMERA_COUNTER)
        pix = lg.frames.get(lg.frame_key).numpy()
        self._frames = {
            int(c): (pix[i], float(t))
            for i, (c, t) in enumerate(
                zip(lg.frames.get(K.CAMERA_COUNTER).tolist(), lg.frames.get(K.RUN_TIME).tolist())
            )
        }
        self.i = 0
        self.targets: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.time)

    def read_state(self) -> RobotState:
        i = self.i
        if i >= len(self):
            raise RobotStopped(f"end of the log {self.log.name!r} after {len(self)} rows")
        return RobotState(
            time=float(self.time[i]),
            roll_pitch=self.roll_pitch[i],
            joint_q=self.q[i],
            joint_qd=self.qd[i],
            command=self.command[i],
            last_action=self.last_action[i],
        )

    def send_joint_targets(self, joint_q: np.ndarray) -> None:
        self.targets.append(np.asarray(joint_q, np.float32).copy())
        self.i += 1

    def latest_frame(self) -> Frame | None:
        c = int(self.counter[min(self.i, len(self) - 1)])
        if c < 0 or c not in self._frames:
            return None
        image, t = self._frames[c]
        return Frame(image=image, counter=c, time=t)


def compare_latents(replayed: RolloutLog, logged: RolloutLog) -> dict[str, Any]:
    """Per latent (``z``, ``gamma_t``, ``gamma_ahead``) the max and mean absolute difference between a
    replay's recording and the log it replayed, row by row, over the rows where both are finite.

    Raises:
        LogFormatError: the two have different row counts or times (not a replay of that log).
    """
    n_r, n_l = len(replayed), len(logged)
    if n_r != n_l:
        raise LogFormatError(f"the replay has {n_r} rows, the log {logged.name!r} {n_l}: not a full replay of it")
    t_r, t_l = _np(replayed, K.RUN_TIME), _np(logged, K.RUN_TIME)
    if not np.allclose(t_r, t_l, atol=1e-9, rtol=0):
        i = int(np.nonzero(~np.isclose(t_r, t_l, atol=1e-9, rtol=0))[0][0])
        raise LogFormatError(f"row {i}: the replay's time {t_r[i]!r} differs from the log's {t_l[i]!r}")
    out: dict[str, Any] = {"rows": n_r}
    for name, key in LATENT_KEYS.items():
        if key not in replayed.steps.keys(True, True) or key not in logged.steps.keys(True, True):
            continue
        a, b = _np(replayed, key).astype(np.float64), _np(logged, key).astype(np.float64)
        ok = np.isfinite(a).all(-1) & np.isfinite(b).all(-1)
        d = np.abs(a[ok] - b[ok])
        out[name] = {
            "rows": int(ok.sum()),
            "max_abs": float(d.max()) if d.size else float("nan"),
            "mean_abs": float(d.mean()) if d.size else float("nan"),
        }
    return out
