"""What the collect stage keeps of an episode while it runs: per-robot step rows and camera frames
(:mod:`torchloco.trainers.collect`), handed out as one rollout log per robot-episode."""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDict

from torchloco import keys

STEP_KEYS = (
    keys.ROLL_PITCH,
    keys.COMMAND,
    keys.LATENT_Z,
    keys.LATENT_GAMMA_NOW,
    keys.ODOMETRY,
    keys.BASE_LIN_VEL,
    keys.PROPRIO,
)
"""Columns copied from the TensorDict the policy acted on (float32)."""
PRIV_KEYS = {
    keys.PRIV_LOG_TERRAIN_NOW: keys.TERRAIN_NOW,
    keys.PRIV_LOG_TERRAIN_AHEAD: keys.TERRAIN_AHEAD,
    keys.PRIV_LOG_TERRAIN_HEIGHT: keys.TERRAIN_HEIGHT,
    keys.PRIV_LOG_BASE_POS: keys.BASE_POS,
}
"""Analysis column -> the env key it copies (``collect.log_privileged``)."""


def key_name(key: Any) -> str:
    """A TensorDict key as the log column name it becomes (``("a", "b")`` -> ``"a/b"``)."""
    return key if isinstance(key, str) else "/".join(key)


class EpisodeRecorder:
    """Per-robot buffers of the current episode's step rows and frames; a finished episode comes out as a
    :class:`~torchloco.data.RolloutLog`.

    Buffers are ``[M, episode_length, ...]`` (frames ``[M, F, H, W]``) written one step for all robots at
    once, so recording costs a few tensor writes per step whatever ``M`` is.
    """

    def __init__(self, m: int, max_steps: int, dt: float, camera_rate: float, step_keys: dict[Any, Any]) -> None:
        self.m, self.max_steps, self.dt = m, int(max_steps), float(dt)
        self.max_frames = int(math.ceil(max_steps * dt * camera_rate)) + 2
        self.step_keys = step_keys  # log column -> key in the TensorDict
        self.rows = torch.arange(m)
        self.t = torch.zeros(m, dtype=torch.long)  # steps recorded in the current episode
        self.f = torch.zeros(m, dtype=torch.long)  # frames recorded in the current episode
        self.cols: dict[Any, torch.Tensor] | None = None
        self.frames: torch.Tensor | None = None

    def _allocate(self, td: TensorDict, gray: torch.Tensor) -> None:
        m, t = self.m, self.max_steps
        self.cols = {
            k: torch.zeros(m, t, *td.get(src).shape[1:], dtype=torch.float32) for k, src in self.step_keys.items()
        }
        self.cols[keys.EPISODE_ID] = torch.zeros(m, t, dtype=torch.int64)
        self.cols[keys.CAMERA_COUNTER] = torch.zeros(m, t, dtype=torch.int64)
        self.frames = torch.zeros(m, self.max_frames, *gray.shape[1:], dtype=torch.uint8)
        self.frame_step = torch.zeros(m, self.max_frames, dtype=torch.long)
        self.kind = torch.zeros(m, dtype=torch.long)

    def record(self, td: TensorDict) -> None:
        """One control step of every robot: ``td`` (``[M]``, on the CPU) is the observation the policy acted on."""
        gray = td.get(keys.CAMERA_GRAY)
        if self.cols is None:
            self._allocate(td, gray)
        rows, t = self.rows, self.t
        if bool((t >= self.max_steps).any()):
            raise RuntimeError(
                f"an episode ran past {self.max_steps} steps without a done: the env must truncate at "
                "env.episode_length"
            )
        for k, src in self.step_keys.items():
            self.cols[k][rows, t] = td.get(src).float()
        self.cols[keys.EPISODE_ID][rows, t] = td.get(keys.EPISODE_ID).reshape(self.m)
        new = td.get(keys.CAMERA_IS_NEW).reshape(self.m) & (self.f < self.max_frames)
        if bool(new.any()):
            ids = new.nonzero().flatten()
            self.frames[ids, self.f[ids]] = gray[ids]
            self.frame_step[ids, self.f[ids]] = t[ids]
            self.f[ids] += 1
        self.cols[keys.CAMERA_COUNTER][rows, t] = self.f - 1  # -1 before the episode's first frame
        kind = td.get((keys.LOG, "terrain_kind"), None)
        if kind is not None:
            self.kind.copy_(kind.reshape(self.m))
        self.t += 1

    def take(self, r: int):
        """Robot ``r``'s episode so far as ``(steps, frames)`` TensorDicts (None if it has no frame); restarts it."""
        n, nf = int(self.t[r]), int(self.f[r])
        self.t[r] = 0
        self.f[r] = 0
        if n == 0 or nf == 0 or self.cols is None:
            return None
        run_time = torch.arange(n, dtype=torch.float64) * self.dt  # [s] from the episode's start, exact
        steps = TensorDict({k: v[r, :n].clone() for k, v in self.cols.items()}, batch_size=[n])
        steps.set(keys.RUN_TIME, run_time)
        frames = TensorDict(
            {
                keys.RUN_TIME: run_time[self.frame_step[r, :nf]],
                keys.CAMERA_COUNTER: torch.arange(nf, dtype=torch.int64),
                keys.CAMERA_GRAY: self.frames[r, :nf].clone(),
            },
            batch_size=[nf],
        )
        return steps, frames
