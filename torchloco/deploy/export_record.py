"""What every export of a deployable network writes beside its file, and the checks its loaders share.

Every export (:mod:`torchloco.deploy.torchscript_export`, :mod:`torchloco.deploy.onnx_export`) writes a
JSON record next to the file:

* TorchScript ``net.pt`` -> ``net.json`` (the rule :func:`torchloco.deploy.export.export_policy` uses);
* ONNX ``net.onnx`` -> ``net.onnx.json`` (the file name plus ``.json``), so a policy's ``policy.pt``
  and ``policy.onnx`` can share a folder without one overwriting the other's record.

The record is the caller's layout (for the policy: the dict ``export_policy`` writes) with
``"format"`` (``"torchscript"`` / ``"onnx"``), ``"kind"`` (``"policy"``, ``"adaptation"``,
``"vision"``, ...) and ``"graph"``: the tensors' names, shapes (``"batch"`` for the batch axis) and
dtypes, and the largest difference from the module measured at export on random inputs.
"""

from __future__ import annotations

import inspect
import json
import os
import zipfile
from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

BATCH = "batch"
"""Name of the batch axis (dynamic) in the record's shapes and in the ONNX graph."""
TOLERANCE = 1e-5
"""Largest difference from the module accepted at export (max abs, on random inputs)."""


class ExportError(RuntimeError):
    """An export is missing, corrupted, of another kind or format than expected, or disagrees with its module."""


def record_path(path: str | os.PathLike, fmt: str) -> Path:
    """The JSON written next to an export of format ``fmt`` (``"torchscript"`` or ``"onnx"``)."""
    path = Path(path)
    if fmt == "torchscript":
        return path.with_suffix(".json")
    if fmt == "onnx":
        return path.with_name(path.name + ".json")
    raise ValueError(f"export format {fmt!r}, expected 'torchscript' or 'onnx'")


def record_kind(record: dict[str, Any]) -> str | None:
    """The kind of an export record; ``export_policy``'s record has no ``kind`` but is a policy's."""
    if "kind" in record:
        return str(record["kind"])
    return "policy" if "obs_dim" in record else None


def tmp_beside(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).removeprefix("torch.")


def shape_of(t: torch.Tensor, dynamic_batch: bool) -> list[int | str]:
    dims: list[int | str] = [int(d) for d in t.shape]
    if dynamic_batch and dims:
        dims[0] = BATCH
    return dims


