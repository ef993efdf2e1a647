"""Evaluation metrics: pure functions over collected rollouts.

Input: a rollout TensorDict ``[B, T]`` (``env.rollout(T, policy, break_when_any_done=False)`` or a
collector batch) where every row starts at the beginning of an episode. Each metric looks at the
*first* episode of each row: its steps ``0 .. t_end`` where ``t_end`` is the first step whose
``("next", "done")`` is set (or ``T - 1`` if none is). Per-episode functions return ``[B]``
tensors; :func:`summarize` averages them.

Keys read: ``("next", "done")``, ``("next", "terminated")``, ``("next", keys.ODOMETRY)`` (distance),
``("next", keys.TERRAIN_HEIGHT)`` (height change, only where present),
``("next", keys.BASE_LIN_VEL)`` and ``keys.COMMAND`` (tracking), ``("next", keys.JOINT_TORQUE)``
and the joint velocities ``proprio[..., 14:26]`` (smoothness, energy).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchloco import keys

QD_SLICE = slice(14, 26)
"""Joint velocities [rad/s] inside ``keys.PROPRIO`` (see its layout)."""


def _flag(td: TensorDictBase, name: str) -> torch.Tensor:
    x = td.get((keys.NEXT, name), None)
    if x is None:
        raise KeyError(f"rollout lacks ('next', {name!r})")
    return x.reshape(*td.shape[:2], -1).any(-1)


def _check(td: TensorDictBase) -> None:
    if td.batch_dims != 2:
        raise ValueError(f"metrics expect a rollout of batch shape [B, T], got {tuple(td.shape)}")


def episode_mask(td: TensorDictBase) -> torch.Tensor:
    """bool ``[B, T]``: True on the steps of each row's first episode (up to and including its first done)."""
    _check(td)
    done = _flag(td, keys.DONE).long()
    before = done.cumsum(1) - done  # dones strictly before t
    return before == 0


def episode_length(td: TensorDictBase) -> torch.Tensor:
    """Steps of each row's first episode ``[B]`` (long)."""
    return episode_mask(td).sum(1)


def fell(td: TensorDictBase) -> torch.Tensor:
    """bool ``[B]``: the first episode ended by termination (a fall), not truncation."""
    mask = episode_mask(td)
    return (_flag(td, keys.TERMINATED) & mask).any(1)


def fall_step(td: TensorDictBase) -> torch.Tensor:
    """Step index (1-based: steps survived) at which each first episode terminated; ``-1`` if it did not ``[B]``."""
    f = fell(td)
    return torch.where(f, episode_length(td), torch.full_like(episode_length(td), -1))


def success(td: TensorDictBase, max_steps: int, fraction: float = 0.99) -> torch.Tensor:
    """bool ``[B]``: the episode lasted at least ``fraction * max_steps`` steps without falling.

    A fall after ``fraction * max_steps`` steps still counts as a success (the released evaluation:
    "an episode lasts >= 99% of 1100 steps"). ``max_steps``: the episode length [steps]; the rollout
    must be at least ``ceil(fraction * max_steps)`` long.
    """
    if max_steps <= 0:
        raise ValueError(f"success: max_steps must be positive, got {max_steps}")
    need = int(torch.tensor(fraction * max_steps).ceil().item())
    if td.shape[1] < need:
        raise ValueError(f"success: rollout has {td.shape[1]} steps, need {need} (= {fraction} * {max_steps})")
    return episode_length(td) >= need


def time_to_fall(td: TensorDictBase, max_steps: int) -> torch.Tensor:
    """Normalised time to fall ``[B]`` in [0, 1]: steps survived / ``max_steps`` for an episode that fell,
    1 for one that did not."""
    length = episode_length(td).to(torch.float32)
    return torch.where(fell(td), (length / max_steps).clamp(max=1.0), torch.ones_like(length))


def _last(td: TensorDictBase, key) -> torch.Tensor:
    """Value of ``("next", key)`` at the last step of each first episode ``[B, ...]``."""
    x = td.get(keys.NEXT).get(key)
    idx = (episode_length(td) - 1).clamp(min=0)
    return x[torch.arange(x.shape[0], device=x.device), idx]


def distance(td: TensorDictBase) -> torch.Tensor:
    """Distance travelled along the heading during the first episode [m] ``[B]`` (``ODOMETRY`` at its end)."""
    return _last(td, keys.ODOMETRY).reshape(td.shape[0], -1)[:, 0]


def height_change(td: TensorDictBase) -> torch.Tensor:
    """Terrain height under the trunk at the end of the first episode minus at its start [m] ``[B]``
    (``TERRAIN_HEIGHT``): how far up (> 0) or down (< 0) a staircase the robot got. Standing still
    at the bottom scores 0 however long the robot survives, unlike ``success``."""
    start = td.get(keys.NEXT).get(keys.TERRAIN_HEIGHT)[:, 0]
    return (_last(td, keys.TERRAIN_HEIGHT) - start).reshape(td.shape[0], -1)[:, 0]


def termination_cause(td: TensorDictBase) -> torch.Tensor:
    """Bitmask of the rules that ended each first episode (``keys.TERMINATION_CAUSES``), 0 if it did not fall ``[B]``."""
    cause = _last(td, keys.TERMINATION_CAUSE).reshape(td.shape[0], -1)[:, 0]
    return torch.where(fell(td), cause, torch.zeros_like(cause))


