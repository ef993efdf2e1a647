"""The deployment runtime: a deployed system driving a :class:`~torchloco.deploy.interface.RobotInterface`.

    from torchloco.deploy import Runtime, RuntimeConfig, load_deployment
    system = load_deployment("export/deployment.json")
    report = Runtime(system, my_robot, RuntimeConfig(duration=10.0, command=(0.4, 0, 0, 0))).run()

Every control tick (100 Hz): read the robot's state, push the IMU reading for ``g_i``, take the
newest vision latent (never waiting for it), run ``g_0`` and the policy, send the joint targets,
hand the tick's values to the recorder (which writes in its own process). ``g_i`` runs at 15 Hz on
its own thread (``vision_mode="thread"``) or inside the tick that sees a new frame (``"inline"``,
deterministic; the default when the loop is not paced in real time).

Pacing: ``"realtime"`` sleeps until each tick's scheduled start; a tick that ends more than one
period after it was due is a missed deadline, and a loop that fell behind by whole periods skips
them rather than bursting. ``"fast"`` runs ticks back to back (a simulator or a log sets the
time); a tick longer than one period counts as missed. Imports torch (through the networks),
numpy and OpenCV only: no simulator, TensorDict or TorchRL.
"""

from __future__ import annotations

import gc
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch

from torchloco.deploy.control import A1_DEFAULT_JOINT_Q, Controller, TickResult
from torchloco.deploy.interface import RobotInterface, RobotState, RobotStopped, check_state
from torchloco.deploy.networks import DeployedSystem
from torchloco.deploy.timing import LoopTimer, cpu_steal_s, set_priority
from torchloco.deploy.vision_loop import VisionLoop, to_gray

PACES = ("realtime", "fast")
VISION_MODES = ("thread", "inline")


@dataclass
class RuntimeConfig:
    """How the runtime runs (``recipes/deploy.py`` flags of the same names)."""

    control_hz: float = 100.0
    pace: str = "realtime"
    vision_mode: str | None = None
    """``thread`` or ``inline``; None: ``thread`` at real-time pace, ``inline`` otherwise."""
    duration: float | None = None
    """[s] of control ticks to run (``duration * control_hz`` ticks); None: until the robot stops."""
    command: tuple[float, float, float, float] = (0.4, 0.0, 0.0, 0.0)
    """``[vx [m/s], vy [m/s], wz [rad/s], 0]`` when the robot reports none."""
    torch_threads: int = 1
    """Intra-op threads of torch (one per loop keeps the two loops from fighting over cores)."""
    default_joint_q: tuple[float, ...] = A1_DEFAULT_JOINT_Q
    priority: int | None = None
    """Real-time priority (``SCHED_FIFO``, 1-99) of the runtime's threads: the control loop at this, the
    vision thread one below (the recorder's process stays at normal priority: it shares no lock with them), so that other processes on the machine do not delay a
    tick (and a thread holding the interpreter lock is not left waiting for a core). Needs the
    right to use it (root or ``CAP_SYS_NICE``); without it a warning says so and the run goes on at
    normal priority. None: normal priority."""
    switch_interval: float | None = 0.0005
    """[s] Python's thread switch interval during the run (``sys.setswitchinterval``): the default 5 ms
    lets the vision thread hold the interpreter for half a control period; None: leave it."""

    def __post_init__(self) -> None:
        if not self.control_hz > 0:
            raise ValueError(f"control_hz = {self.control_hz!r}; expected > 0 [Hz]")
        if self.pace not in PACES:
            raise ValueError(f"pace = {self.pace!r}; expected one of {PACES}")
        if self.vision_mode is not None and self.vision_mode not in VISION_MODES:
            raise ValueError(f"vision_mode = {self.vision_mode!r}; expected one of {VISION_MODES} or None")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"duration = {self.duration!r}; expected > 0 [s] or None")
        cmd = np.asarray(self.command, np.float32).reshape(-1)
        if cmd.shape != (4,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"command = {self.command!r}; expected 4 finite numbers [vx, vy, wz, 0]")
        self.command = tuple(float(v) for v in cmd)

    @property
    def resolved_vision_mode(self) -> str:
        return self.vision_mode or ("thread" if self.pace == "realtime" else "inline")


@dataclass
class RunReport:
    """What a run did: ticks, why it stopped, and the timing of both loops."""

    ticks: int
    stopped: str | None
    """The robot's reason when it stopped the run (a fall, the end of a log); None: it ran its duration."""
    control: dict
    vision: dict | None
    wall_s: float
    """[s] the loop's own wall time, from the first tick's scheduled start to the last tick's end."""
    robot_time_s: float
    recording: dict | None = None
    system: dict = field(default_factory=dict)
    steal_s: float | None = None
    """[s] CPU time the hypervisor gave to other guests during the loop (all cores; None: not known).
    More than a few ms explains missed deadlines that the runtime could not prevent."""

    @property
    def missed_deadlines(self) -> int:
        return int(self.control["missed_deadlines"])

    def to_dict(self) -> dict[str, Any]:
        return {
            "ticks": self.ticks,
            "stopped": self.stopped,
            "wall_s": round(self.wall_s, 3),
            "robot_time_s": round(self.robot_time_s, 4),
            "steal_s": self.steal_s,
            "control": self.control,
            "vision": self.vision,
            "recording": self.recording,
            "system": self.system,
        }