def input_names_of(module: nn.Module, n: int, names: Sequence[str] | None) -> list[str]:
    if names is not None:
        if len(names) != n:
            raise ValueError(f"{len(names)} input names for {n} example inputs")
        return list(names)
    try:  # the forward's own argument names, when it has a Python signature
        params = [
            p.name
            for p in inspect.signature(module.forward).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
    except (TypeError, ValueError):
        params = []
    return params[:n] if len(params) >= n else [f"input_{i}" for i in range(n)]


def probe_inputs(example: Sequence[torch.Tensor], dynamic_batch: bool) -> tuple[torch.Tensor, ...]:
    """Random inputs shaped like ``example`` (one more sample when the batch is dynamic): the
    export is checked on them, so a shape baked into the graph or a zero input hiding a wrong
    weight does not pass."""
    g = torch.Generator().manual_seed(0)
    out = []
    for t in example:
        shape = list(t.shape)
        if dynamic_batch and shape:
            shape[0] += 1
        if t.dtype == torch.uint8:
            out.append(torch.randint(0, 256, shape, generator=g, dtype=torch.uint8))
        elif t.dtype.is_floating_point:
            out.append(torch.randn(shape, generator=g).to(t.dtype))
        else:
            out.append(torch.randint(0, 8, shape, generator=g).to(t.dtype))
    return tuple(out)


def graph_record(
    names: list[str], output_name: str, example: Sequence[torch.Tensor], out: torch.Tensor, dynamic_batch: bool
) -> dict[str, Any]:
    return {
        "inputs": [
            {"name": n, "shape": shape_of(t, dynamic_batch), "dtype": dtype_name(t.dtype)}
            for n, t in zip(names, example)
        ],
        "outputs": [{"name": output_name, "shape": shape_of(out, dynamic_batch), "dtype": dtype_name(out.dtype)}],
        "torch": torch.__version__,
    }


def as_tuple(example_inputs: torch.Tensor | Sequence[torch.Tensor]) -> tuple[torch.Tensor, ...]:
    inputs = (example_inputs,) if isinstance(example_inputs, torch.Tensor) else tuple(example_inputs)
    if not inputs or not all(isinstance(t, torch.Tensor) for t in inputs):
        raise TypeError("example_inputs: one tensor or a sequence of tensors, one per forward argument")
    return inputs


def reference_output(module: nn.Module, inputs: tuple[torch.Tensor, ...]) -> torch.Tensor:
    with torch.no_grad():
        out = module(*inputs)
    if not isinstance(out, torch.Tensor):
        raise TypeError(f"{type(module).__name__} returns {type(out).__name__}; an exported network returns one tensor")
    return out


class EvalMode:
    """Eval mode for the export, the caller's mode back afterwards."""

    def __init__(self, module: nn.Module):
        self.module, self.was_training = module, module.training

    def __enter__(self) -> nn.Module:
        return self.module.eval()

    def __exit__(self, *exc) -> None:
        self.module.train(self.was_training)


def zip_kind(path: Path) -> str | None:
    """``"torchscript"``, ``"checkpoint"`` (a ``torch.save`` archive) or None (not a zip archive)."""
    if not zipfile.is_zipfile(path):
        return None
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (zipfile.BadZipFile, OSError):
        return None
    return "torchscript" if any("/code/" in n for n in names) else "checkpoint"


_A_FORMAT = {"torchscript": "a TorchScript", "onnx": "an ONNX"}


def read_record(path: Path, fmt: str, expect: str | None) -> dict[str, Any]:
    json_path = record_path(path, fmt)
    if not json_path.is_file():
        other_fmt = "onnx" if fmt == "torchscript" else "torchscript"
        other = record_path(path, other_fmt)
        hint = (
            f" ({str(other)!r} exists: is this {_A_FORMAT[other_fmt]} export?)"
            if other.is_file() and other != json_path
            else ""
        )
        raise ExportError(
            f"{str(path)!r}: its export record {str(json_path)!r} is missing{hint}; "
            f"expected {_A_FORMAT[fmt]} export written by torchloco.deploy"
        )
    try:
        record = json.loads(json_path.read_text())
        if not isinstance(record, dict):
            raise TypeError(f"a JSON {type(record).__name__}, not an object")
    except (ValueError, TypeError) as err:
        raise ExportError(
            f"export record {str(json_path)!r} of {str(path)!r} is unreadable ({type(err).__name__}: {err})"
        ) from err
    got_fmt = record.get("format")
    if got_fmt != fmt:
        raise ExportError(
            f"{str(path)!r}: its record {str(json_path)!r} says format {got_fmt!r}, expected {_A_FORMAT[fmt]} export"
        )
    kind = record_kind(record)
    if expect is not None and kind != expect:
        raise ExportError(
            f"{str(path)!r} is {'a ' + repr(kind) if kind else 'an unnamed'} export, "
            f"expected a {expect!r} export (kind in {str(json_path)!r})"
        )
    return record


def existing_export(path: Path, what: str) -> str | None:
    """Check that ``path`` is a file and not a training checkpoint; return its :func:`zip_kind`.

    Raises:
        ExportError: no such file, or a ``torch.save`` checkpoint where ``what`` (an export) was expected.
    """
    if not path.is_file():
        raise ExportError(f"{str(path)!r} does not exist (or is not a file); expected {what}")
    zkind = zip_kind(path)
    not_a_checkpoint(path, zkind, what)
    return zkind


def not_a_checkpoint(path: Path, zip_kind: str | None, what: str) -> None:
    if zip_kind == "checkpoint":
        raise ExportError(
            f"{str(path)!r} is a PyTorch checkpoint (torch.save archive), not {what}: export it first "
            "(recipes/export.py or torchloco.deploy.export.export_checkpoint for a PPO checkpoint)"
        )
