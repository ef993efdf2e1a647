"""Masked in-place updates of the per-world buffers that a GPU step writes without a host sync."""

from __future__ import annotations

import torch


def where_into(target: torch.Tensor, cond: torch.Tensor, value: torch.Tensor | float | int) -> torch.Tensor:
    """``target[cond] = value`` (``cond`` and ``value`` broadcast to ``target``) in one kernel and in place.

    ``target.copy_(torch.where(cond, value, target))`` does the same in two launches, a ``where`` and a device
    copy; the reset of done robots runs a dozen of these on every GPU step (docs/benchmarks.md measures what
    the saved launches give). The result writes ``target`` as it reads it, element for element, which torch allows.
    """
    return torch.where(cond, value, target, out=target)