class Runtime:
    """Runs ``system`` on ``robot`` (see the module docstring).

    Args:
        recorder: a :class:`~torchloco.deploy.recorder.RunRecorder` (or anything with ``add_step``,
            ``add_frame``, ``close``), or None to record nothing.
        command_fn: ``robot time [s] -> command (4,)``, used when the robot reports no command;
            None: the config's constant command.
    """

    def __init__(
        self,
        system: DeployedSystem,
        robot: RobotInterface,
        config: RuntimeConfig | None = None,
        recorder: Any = None,
        command_fn: Callable[[float], Any] | None = None,
    ) -> None:
        missing = [
            m for m in ("read_state", "send_joint_targets", "latest_frame") if not callable(getattr(robot, m, None))
        ]
        if missing:
            raise TypeError(
                f"{type(robot).__name__} lacks {missing}: a robot implements RobotInterface "
                "(read_state, send_joint_targets, latest_frame)"
            )
        self.system, self.robot = system, robot
        self.cfg = config or RuntimeConfig()
        self.recorder = recorder
        self.command_fn = command_fn
        self.controller = Controller(system, self.cfg.default_joint_q)
        self.vision = VisionLoop(system.vision, self._on_frame) if system.vision is not None else None
        self.timer = LoopTimer("control", 1.0 / self.cfg.control_hz)
        self._frame_counter = -1

    # --- frames for the recording --------------------------------------------------------------------
    def _on_frame(self, gray: np.ndarray, counter: int, t: float) -> None:
        if self.recorder is not None:
            self.recorder.add_frame(gray, counter, t)
        self._frame_counter = counter

    def _record_blind_frame(self) -> None:
        frame = self.robot.latest_frame()  # no vision module: the recording still keeps the camera
        if frame is not None and frame.counter != self._frame_counter:
            self._on_frame(to_gray(frame.image), int(frame.counter), float(frame.time))

    # --- the loop ------------------------------------------------------------------------------------
    def _command(self, state: RobotState) -> np.ndarray:
        if state.command is not None:
            return np.asarray(state.command, np.float32)
        if self.command_fn is not None:
            return np.asarray(self.command_fn(state.time), np.float32).reshape(4)
        return np.asarray(self.cfg.command, np.float32)

    def _tick(self, inline: bool) -> tuple[RobotState, TickResult, np.ndarray, float]:
        """One tick; returns the state, what was computed, the command and the runtime's own time [s]
        (the tick without the robot's ``read_state`` and ``send_joint_targets``)."""
        state = self.robot.read_state()
        t0 = time.perf_counter()
        check_state(state)
        command = self._command(state)
        gamma = None
        if self.vision is not None:
            self.vision.push_imu(state.roll_pitch, command)
            if inline:
                self.vision.poll(self.robot.latest_frame())
            gamma = self.vision.gamma_ahead()
        elif self.recorder is not None:
            self._record_blind_frame()  # before the targets go out: the frame of this tick's state
        out = self.controller.step(state, command, gamma)
        work = time.perf_counter() - t0
        self.robot.send_joint_targets(out.joint_targets)
        return state, out, command, work

    def run(self) -> RunReport:
        """Run until the duration is over or the robot raises :class:`RobotStopped`; returns the report.

        The recorder is closed (its last chunk committed) and the vision thread stopped however the
        run ends; an exception other than ``RobotStopped`` is raised after that.
        """
        cfg = self.cfg
        torch.set_num_threads(cfg.torch_threads)
        period = 1.0 / cfg.control_hz
        ticks = None if cfg.duration is None else int(round(cfg.duration * cfg.control_hz))
        mode = cfg.resolved_vision_mode
        realtime = cfg.pace == "realtime"
        stopped, k, done, robot_time = None, 0, 0, 0.0
        self.controller.warmup()
        if self.vision is not None:
            self.vision.warmup()
        restore = set_priority(cfg.priority)
        if self.vision is not None and mode == "thread":
            self.vision.priority = None if cfg.priority is None else max(1, cfg.priority - 1)
            self.vision.start(self.robot.latest_frame)
        recording = None
        gc.collect()
        gc.freeze()  # what exists now is never scanned again: collections during the run stay short
        switch = sys.getswitchinterval()
        if cfg.switch_interval is not None:
            sys.setswitchinterval(cfg.switch_interval)
        steal0 = cpu_steal_s()
        start = time.perf_counter()
        try:
            while ticks is None or done < ticks:
                due = start + k * period
                if realtime:
                    wait = due - time.perf_counter()
                    if wait > 0:
                        time.sleep(wait)
                t_start = time.perf_counter()
                late = max(0.0, t_start - due) if realtime else 0.0
                try:
                    state, out, command, work = self._tick(inline=mode == "inline")
                except RobotStopped as why:
                    stopped = str(why) or type(why).__name__
                    break
                total = time.perf_counter() - t_start
                self.timer.add(work, total, late)
                robot_time = state.time
                if self.recorder is not None:
                    self.recorder.add_step(state, out, command, self._frame_counter)
                done += 1
                k += 1
                if realtime:
                    behind = int((time.perf_counter() - start) / period) - k
                    if behind > 0:
                        self.timer.skip(behind)
                        k += behind
        finally:
            wall = time.perf_counter() - start
            steal1 = cpu_steal_s()
            sys.setswitchinterval(switch)
            gc.unfreeze()
            restore()
            if self.vision is not None:
                self.vision.stop()
            if self.recorder is not None:
                recording = self.recorder.close()
            close = getattr(self.robot, "close", None)
            if callable(close):
                close()
        vision = self.vision.timer.summary() if self.vision is not None else None
        if vision is not None:
            vision["mode"] = mode
        return RunReport(
            done,
            stopped,
            self.timer.summary(),
            vision,
            wall,
            robot_time,
            recording,
            {**self.system.describe(), "pace": cfg.pace},
            None if steal0 is None or steal1 is None else round(steal1 - steal0, 3),
        )
