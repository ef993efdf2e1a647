"""Velocity commands: sampling (pure) and the resampling schedule."""

from __future__ import annotations

import torch

from torchloco.envs.config import CommandConfig


def _u(lo_hi, n, g, device):
    lo, hi = lo_hi
    return (lo + (hi - lo) * torch.rand(n, generator=g)).to(device)


def sample_commands(cfg: CommandConfig, on_stairs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Commands ``[M, 4]`` = (vx [m/s], vy = 0, wz [rad/s], 0) for worlds flagged ``on_stairs`` or not."""
    n, device = on_stairs.shape[0], on_stairs.device
    slow = (torch.rand(n, generator=generator) < cfg.slow_prob).to(device) & ~on_stairs
    vx = torch.where(on_stairs, _u(cfg.stairs_vx, n, generator, device), _u(cfg.vx, n, generator, device))
    wz = torch.where(on_stairs, _u(cfg.stairs_wz, n, generator, device), _u(cfg.wz, n, generator, device))
    vx = torch.where(slow, _u(cfg.slow_vx, n, generator, device), vx)
    wz = torch.where(slow, torch.zeros_like(wz), wz)
    cmd = torch.zeros(n, 4, device=device)
    cmd[:, 0], cmd[:, 2] = vx, wz
    return cmd


def next_resample(cfg: CommandConfig, n: int, generator: torch.Generator, device) -> torch.Tensor:
    """Steps until each world's next command, ``resample_every + U{0..jitter}``."""
    jitter = torch.randint(0, cfg.resample_jitter + 1, (n,), generator=generator)
    return (cfg.resample_every + jitter).to(device)
