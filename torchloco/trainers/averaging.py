"""Weight averaging of one run's checkpoints (a "checkpoint soup"), with no further training.

Neighbouring checkpoints of a stairs run, 8 M frames apart, swing by up to 30 points in flat and
16 in stairs success (docs/blind.md#stairs-on-a-gpu): the policy wanders around a region where each checkpoint is good
at one thing. The element-wise mean of a few of them (the networks, their observation normalisers
and the encoders) is a policy of the same shape; what it is worth is for an evaluation to say.

The result is a checkpoint like the others: the newest input's optimiser, curriculum, frame count,
training time and RNG state, and ``averaged_from`` naming what was averaged. Only checkpoints of one
run can be averaged: the same stage, network shapes, model settings, actuation and command rule.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from torchloco.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

AVERAGED = ("policy", "value", "encoders", "g0", "head")
"""Entries holding network state. An adaptation checkpoint keeps ``g_0`` (``g0``) and its trained head (``head``)
apart from the deployable ``policy`` that holds them too: both copies are averaged, or they would disagree."""
SAME = ("stage", "model", "actuation", "commands")  # entries that must agree


def _mean_state(states: list[Any], weights: torch.Tensor, where: str) -> Any:
    """Element-wise weighted mean of nested dicts of tensors with the same keys and shapes."""
    first = states[0]
    if isinstance(first, dict):
        keys = set(first)
        for s in states[1:]:
            if not isinstance(s, dict) or set(s) != keys:
                raise CheckpointError(f"cannot average {where}: the checkpoints hold different entries")
        return {k: _mean_state([s[k] for s in states], weights, f"{where}.{k}") for k in first}
    if isinstance(first, torch.Tensor):
        if any(not isinstance(s, torch.Tensor) or s.shape != first.shape for s in states):
            shapes = [tuple(s.shape) if isinstance(s, torch.Tensor) else type(s).__name__ for s in states]
            raise CheckpointError(f"cannot average {where}: shapes {shapes} differ (not one run's checkpoints?)")
        stacked = torch.stack([s.double() for s in states])
        mean = (stacked * weights.reshape(-1, *([1] * first.dim()))).sum(0)
        return mean.to(first.dtype) if first.is_floating_point() else mean.round().to(first.dtype)
    if any(s != first for s in states):
        raise CheckpointError(f"cannot average {where}: values {states} differ")
    return first


def average_checkpoints(paths: list[str | os.PathLike], weights: list[float] | None = None) -> dict[str, Any]:
    """The checkpoint whose network state is the mean of ``paths``' (at least two, one run's),
    weighted by ``weights`` (one positive number per path, normalised to sum 1; default equal).

    Raises:
        CheckpointError: fewer than two paths, the same file twice, weights that do not match
            the paths or are not positive, a missing or corrupt file (from ``load_checkpoint``),
            or checkpoints that differ in stage, model settings, actuation, commands or network
            shapes; the message names what differs.
    """
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise CheckpointError(f"averaging needs at least two checkpoints, got {len(paths)}")
    weights = [1.0] * len(paths) if weights is None else [float(w) for w in weights]
    if len(weights) != len(paths) or not all(w > 0 for w in weights):
        raise CheckpointError(f"weights {weights}: expected {len(paths)} positive numbers, one per checkpoint")
    w = torch.tensor(weights, dtype=torch.float64) / sum(weights)
    if len({p.resolve() for p in paths}) != len(paths):
        raise CheckpointError(f"the same checkpoint is named twice in {[str(p) for p in paths]}")
    states = [load_checkpoint(p) for p in paths]
    for key in SAME:
        values = [s.get(key) for s in states]
        if any(v != values[0] for v in values[1:]):
            differs = {str(p): v for p, v in zip(paths, values)}
            raise CheckpointError(f"cannot average checkpoints whose {key!r} differ: {differs}")
    newest = max(range(len(states)), key=lambda i: states[i]["frames"])
    out = dict(states[newest])
    out.pop("env_state", None)  # the newest run's robots, not the averaged policy's: resume them afresh
    for key in AVERAGED:
        if key in out:
            if any(key not in s for s in states):
                raise CheckpointError(f"cannot average {key!r}: some checkpoints lack it")
            out[key] = _mean_state([s[key] for s in states], w, key)
    out["averaged_from"] = [
        {"checkpoint": str(p), "frames": int(s["frames"]), "weight": float(wi)} for p, s, wi in zip(paths, states, w)
    ]
    return out


def save_average(
    paths: list[str | os.PathLike],
    output: str | os.PathLike,
    weights: list[float] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Write :func:`average_checkpoints` of ``paths`` to ``output`` atomically; return its state.

    Raises:
        FileExistsError: ``output`` exists and ``overwrite`` is off (nothing is read or written).
        CheckpointError: ``output`` is one of the inputs, or :func:`average_checkpoints` refuses them.
    """
    output = Path(output)
    if output.exists() and not overwrite:
        raise FileExistsError(f"{str(output)!r} exists; pass overwrite=True (--force) to replace it")
    if output.resolve() in {Path(p).resolve() for p in paths}:
        raise CheckpointError(f"the average {str(output)!r} would replace one of its inputs")
    state = average_checkpoints(paths, weights)
    save_checkpoint(output, state)
    return state