def cause_bits(cause: torch.Tensor) -> torch.Tensor:
    """The ``("log", "termination_cause")`` bitmask unpacked: ``[R, *cause.shape]``, row ``r`` is 1 where
    rule ``keys.TERMINATION_CAUSES[r]`` fired (several may fire on the same step)."""
    return torch.stack([(cause >> i) & 1 for i in range(len(keys.TERMINATION_CAUSES))])


def cause_names(cause: int) -> str:
    """The rules in one bitmask, joined by ``+`` (``""`` for none)."""
    return "+".join(name for name, bit in zip(keys.TERMINATION_CAUSES, cause_bits(torch.tensor(cause)).tolist()) if bit)


def cause_shares(cause: torch.Tensor) -> dict[str, float]:
    """Share of episodes ended by each termination rule (several rules may fire on the same step)."""
    return dict(zip(keys.TERMINATION_CAUSES, cause_bits(cause).flatten(1).float().mean(1).tolist()))


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    m = mask.to(x.dtype)
    return (x * m).sum(1) / m.sum(1).clamp(min=1)


def velocity_tracking_error(td: TensorDictBase, component: int = 0) -> torch.Tensor:
    """Mean ``|v - v_cmd|`` over each first episode [m/s] ``[B]``; ``component`` 0 = vx, 1 = vy.

    Compares the velocity reached after each step (``("next", BASE_LIN_VEL)``) with the command the
    step was taken under (``COMMAND``)."""
    v = td.get((keys.NEXT, keys.BASE_LIN_VEL))[..., component]
    cmd = td.get(keys.COMMAND)[..., component]
    return _masked_mean((v - cmd).abs(), episode_mask(td))


def yaw_rate_error(td: TensorDictBase) -> torch.Tensor:
    """Mean ``|wz - wz_cmd|`` over each first episode [rad/s] ``[B]`` (body-frame yaw rate after each
    step, ``("next", BASE_ANG_VEL)``, against the command's yaw rate). ``vx_error`` alone cannot tell
    a robot walking straight from one walking a circle at the commanded speed."""
    wz = td.get((keys.NEXT, keys.BASE_ANG_VEL))[..., 2]
    cmd = td.get(keys.COMMAND)[..., 2]
    return _masked_mean((wz - cmd).abs(), episode_mask(td))


def smoothness(td: TensorDictBase, joint_reduction: str = "sum") -> torch.Tensor:
    """Mean change of torque between consecutive steps [N m] ``[B]``: ``mean_t red_j |tau_t,j - tau_{t-1},j|``.

    ``joint_reduction``: ``sum`` over the 12 joints (default) or ``mean``. Steps ``t >= 1`` of the
    first episode count; lower is smoother."""
    tau = td.get((keys.NEXT, keys.JOINT_TORQUE))
    d = (tau[:, 1:] - tau[:, :-1]).abs()
    if joint_reduction == "sum":
        d = d.sum(-1)
    elif joint_reduction == "mean":
        d = d.mean(-1)
    else:
        raise ValueError(f"smoothness: joint_reduction={joint_reduction!r}; expected 'sum' or 'mean'")
    mask = episode_mask(td)[:, 1:]
    return _masked_mean(d, mask)


def energy(td: TensorDictBase, dt: float, joint_velocity_key=None) -> torch.Tensor:
    """Mechanical work of the first episode [J] ``[B]``: ``sum_t sum_j |tau_t,j * qd_t,j| * dt``.

    Args:
        dt: control period [s] (0.01 at 100 Hz).
        joint_velocity_key: where to read ``qd [.., 12]`` under ``"next"``; default ``PROPRIO[14:26]``.
    """
    if dt <= 0:
        raise ValueError(f"energy: dt must be positive, got {dt}")
    nxt = td.get(keys.NEXT)
    tau = nxt.get(keys.JOINT_TORQUE)
    qd = nxt.get(joint_velocity_key) if joint_velocity_key is not None else nxt.get(keys.PROPRIO)[..., QD_SLICE]
    power = (tau * qd).abs().sum(-1)
    m = episode_mask(td).to(power.dtype)
    return (power * m).sum(1) * dt


def summarize(td: TensorDictBase, max_steps: int, dt: float) -> dict[str, float]:
    """All metrics, averaged over the rows: ``success_rate``, ``time_to_fall``, ``distance`` [m],
    ``vx_error`` [m/s], ``smoothness`` [N m], ``energy`` [J], ``episode_length`` [steps], ``fall_rate``."""
    return {
        "episodes": int(td.shape[0]),
        "success_rate": success(td, max_steps).float().mean().item(),
        "time_to_fall": time_to_fall(td, max_steps).mean().item(),
        "distance": distance(td).float().mean().item(),
        "vx_error": velocity_tracking_error(td).float().mean().item(),
        "smoothness": smoothness(td).float().mean().item(),
        "energy": energy(td, dt).float().mean().item(),
        "episode_length": episode_length(td).float().mean().item(),
        "fall_rate": fell(td).float().mean().item(),
    }
