"""No NaN or inf leaves the env: non-finite values of the step's outputs are zeroed and their worlds are
flagged as exploded (``log/exploded``, terminated with the ``exploded`` cause), so TorchRL resets them.

The simulator's own test (:meth:`~torchloco.sim.simulator.Simulator.exploded`: non-finite or too fast
state) catches almost every blow-up before the observations are computed; this is the net under it for
states that are finite but absurd (a joint angle of 1e30 gives an infinite reward). In place and
without a host synchronisation, so the step pass stays one CUDA graph.
"""

from __future__ import annotations

import math

import torch

from torchloco import keys

EXPLODED_BIT = 1 << keys.TERMINATION_CAUSES.index("exploded")


def _all_finite_on_cpu(tensors: list[torch.Tensor]) -> bool:
    """True when every value is finite, for CPU tensors: one sum per tensor, read at no synchronisation cost.
    A sum can overflow where no value is infinite; that only sends the call down the exact path."""
    return all(t.device.type == "cpu" for t in tensors) and math.isfinite(sum(float(t.sum()) for t in tensors))


def zero_non_finite(out: dict, num_envs: int) -> torch.Tensor:
    """Zero every NaN / inf of the float tensors in ``out`` in place; returns the worlds that had one, ``[N]`` bool."""
    device = next(iter(out.values())).device
    if _all_finite_on_cpu([v for v in out.values() if v.is_floating_point()]):
        return torch.zeros(num_envs, dtype=torch.bool, device=device)  # the common case, in a third of the ops
    bad = torch.zeros(num_envs, dtype=torch.bool, device=device)
    for value in out.values():
        if value.is_floating_point():
            bad |= ~torch.isfinite(value).reshape(num_envs, -1).all(-1)
            torch.nan_to_num_(value, nan=0.0, posinf=0.0, neginf=0.0)
    return bad


def contain_non_finite(out: dict, num_envs: int, episode_return: torch.Tensor) -> torch.Tensor:
    """A step's outputs: zero non-finite values; their worlds are exploded, terminated and get no reward.
    ``episode_return`` (``[N, 1]``, the env's running sum) is cleaned too. Returns the flagged worlds."""
    floats = [v for v in out.values() if v.is_floating_point()]
    if _all_finite_on_cpu([*floats, episode_return]):
        return torch.zeros(num_envs, dtype=torch.bool, device=episode_return.device)
    bad = zero_non_finite(out, num_envs)
    torch.nan_to_num_(episode_return, nan=0.0, posinf=0.0, neginf=0.0)
    col = bad[:, None]
    out[keys.REWARD].masked_fill_(col, 0.0)
    out[keys.EXPLODED].logical_or_(col)
    out[keys.TERMINATED].logical_or_(col)
    out[keys.DONE].logical_or_(col)
    out[keys.TRUNCATED].logical_and_(~col)
    out[keys.TERMINATION_CAUSE].bitwise_or_(col.long() * EXPLODED_BIT)
    return bad
