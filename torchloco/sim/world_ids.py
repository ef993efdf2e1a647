"""World ids and index selections, shared by the simulator's parts."""

from __future__ import annotations

import torch


def as_ids(ids, n: int) -> torch.Tensor:
    """World ids from an index tensor/list or a boolean mask, validated."""
    t = torch.as_tensor(ids)
    if t.dtype == torch.bool:
        if t.shape != (n,):
            raise ValueError(f"world mask has shape {tuple(t.shape)}; expected ({n},)")
        t = t.nonzero().flatten()
    t = t.to(torch.long).flatten().cpu()
    if t.numel() and (t.min() < 0 or t.max() >= n):
        raise ValueError(f"world ids {t.tolist()[:8]}... out of range; expected 0 <= id < {n}")
    return t


def slice_or_index(idx: list[int], device: torch.device | str = "cpu"):
    """A slice when the indices are evenly spaced and ordered (a view), else an index tensor on ``device``."""
    idx = list(idx)
    step = idx[1] - idx[0] if len(idx) > 1 else 1
    if step > 0 and idx == list(range(idx[0], idx[0] + step * len(idx), step)):
        return slice(idx[0], idx[0] + step * (len(idx) - 1) + 1, step)
    return torch.tensor(idx, device=device)
