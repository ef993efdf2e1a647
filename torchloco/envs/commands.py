"""Velocity commands: sampling (pure) and the resampling schedule."""

from __future__ import annotations

import torch

from torchloco.envs.config import CommandConfig


def _u(lo_hi, n, g):
    lo, hi = lo_hi
    return lo + (hi - lo) * torch.rand(n, generator=g)


def sample_commands(cfg: CommandConfig, on_stairs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Commands ``[M, 4]`` = (vx [m/s], vy = 0, wz [rad/s], 0) for worlds flagged ``on_stairs`` or not.

    Drawn on the CPU (``generator``) and returned on ``on_stairs.device`` in one copy.
    """
    n, device = on_stairs.shape[0], on_stairs.device
    stairs = on_stairs.cpu()
    slow = (torch.rand(n, generator=generator) < cfg.slow_prob) & ~stairs
    vx = torch.where(stairs, _u(cfg.stairs_vx, n, generator), _u(cfg.vx, n, generator))
    stairs_wz = _u(cfg.stairs_wz, n, generator)
    if cfg.stairs_heading_gain > 0:  # the env steers along the course (yaw 0 at the start)
        stairs_wz.zero_()
    wz = torch.where(stairs, stairs_wz, _u(cfg.wz, n, generator))
    vx = torch.where(slow, _u(cfg.slow_vx, n, generator), vx)
    wz = torch.where(slow, torch.zeros_like(wz), wz)
    cmd = torch.zeros(n, 4)
    cmd[:, 0], cmd[:, 2] = vx, wz
    return cmd.to(device)


def hold_heading(cfg: CommandConfig, command: torch.Tensor, yaw: torch.Tensor, on_stairs: torch.Tensor) -> None:
    """On stairs, set the yaw-rate command to steer back to the course's heading (in place, no host sync)."""
    lo, hi = cfg.stairs_wz
    hold = (-cfg.stairs_heading_gain * yaw).clamp(lo, hi)
    command[:, 2] = torch.where(on_stairs, hold, command[:, 2])


def next_resample(cfg: CommandConfig, n: int, generator: torch.Generator, device) -> torch.Tensor:
    """Steps until each world's next command, ``resample_every + U{0..jitter}``."""
    jitter = torch.randint(0, cfg.resample_jitter + 1, (n,), generator=generator)
    return (cfg.resample_every + jitter).to(device)
