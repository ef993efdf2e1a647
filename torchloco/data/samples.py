"""Turning one rollout log into CMS training samples.

One sample per camera frame ``f`` received at step ``i``:

* ``FRAMES``: uint8 ``[3, H, W]``, frames ``f``, ``f - k``, ``f - 2k`` (current first; ``k`` is
  ``frame_spacing``, 4 at 15 fps as released), fitted to the configured resolution;
* ``IMU_HISTORY``: float32 ``[history, 6]``, ``[roll, pitch, command (4)]`` of steps
  ``i - history + 1 .. i`` (oldest first);
* ``CMS_LABEL``: float32 ``[D]``, the targets in :data:`TARGETS` order: ``z`` (8) and ``gamma_t`` (1)
  at step ``i`` (smoothed, unshifted), ``gamma_ahead`` (1) = the proprioceptive ``gamma_t`` at the
  shifted step ``j(i)`` of :func:`torchloco.data.labels.label_indices`;
* ``CMS_RUN`` (int64), ``CMS_TIME`` [s] and ``EPISODE_ID``.

A frame is dropped when its stacked frames, its history or its label would reach outside its episode,
or when no step row carries its counter; the counts are returned.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.data.frames import fit_frames
from torchloco.data.labels import LabelConfig, episode_segments, label_indices
from torchloco.data.log import RolloutLog, validate_log
from torchloco.data.savgol import savgol_filter

TARGETS: dict[str, int] = {"z": 8, "gamma_t": 1, "gamma_ahead": 1}
"""Predictable latent parts, in their canonical order, with their widths."""
IMU_WIDTH = 6  # roll, pitch, command (4)


def target_names(targets) -> list[str]:
    """Per-column names of a target list, e.g. ``["z_0", ..., "z_7", "gamma_ahead"]``."""
    out = []
    for t in targets:
        if t not in TARGETS:
            raise ValueError(f"unknown CMS target {t!r}, expected a subset of {list(TARGETS)}")
        out += [t] if TARGETS[t] == 1 else [f"{t}_{i}" for i in range(TARGETS[t])]
    return out


@dataclass
class SampleConfig:
    """How samples are cut from a log.

    Attributes:
        height, width: vision input resolution [px] (240 x 320 as released).
        frame_spacing: frames between the stacked frames (4: current, -4, -8).
        history: IMU/command history length [steps] (50).
        targets: subset of :data:`TARGETS`, kept in canonical order.
        smooth_window, smooth_order: Savitzky-Golay on the unshifted columns (41, 3; window <= 1 off).
        smooth_shifted: smooth the gamma column before shifting it too (released: no).
        labels: the shift rule.
    """

    height: int = 240
    width: int = 320
    frame_spacing: int = 4
    history: int = 50
    targets: tuple = ("z", "gamma_t", "gamma_ahead")
    smooth_window: int = 41
    smooth_order: int = 3
    smooth_shifted: bool = False
    labels: LabelConfig = field(default_factory=LabelConfig)

    def __post_init__(self):
        if isinstance(self.labels, dict):
            self.labels = LabelConfig(**self.labels)
        targets = tuple(self.targets)
        target_names(targets)  # validates
        if not targets:
            raise ValueError("targets must name at least one of " + str(list(TARGETS)))
        self.targets = tuple(t for t in TARGETS if t in targets)
        for name in ("height", "width", "frame_spacing", "history"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def label_dim(self) -> int:
        return sum(TARGETS[t] for t in self.targets)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["targets"] = list(self.targets)
        return d


def _smooth(x: np.ndarray, segs, window: int, order: int) -> np.ndarray:
    if window <= 1:
        return x
    out = x.copy()
    for a, b in segs:
        out[a:b] = savgol_filter(x[a:b], window, order)
    return out


def make_samples(log: RolloutLog, cfg: SampleConfig, run_index: int = 0) -> tuple[TensorDict, dict]:
    """All valid samples of ``log`` (a TensorDict ``[N]``) and a report of what was dropped and why."""
    validate_log(log)
    steps = log.steps
    n_steps = len(log)
    episode = steps.get(K.EPISODE_ID)
    segs = episode_segments(episode)
    seg_start = np.empty(n_steps, dtype=np.int64)
    for a, b in segs:
        seg_start[a:b] = a
    seg_id = np.empty(n_steps, dtype=np.int64)
    for s_i, (a, b) in enumerate(segs):
        seg_id[a:b] = s_i

    # frame -> the step at which it arrived (first row carrying its counter)
    c_step = steps.get(K.CAMERA_COUNTER).numpy()
    c_frame = log.frames.get(K.CAMERA_COUNTER).numpy()
    pos = np.searchsorted(c_step, c_frame, side="left")
    found = (pos < n_steps) & (c_step[np.minimum(pos, n_steps - 1)] == c_frame)
    step_of = np.where(found, pos, -1)
    n_frames = c_frame.size
    f = np.arange(n_frames)
    k = cfg.frame_spacing
    ok = found.copy()
    why = {"frames": int(n_frames), "no_step_row": int((~found).sum())}
    # stacked frames: f - k, f - 2k exist, arrived, same episode segment
    stack = np.stack([f, f - k, f - 2 * k], 1)  # [F, 3]
    in_range = stack[:, 2] >= 0
    sc = np.clip(stack, 0, None)
    seg_of_frame = np.where(found, seg_id[np.clip(step_of, 0, None)], -1)
    same = in_range & (seg_of_frame[sc] == seg_of_frame[:, None]).all(1) & found[sc].all(1)
    why["stack_outside_episode"] = int((ok & ~same).sum())
    ok &= same
    # history inside the episode
    i = np.clip(step_of, 0, None)
    hist_ok = (i - cfg.history + 1) >= seg_start[i]
    why["history_outside_episode"] = int((ok & ~hist_ok).sum())
    ok &= hist_ok
    # label
    j, label_info = label_indices(log, cfg.labels)
    j = j.numpy()
    lab_ok = j[i] >= 0
    why["no_label"] = int((ok & ~lab_ok).sum())
    ok &= lab_ok
    sel = np.nonzero(ok)[0]
    i_sel = i[sel]

    pix = fit_frames(log.frames.get(log.frame_key), cfg.height, cfg.width)
    frames = pix[torch.from_numpy(stack[sel])]  # [N, 3, H, W]
    hidx = i_sel[:, None] + np.arange(-cfg.history + 1, 1)[None]  # [N, history]
    imu = torch.cat([steps.get(K.ROLL_PITCH), steps.get(K.COMMAND)], -1)[torch.from_numpy(hidx)]

    cols = []
    gamma = steps.get(K.LATENT_GAMMA_NOW).numpy().astype(np.float64)
    for t in cfg.targets:
        if t == "z":
            cols.append(
                _smooth(steps.get(K.LATENT_Z).numpy().astype(np.float64), segs, cfg.smooth_window, cfg.smooth_order)[
                    i_sel
                ]
            )
        elif t == "gamma_t":
            cols.append(_smooth(gamma, segs, cfg.smooth_window, cfg.smooth_order)[i_sel])
        elif t == "gamma_ahead":
            src = _smooth(gamma, segs, cfg.smooth_window, cfg.smooth_order) if cfg.smooth_shifted else gamma
            cols.append(src[j[i_sel]])
    label = torch.from_numpy(np.concatenate(cols, -1).astype(np.float32)) if len(sel) else torch.zeros(0, cfg.label_dim)
    out = TensorDict(
        {
            K.FRAMES: frames,
            K.IMU_HISTORY: imu.to(torch.float32).reshape(len(sel), cfg.history, IMU_WIDTH),
            K.CMS_LABEL: label,
            K.CMS_RUN: torch.full((len(sel),), int(run_index), dtype=torch.int64),
            K.CMS_TIME: steps.get(K.RUN_TIME)[torch.from_numpy(i_sel)].to(torch.float64),
            K.EPISODE_ID: episode[torch.from_numpy(i_sel)],
        },
        batch_size=[len(sel)],
    )
    info = {"run": log.name, "samples": int(len(sel)), "dropped": why, "labels": label_info}
    return out, info
