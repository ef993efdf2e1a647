"""Observation groups as pure functions of simulator quantities (all ``[N, ...]`` tensors)."""

from __future__ import annotations

import torch

PROPRIO_DIM = 42
EXTRINSICS_DIM = 23
FRONT, REAR = slice(0, 2), slice(2, 4)  # FR, FL / RR, RL (slices: no index tensor to copy to the GPU)


def proprioception(
    rp: torch.Tensor, q_rel: torch.Tensor, qd: torch.Tensor, prev_action: torch.Tensor, command: torch.Tensor
) -> torch.Tensor:
    """``[roll, pitch, q - q0, qd, a_{t-1}, command]``: the released 42-value layout."""
    return torch.cat([rp, q_rel, qd, prev_action, command], dim=-1)


def extrinsics(
    contact: torch.Tensor,
    payload: torch.Tensor,
    com_xy: torch.Tensor,
    motor_strength: torch.Tensor,
    friction: torch.Tensor,
    filtered_vel: torch.Tensor,
) -> torch.Tensor:
    """``e_t``: contacts (4), payload and COM x/y (3), motor strength (12), friction (1), filtered vx, vy, wz (3)."""
    return torch.cat([contact.float(), payload[:, None], com_xy, motor_strength, friction[:, None], filtered_vel], -1)


def dead_band(x: torch.Tensor, width: float) -> torch.Tensor:
    """Zero the differences smaller than ``width`` (the released code's 8 cm)."""
    return torch.where(x.abs() < width, torch.zeros_like(x), x)


def terrain_now(foot_ground: torch.Tensor, width: float) -> torch.Tensor:
    """``h_t``: terrain height under each rear foot minus under the front foot on the same side, ``[N, 2]`` (right, left)."""
    return dead_band(foot_ground[:, REAR] - foot_ground[:, FRONT], width)


def lookahead_points(foot_xy: torch.Tensor, yaw: torch.Tensor, distance: float, back: float = 0.05) -> torch.Tensor:
    """Points ``distance`` ahead of each front foot and ``back`` behind that, ``[N, 2 (feet), 2 (ahead, behind), 2 (xy)]``."""
    heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)[:, None, :]
    front = foot_xy[:, FRONT, :]
    # Python-float offsets: no host-to-device copy, so the function can be captured in a CUDA graph.
    return torch.stack([front + distance * heading, front + (distance - back) * heading], dim=2)


def terrain_ahead(heights: torch.Tensor, width: float) -> torch.Tensor:
    """``h_{t+dt}`` from heights at :func:`lookahead_points` ``[N, 2, 2]``: ahead minus behind, per front foot."""
    return dead_band(heights[..., 0] - heights[..., 1], width)
