"""One control tick's arithmetic: proprioception, its history, ``g_0``, the policy, joint targets.

The same formulas as the training env (``torchloco.envs.observations.proprioception`` and
``envs.history.ProprioHistory``), in numpy for a batch of one robot:

* ``proprio = [roll, pitch, q - q_default, qd, a_{t-1}, command]`` (42 values);
* the history holds the last ``L`` of them, oldest first; the first observation fills all ``L``
  rows (a zero row would be an unphysical jump in the normalised inputs ``g_0`` was trained on);
* ``action`` is clipped to ``action_clip``; ``joint targets = q_default + action_scale * action``.

The robot applies the targets; the training env's ``action_delay`` stands for the real robot's
latency and is not added here (the simulator backend adds it, as the env did).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torchloco.deploy.interface import NUM_JOINTS, RobotState
from torchloco.deploy.networks import GAMMA_AHEAD, GAMMA_NOW, HISTORY, PROPRIO, Z, DeployedSystem

PROPRIO_DIM = 42
A1_DEFAULT_JOINT_Q = (0.0, 0.8, -1.5) * 4
"""[rad] hip, thigh, calf per leg: ``torchloco.robots.a1.DEFAULT_JOINT_Q`` (the pose actions are offsets from)."""


@dataclass
class TickResult:
    """What one tick computed (the runtime records it)."""

    joint_targets: np.ndarray
    action: np.ndarray
    proprio: np.ndarray
    z: np.ndarray
    """``g_0``'s ``z`` (NaN when the policy holds ``g_0`` inside and it is not visible)."""
    gamma_now: np.ndarray
    gamma_ahead: np.ndarray | None


class Controller:
    """Turns a :class:`RobotState` (+ command, + the vision latent) into joint targets."""

    def __init__(self, system: DeployedSystem, default_joint_q=A1_DEFAULT_JOINT_Q) -> None:
        self.system = system
        self.q0 = np.asarray(default_joint_q, np.float32)
        if self.q0.shape != (NUM_JOINTS,):
            raise ValueError(f"default_joint_q has shape {self.q0.shape}; expected ({NUM_JOINTS},)")
        act = system.actuation
        self.scale = np.asarray(act["action_scale"], np.float32)
        self.clip = float(act["action_clip"])
        self.history = np.zeros((max(system.history, 1), PROPRIO_DIM), np.float32)
        self.prev_action = np.zeros(NUM_JOINTS, np.float32)
        self._fresh = True
        self._obs = np.zeros((1, system.obs_dim), np.float32)
        nan = np.full(system.z_dim, np.nan, np.float32)
        self._no_latent = (nan, np.full(system.gamma_dim, np.nan, np.float32))

    def warmup(self, calls: int = 30) -> None:
        """Run the networks on zeros, leaving the state alone: TorchScript optimises its graph over
        the first calls (tens of ms each), which must not land on the first real ticks."""
        s = self.system
        for _ in range(calls):
            if s.adaptation is not None:
                s.adaptation(np.zeros_like(self.history)[None])
            s.policy(np.zeros_like(self._obs))

    def reset(self) -> None:
        """Start again: the next observation refills the history, the previous action is zero."""
        self.prev_action[:] = 0.0
        self._fresh = True

    def proprio(self, state: RobotState, command: np.ndarray) -> np.ndarray:
        last = self.prev_action if state.last_action is None else np.asarray(state.last_action, np.float32)
        return np.concatenate(
            [
                np.asarray(state.roll_pitch, np.float32),
                np.asarray(state.joint_q, np.float32) - self.q0,
                np.asarray(state.joint_qd, np.float32),
                last,
                np.asarray(command, np.float32),
            ]
        )

    def _push(self, proprio: np.ndarray) -> None:
        if self._fresh:
            self.history[:] = proprio
            self._fresh = False
        else:
            self.history[:-1] = self.history[1:]
            self.history[-1] = proprio

    def step(self, state: RobotState, command: np.ndarray, gamma_ahead: np.ndarray | None = None) -> TickResult:
        s = self.system
        proprio = self.proprio(state, command)
        self._push(proprio)
        z, gamma = self._no_latent
        if s.adaptation is not None:
            latent = s.adaptation(self.history[None])[0]
            z, gamma = latent[: s.z_dim], latent[s.z_dim : s.z_dim + s.gamma_dim]
        values = {PROPRIO: proprio, HISTORY: self.history, Z: z, GAMMA_NOW: gamma, GAMMA_AHEAD: gamma_ahead}
        for key, start, stop, _ in s.inputs:
            self._obs[0, start:stop] = np.reshape(values[key], -1)
        action = np.clip(np.nan_to_num(s.policy(self._obs)[0]), -self.clip, self.clip).astype(np.float32)
        self.prev_action = action
        return TickResult(self.q0 + self.scale * action, action, proprio, z, gamma, gamma_ahead)
