"""Freezing submodules and driving the observation normalisers."""

from __future__ import annotations

from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn

from torchloco.modules.normalizer import RunningNorm


def _set_frozen(module: nn.Module, frozen: bool) -> nn.Module:
    for p in module.parameters():
        p.requires_grad_(not frozen)
    module.train(not frozen)
    for m in module.modules():
        if isinstance(m, RunningNorm):
            m.frozen = frozen
    return module


def freeze(module: nn.Module) -> nn.Module:
    """Freeze ``module`` in place: ``requires_grad=False`` on its parameters, eval mode, and its
    normalisers marked ``frozen`` (so a later ``.train()`` on a parent does not update them).
    Returns ``module``."""
    return _set_frozen(module, True)


def unfreeze(module: nn.Module) -> nn.Module:
    """Undo :func:`freeze`: trainable parameters, training mode, updating normalisers."""
    return _set_frozen(module, False)


def is_frozen(module: nn.Module) -> bool:
    """True if no parameter of ``module`` requires a gradient."""
    return not any(p.requires_grad for p in module.parameters())


def normalizers(module: nn.Module) -> Iterator[RunningNorm]:
    """Every distinct :class:`RunningNorm` inside ``module``."""
    seen: set[int] = set()
    for m in module.modules():
        if isinstance(m, RunningNorm) and id(m) not in seen:
            seen.add(id(m))
            yield m


@torch.no_grad()
def update_normalizers(module: nn.Module, td: TensorDictBase) -> int:
    """Update every normaliser inside ``module`` from the observations in ``td``.

    Each TensorDictModule whose inner network has ``update_stats`` (``NormalizedMLP``,
    ``ActorNet``) is fed the in_keys it normalises (raw observations) from ``td``; a network shared
    by several TensorDictModules (``delta`` on ``h_t`` and ``h_ahead``) is fed by each. Frozen or
    eval-mode normalisers do not change. Returns the number of normalisers updated.
    """
    count = 0
    seen: set[tuple[int, tuple]] = set()
    for m in module.modules():
        if not (isinstance(m, TensorDictModule) and hasattr(m.module, "update_stats")):
            continue
        sig = (id(m.module), tuple(m.in_keys))
        if sig in seen:
            continue
        seen.add(sig)
        idx = set(m.module.normalized_indices)
        xs = []
        for i, k in enumerate(m.in_keys):
            if i not in idx:
                xs.append(None)
                continue
            x = td.get(k, None)
            if x is None:
                raise KeyError(
                    f"update_normalizers: {k!r} (normalised input of {type(m.module).__name__}) is not in the data"
                )
            xs.append(x)
        count += int(bool(m.module.update_stats(*xs)))
    return count
