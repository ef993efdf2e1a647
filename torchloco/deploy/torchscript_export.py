"""TorchScript export of any deployable network, and the loader that checks what it loads.

Any ``nn.Module`` taking one or more plain tensors and returning one tensor exports here: the
policy (as :class:`torchloco.deploy.export.FlatPolicy`), the adaptation module ``g_0`` and the
vision module ``g_i`` (:mod:`torchloco.deploy.vision_export` prepares it). TorchScript is the format
C++ robot code loads (``torch::jit::load``); its record is ``net.json`` (:mod:`torchloco.deploy.export_record`).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

from torchloco.deploy.export_record import (
    TOLERANCE,
    EvalMode,
    ExportError,
    as_tuple,
    existing_export,
    graph_record,
    input_names_of,
    probe_inputs,
    read_record,
    record_path,
    reference_output,
    tmp_beside,
)
from torchloco.configutil import write_json


def export_torchscript(
    module: nn.Module,
    example_inputs: torch.Tensor | Sequence[torch.Tensor],
    path: str | os.PathLike,
    *,
    kind: str,
    layout: dict[str, Any] | None = None,
    input_names: Sequence[str] | None = None,
    output_name: str = "output",
    freeze: bool = True,
    tolerance: float = TOLERANCE,
) -> dict[str, Any]:
    """Trace ``module`` (in eval mode) at ``example_inputs`` into TorchScript at ``path``, atomically.

    ``freeze`` inlines the weights as constants (``torch.jit.freeze``), which lets TorchScript fold
    them; the file still loads anywhere TorchScript does (no CPU-specific ``optimize_for_inference``
    rewrite is saved). The trace is checked against the module on random inputs of another batch
    size before it replaces anything. Writes and returns the record (see the module docstring).

    Raises:
        ExportError: the traced module differs from ``module`` by more than ``tolerance``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    inputs = as_tuple(example_inputs)
    names = input_names_of(module, len(inputs), input_names)
    with EvalMode(module), torch.no_grad(), warnings.catch_warnings():
        # the networks' shape checks are constant for one input layout (TracerWarning); torch.jit is
        # deprecated in favour of torch.export but stays the format C++ robot code loads
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        out = reference_output(module, inputs)
        traced = torch.jit.trace(module, inputs, check_trace=False)
        if freeze:
            traced = torch.jit.freeze(traced)
        probe = probe_inputs(inputs, dynamic_batch=True)
        diff = float((traced(*probe) - reference_output(module, probe)).abs().max())
    if not diff <= tolerance:
        raise ExportError(
            f"TorchScript export of {type(module).__name__} differs from the module by {diff:.3g} "
            f"(> {tolerance:g}); nothing written to {str(path)!r}"
        )
    tmp = tmp_beside(path)
    try:
        traced.save(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    record = dict(layout or {})
    record.update(format="torchscript", kind=kind)
    record["graph"] = {**graph_record(names, output_name, inputs, out, True), "frozen": freeze, "max_abs_diff": diff}
    write_json(record_path(path, "torchscript"), record, strict=False)
    return record


def load_torchscript(
    path: str | os.PathLike, expect: str | None, map_location: str | torch.device = "cpu"
) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """Load a TorchScript export and its record, checking it is an export of kind ``expect``.

    Also reads the policies :func:`torchloco.deploy.export.export_policy` writes (kind ``"policy"``).

    Raises:
        ExportError: the file is missing, a checkpoint or ONNX file, corrupted, or of another kind;
            the message names the file and what was expected.
    """
    path = Path(path)
    what = f"a {expect!r} TorchScript export" if expect else "a TorchScript export"
    zkind = existing_export(path, what)
    if zkind is None:
        onnx_hint = " (it has an ONNX record: load it with OnnxModule)" if record_path(path, "onnx").is_file() else ""
        raise ExportError(
            f"{str(path)!r} is not a TorchScript archive (not a readable zip file: damaged, or another "
            f"format){onnx_hint}; expected {what}"
        )
    record = read_record(path, "torchscript", expect)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(str(path), map_location=map_location).eval()
    except Exception as err:  # torch raises several types for damaged archives
        raise ExportError(
            f"TorchScript export {str(path)!r} is corrupted ({type(err).__name__}: {err}); expected {what}"
        ) from err
    return module, record
