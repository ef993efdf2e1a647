"""Synthetic rollout logs for tests and docs -- SYNTHETIC TEST DATA, not robot data.

A robot walks along x over flat ground with box obstacles. Its "camera" sees the terrain ahead as
horizontal bands: image row ``r`` shows the terrain height at distance ``d_r`` ahead (bottom row
0 m, top row ``view_m``), brighter where it is higher, plus noise. The proprioceptive estimate
``gamma_t`` is the height under the robot (scaled by 10, plus noise), so the CMS label -- ``gamma_t``
once the robot has walked the lookahead distance -- is readable from the rows of the current frame:
a vision module can learn it, a blind one cannot. ``z`` is an affine function of the commanded
speed (plus noise), learnable from the command history. Speeds vary by episode and some episodes
stop for a while (stop-and-go).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data.log import RolloutLog, validate_log


def _terrain(rng: np.random.Generator, length_m: float):
    """Box obstacles ``[(x0, x1, h)]`` [m] along ``[0, length_m]``."""
    boxes, x = [], rng.uniform(0.3, 1.0)
    while x < length_m:
        w = rng.uniform(0.3, 0.6)
        boxes.append((x, x + w, rng.uniform(0.05, 0.20)))
        x += w + rng.uniform(0.4, 1.2)
    return boxes


def _height(boxes, x: np.ndarray) -> np.ndarray:
    h = np.zeros_like(x)
    for x0, x1, hb in boxes:
        h = np.where((x >= x0) & (x < x1), hb, h)
    return h


def make_synthetic_log(
    name: str = "synthetic_0",
    seed: int = 0,
    n_episodes: int = 2,
    episode_s: float = 10.0,
    control_hz: float = 100.0,
    camera_hz: float = 15.0,
    height: int = 48,
    width: int = 64,
    view_m: float = 0.5,
    stop_prob: float = 0.3,
    with_velocity: bool = True,
    noise: float = 0.02,
) -> RolloutLog:
    """One synthetic run of ``n_episodes`` episodes of ``episode_s`` seconds [s] each.

    Args:
        control_hz, camera_hz: rates of the step and frame streams [Hz].
        height, width: frame size [px].
        view_m: distance shown by the top image row [m].
        stop_prob: probability that an episode stands still for 1-2 s midway.
        with_velocity: log ``BASE_LIN_VEL`` and ``ODOMETRY`` (the authors' format has neither).
        noise: std of the noise on ``gamma_t``, ``z`` and the IMU.
    """
    rng = np.random.default_rng(seed)
    n = int(round(episode_s * control_hz))
    dt = 1.0 / control_hz
    rows_d = view_m * (height - 1 - np.arange(height)) / max(height - 1, 1)  # [m] ahead per image row
    steps, frames = [], []
    counter, t0 = -1, 0.0
    fixed = np.random.default_rng(12345)  # the same z(command) relation in every run
    a = fixed.normal(0, 1, 8)
    b = fixed.normal(0, 0.5, 8)
    for ep in range(n_episodes):
        vx = rng.uniform(0.3, 0.6)
        v = np.full(n, vx) * (1 + rng.normal(0, 0.05, n))
        if rng.random() < stop_prob:
            s0 = rng.integers(n // 4, n // 2)
            v[s0 : s0 + int(rng.uniform(1.0, 2.0) * control_hz)] = 0.0
        x = np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])
        boxes = _terrain(rng, x[-1] + view_m + 1.0)
        h = _height(boxes, x)
        t = t0 + np.arange(n) * dt
        cmd = np.zeros((n, 4), np.float32)
        cmd[:, 0] = vx
        cam_tick = np.floor((t - t0) * camera_hz + 1e-9).astype(np.int64)
        new = np.ones(n, bool)
        new[1:] = cam_tick[1:] != cam_tick[:-1]
        cnt = np.empty(n, np.int64)
        for i in range(n):
            if new[i]:
                counter += 1
                img = 30.0 + 1100.0 * _height(boxes, x[i] + rows_d)[:, None] + rng.normal(0, 6.0, (height, width))
                frames.append((t[i], counter, np.clip(img, 0, 255).astype(np.uint8)))
            cnt[i] = counter
        td = {
            K.RUN_TIME: torch.from_numpy(t),
            K.EPISODE_ID: torch.full((n,), ep, dtype=torch.int64),
            K.CAMERA_COUNTER: torch.from_numpy(cnt),
            K.ROLL_PITCH: torch.from_numpy(rng.normal(0, noise, (n, 2)).astype(np.float32)),
            K.COMMAND: torch.from_numpy(cmd),
            K.LATENT_Z: torch.from_numpy((a * vx + b + rng.normal(0, noise, (n, 8))).astype(np.float32)),
            K.LATENT_GAMMA_NOW: torch.from_numpy((10.0 * h + rng.normal(0, noise, n))[:, None].astype(np.float32)),
            K.LATENT_GAMMA_AHEAD: torch.zeros(n, 1),
        }
        if with_velocity:
            vel = np.zeros((n, 3), np.float32)
            vel[:, 0] = v
            td[K.BASE_LIN_VEL] = torch.from_numpy(vel)
            td[K.ODOMETRY] = torch.from_numpy(x[:, None].astype(np.float32))
        steps.append(TensorDict(td, batch_size=[n]))
        t0 = t[-1] + dt
    ft, fc, fp = zip(*frames)
    frames_td = TensorDict(
        {
            K.RUN_TIME: torch.tensor(ft, dtype=torch.float64),
            K.CAMERA_COUNTER: torch.tensor(fc, dtype=torch.int64),
            K.CAMERA_GRAY: torch.from_numpy(np.stack(fp)),
        },
        batch_size=[len(ft)],
    )
    meta = {"synthetic": True, "control_hz": control_hz, "camera_hz": camera_hz, "seed": seed}
    return validate_log(RolloutLog(torch.cat(steps), frames_td, name=name, frame_kind="gray", meta=meta))
