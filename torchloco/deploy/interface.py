"""What the runtime needs of a robot: :class:`RobotInterface` and the values it exchanges.

A robot (real, simulated or a replayed log) implements three methods::

    read_state() -> RobotState          # called once per control tick (100 Hz)
    send_joint_targets(q) -> None       # 12 joint-position targets [rad], the robot's joint order
    latest_frame() -> Frame | None      # the newest camera image, or None before the first

It may raise :class:`RobotStopped` from any of them to end the run cleanly (an emergency stop, a
fall in simulation, the end of a log). ``close()`` is called at the end when the robot has one.
Everything is plain numpy: no torch, TensorDict or simulator types cross this boundary.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

NUM_JOINTS = 12


class RobotStopped(Exception):
    """Raised by a robot to end the run: the message says why (it goes into the run's report)."""


@dataclass
class RobotState:
    """One reading of the robot, taken at the start of a control tick.

    Joint values are in the robot's joint order (A1: FR, FL, RR, RL legs; hip, thigh, calf each).
    """

    time: float
    """[s] on the robot's clock (simulated time, a log's time, or the robot's own)."""
    roll_pitch: np.ndarray
    """[rad] (2,) trunk roll and pitch from the IMU."""
    joint_q: np.ndarray
    """[rad] (12,) joint positions."""
    joint_qd: np.ndarray
    """[rad/s] (12,) joint velocities."""
    command: np.ndarray | None = None
    """(4,) ``[vx [m/s], vy [m/s], wz [rad/s], 0]`` from the robot's joystick (or a log); None: the
    runtime's own command."""
    last_action: np.ndarray | None = None
    """(12,) the action the robot applied last, when it knows better than the runtime (a replayed
    log: the logged action, so the latents match the log's); None: the runtime's previous action."""
    joint_torque: np.ndarray | None = None
    """[N m] (12,) measured torques, only recorded."""
    foot_force: np.ndarray | None = None
    """[N] (4,) foot contact forces, only recorded."""
    imu_gyro: np.ndarray | None = None
    """[rad/s] (3,) only recorded."""
    imu_acc: np.ndarray | None = None
    """[m/s^2] (3,) only recorded."""


@dataclass
class Frame:
    """One camera image and its counter (the counter says whether it is new)."""

    image: np.ndarray
    """uint8 ``[H, W]`` grey or ``[H, W, 3]`` BGR (OpenCV's order); fitted to the vision module's size."""
    counter: int
    """Increases by at least one for every new image (0-based)."""
    time: float
    """[s] on the robot's clock, when the image was taken."""


@runtime_checkable
class RobotInterface(Protocol):
    """The three calls the runtime makes on a robot (see the module docstring)."""

    def read_state(self) -> RobotState: ...

    def send_joint_targets(self, joint_q: np.ndarray) -> None: ...

    def latest_frame(self) -> Frame | None: ...


def check_state(state: RobotState) -> None:
    """Raise a ValueError naming the field when a reading has the wrong size or is not finite."""
    for name, size in (("roll_pitch", 2), ("joint_q", NUM_JOINTS), ("joint_qd", NUM_JOINTS)):
        value = np.asarray(getattr(state, name))
        if value.shape != (size,):
            raise ValueError(f"RobotState.{name} has shape {value.shape}; expected ({size},)")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"RobotState.{name} is not finite: {value.tolist()}")
    for name, size in (("command", 4), ("last_action", NUM_JOINTS)):
        value = getattr(state, name)
        if value is not None and np.asarray(value).shape != (size,):
            raise ValueError(f"RobotState.{name} has shape {np.asarray(value).shape}; expected ({size},) or None")
