"""The simulator as a robot: one :class:`~torchloco.envs.locomotion.LocomotionEnv` robot behind
:class:`~torchloco.deploy.interface.RobotInterface`.

The only module of ``torchloco.deploy`` that imports the simulator (Newton, Warp, TorchRL through
the env); import it only to run in simulation. Each ``send_joint_targets`` advances the physics by
one control step (the env's ``substeps`` x ``physics_dt``), so the runtime's pace decides whether
simulated time keeps up with the wall clock (``realtime``) or runs as fast as it can (``fast``).

What the training env did between an action and the motors, this robot does between the targets
and the motors: they take effect ``latency_steps`` control steps later (the policy's
``action_delay``, standing for the real robot's latency) and are clamped to the joint limits. The
camera renders at ``camera_rate`` on the control thread (the renderer shares the physics state),
and :meth:`SimRobot.latest_frame` hands out the newest image without rendering.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from torchloco.deploy.interface import Frame, RobotState, RobotStopped
from torchloco.envs.config import EnvConfig
from torchloco.envs.locomotion import STAIR_KINDS, LocomotionEnv


class SimRobot:
    """One simulated A1.

    Args:
        terrain: ``terrain.mix`` of the env (default flat ground), e.g. ``{"stairs_up": 1.0}``.
        camera: ``{"width": W, "height": H}`` to render frames (None: no camera).
        latency_steps: control steps before targets act (None: 2, the released ``action_delay``).
        stop_on_fall: raise :class:`RobotStopped` when the env's termination rules say it fell.
        settle_steps: control steps standing in the default pose before the clock starts.
        env: other :class:`~torchloco.envs.config.EnvConfig` fields.
    """

    def __init__(
        self,
        terrain: dict[str, float] | None = None,
        camera: dict[str, Any] | None = None,
        camera_rate: float = 15.0,
        latency_steps: int | None = None,
        seed: int = 0,
        stop_on_fall: bool = True,
        settle_steps: int = 50,
        **env: Any,
    ) -> None:
        fields: dict[str, Any] = {
            "num_envs": 1,
            "seed": seed,
            "proprio_history": 0,
            "push_force": (0.0, 0.0),
            "randomization": {"enabled": False},
            "camera": camera,
            "camera_rate": camera_rate,
            "episode_length": 10**9,
            "cuda_graph": False,
        }
        if terrain is not None:
            fields["terrain"] = {"mix": dict(terrain)}
        fields.update(env)
        self.cfg = EnvConfig.from_mapping(fields)
        if self.cfg.device != "cpu":
            self.cfg = replace(self.cfg, device="cpu")  # one robot: the CPU beats a GPU's launch latency
        self.env = LocomotionEnv(self.cfg)
        self.env.reset()
        self.sim = self.env.sim
        self.dt = float(self.sim.control_dt)
        delay = 2 if latency_steps is None else int(latency_steps)
        if delay < 0:
            raise ValueError(f"latency_steps = {latency_steps!r}; expected an integer >= 0")
        q0 = self.sim.default_joint_q.numpy().copy()
        self._queue: deque = deque([q0] * (delay + 1), maxlen=delay + 1)
        self._lo, self._hi = (t.numpy() for t in self.sim.joint_limits)
        self.steps = 0
        # the env's rules: looser pitch and height limits on stairs and inclines than on flat ground
        self._on_stairs = bool(torch.isin(self.sim.terrain.kind[:1].cpu(), STAIR_KINDS)[0])
        self.stop_on_fall = stop_on_fall
        self._frame: Frame | None = None
        self._camera_clock = -1
        self._frame_counter = -1
        self._settle(settle_steps)
        self._render_if_due()

    def _settle(self, steps: int) -> None:
        """Stand in the default pose for ``steps`` control steps, then start the clock at 0: the first
        steps and renders load kernels (seconds), which must not land on the runtime's first ticks,
        and a robot is standing when its controller starts."""
        q0 = torch.from_numpy(self._queue[0])[None]
        for _ in range(steps):
            self.sim.step(q0)
        if self.sim.camera is not None:
            self.sim.camera.render()
        self.steps = 0

    @property
    def time(self) -> float:
        return self.steps * self.dt

    # --- RobotInterface ---------------------------------------------------------------------------------
    def read_state(self) -> RobotState:
        if self.stop_on_fall:
            why = self.fall_reason()
            if why:
                raise RobotStopped(f"the simulated robot fell at t = {self.time:.2f} s ({why})")
        sim = self.sim
        rpy = torch.nan_to_num(sim.rpy[0]).numpy()
        force = sim.foot_force[0].norm(dim=-1).numpy() if self.cfg.contact_sensors else None
        return RobotState(
            time=self.time,
            roll_pitch=rpy[:2].copy(),
            joint_q=torch.nan_to_num(sim.joint_q[0]).numpy().copy(),
            joint_qd=torch.nan_to_num(sim.joint_qd[0]).numpy().copy(),
            joint_torque=sim.joint_torque[0].numpy().copy(),
            foot_force=force,
            imu_gyro=torch.nan_to_num(sim.base_ang_vel_b[0]).numpy().copy(),
        )

    def send_joint_targets(self, joint_q: np.ndarray) -> None:
        q = np.asarray(joint_q, np.float32).reshape(-1)
        if q.shape != (self.sim.num_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint targets {q.tolist()}; expected {self.sim.num_joints} finite values [rad]")
        self._queue.append(np.clip(q, self._lo, self._hi))
        self.sim.step(torch.from_numpy(self._queue[0])[None])
        self.steps += 1
        self._render_if_due()

    def latest_frame(self) -> Frame | None:
        return self._frame

    # --- the rest -----------------------------------------------------------------------------------------
    def _render_if_due(self) -> None:
        if self.sim.camera is None:
            return
        clock = int(self.time * self.cfg.camera_rate + 1e-9)
        if clock == self._camera_clock:
            return
        self._camera_clock = clock
        self._frame_counter += 1
        gray = self.sim.camera.render()["gray"][0].numpy()
        self._frame = Frame(image=gray, counter=self._frame_counter, time=self.time)

    def fall_reason(self) -> str | None:
        """Why the env's termination rules would end this episode now (None: they would not)."""
        t, sim = self.cfg.terminations, self.sim
        roll, pitch = (float(v) for v in torch.nan_to_num(sim.rpy[0, :2], nan=10.0))
        base = sim.base_pos[0]
        ground = float(sim.height(torch.zeros(1, 1, dtype=torch.long), base[None, None, :2])[0, 0])
        height = float(base[2]) - ground
        if not np.isfinite(height) or bool(sim.exploded()[0]):
            return "the simulation exploded"
        if abs(roll) > t.max_roll:
            return f"|roll| {abs(roll):.2f} > {t.max_roll} rad"
        max_pitch = t.max_pitch_stairs if self._on_stairs else t.max_pitch_flat
        min_height = t.min_height_stairs if self._on_stairs else t.min_height_flat
        if abs(pitch) > max_pitch:
            return f"|pitch| {abs(pitch):.2f} > {max_pitch} rad"
        if height < min_height:
            return f"trunk {height:.3f} m above the ground < {min_height} m"
        if t.body_contact and self.cfg.contact_sensors and bool(sim.body_contact[0]):
            return "a link other than a foot touches the ground"
        return None

    def base_position(self) -> np.ndarray:
        """[m] trunk position in the world (for tests and reports: a real robot does not know it)."""
        return self.sim.base_pos[0].numpy().copy()
