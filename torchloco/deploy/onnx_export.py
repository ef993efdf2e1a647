"""ONNX export of any deployable network (what :mod:`torchloco.deploy.onnx_runtime` runs).

The same networks as :mod:`torchloco.deploy.torchscript_export` (one or more plain tensors in, one
tensor out); the record is ``net.onnx.json`` (:mod:`torchloco.deploy.export_record`).

ONNX needs the optional extra ``deploy`` (``pip install torchloco[deploy]``: ``onnx`` and
``onnxruntime``). The graph is written by torch's TorchScript-based exporter
(``torch.onnx.export(..., dynamo=False)``): it needs nothing beyond ``onnx`` (the ``torch.export``
based exporter needs ``onnxscript`` and ``onnx-ir`` too), it traces the same graph that the
TorchScript export traces, writes the weights inside the one ``.onnx`` file, and is the faster of
the two here (a small policy: 1.0 s against 6.7 s on a 2-core machine). Both exporters run offline
and gave the same outputs to 1e-7 on the policy and on ``g_i``.
"""

from __future__ import annotations

import copy
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from torchloco.deploy.export_record import (
    BATCH,
    TOLERANCE,
    EvalMode,
    ExportError,
    as_tuple,
    graph_record,
    input_names_of,
    probe_inputs,
    record_path,
    reference_output,
    tmp_beside,
)
from torchloco.configutil import write_json

OPSET = 17
"""ONNX opset written: read by onnxruntime >= 1.13 and TensorRT >= 8.6, so older robot runtimes load it."""
DEPLOY_EXTRA = "pip install 'torchloco[deploy]' (onnx, onnxruntime)"


def _require(name: str):
    try:
        return __import__(name)
    except ImportError as err:
        raise ImportError(f"ONNX export needs {name!r}: {DEPLOY_EXTRA}") from err


def session_options(threads: int = 1):
    """onnxruntime options for a control loop: ``threads`` intra-op threads (0: onnxruntime's
    default, one per core), sequential execution, every graph optimisation."""
    ort = _require("onnxruntime")
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return so


def inference_session(path: Path, threads: int):
    ort = _require("onnxruntime")
    return ort.InferenceSession(str(path), sess_options=session_options(threads), providers=["CPUExecutionProvider"])


def export_onnx(
    module: nn.Module,
    example_inputs: torch.Tensor | Sequence[torch.Tensor],
    path: str | os.PathLike,
    *,
    kind: str,
    layout: dict[str, Any] | None = None,
    input_names: Sequence[str] | None = None,
    output_name: str = "output",
    dynamic_batch: bool = True,
    opset: int = OPSET,
    tolerance: float = TOLERANCE,
) -> dict[str, Any]:
    """Export ``module`` (in eval mode) at ``example_inputs`` to ONNX at ``path``, atomically.

    The batch axis of every input and of the output is dynamic unless ``dynamic_batch`` is off.
    The graph is checked (``onnx.checker``) and run with onnxruntime on random inputs before it
    replaces anything; then its record is written (``path`` + ``.json``) and returned.

    Raises:
        ExportError: onnxruntime's output differs from ``module``'s by more than ``tolerance``.
        ImportError: ``onnx`` / ``onnxruntime`` are not installed (the ``deploy`` extra).
    """
    onnx = _require("onnx")
    _require("onnxruntime")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    inputs = as_tuple(example_inputs)
    names = input_names_of(module, len(inputs), input_names)
    if output_name in names:
        raise ValueError(f"output name {output_name!r} is also an input name")
    axes = {n: {0: BATCH} for n in [*names, output_name]} if dynamic_batch else None
    tmp = tmp_beside(path)
    try:
        with EvalMode(module), torch.no_grad():
            out = reference_output(module, inputs)
            with warnings.catch_warnings():
                # the legacy exporter warns that it is legacy (DeprecationWarning) and the tracer that
                # the networks' shape checks become constants (TracerWarning): both expected here
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.filterwarnings("ignore", category=UserWarning, module=r"torch\.onnx")
                torch.onnx.export(
                    module,
                    inputs,
                    str(tmp),
                    dynamo=False,
                    input_names=names,
                    output_names=[output_name],
                    dynamic_axes=axes,
                    opset_version=opset,
                )
            onnx.checker.check_model(str(tmp))
            probe = probe_inputs(inputs, dynamic_batch)
            got = inference_session(tmp, threads=1).run([output_name], {n: t.numpy() for n, t in zip(names, probe)})[0]
            diff = float(np.abs(got - reference_output(module, probe).numpy()).max())
        if not diff <= tolerance:
            raise ExportError(
                f"ONNX export of {type(module).__name__} differs from the module by {diff:.3g} (> {tolerance:g}) "
                f"under onnxruntime; nothing written to {str(path)!r}"
            )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    record = dict(layout or {})
    record.update(format="onnx", kind=kind)
    record["graph"] = {
        **graph_record(names, output_name, inputs, out, dynamic_batch),
        "opset": opset,
        "exporter": "torch.onnx.export(dynamo=False)",
        "onnx": onnx.__version__,
        "max_abs_diff": diff,
    }
    write_json(record_path(path, "onnx"), record, strict=False)
    return record


def export_policy_onnx(
    policy: nn.Module, path: str | os.PathLike, batch: int = 1, *, opset: int = OPSET, **record: Any
) -> dict[str, Any]:
    """Export a policy as :func:`torchloco.deploy.export.export_policy` does, to ONNX at ``path``.

    ``policy`` is what ``export_policy`` takes (the TensorDict policy); ``record`` its keyword
    arguments (``actuation``, ``commands``, ``source``). The record is ``export_policy``'s layout
    with ``format`` ``"onnx"``, kind ``"policy"`` and the graph; the ONNX graph maps
    ``obs [batch, obs_dim] -> action [batch, 12]`` like the TorchScript one.
    """
    from torchloco.deploy.export import FlatPolicy, export_policy

    # export_policy's own layout, taken from a throwaway TorchScript export: one rule for the
    # layout (slices, output, actuation, ...) however FlatPolicy's inputs grow
    with tempfile.TemporaryDirectory() as tmp:
        layout = export_policy(policy, Path(tmp) / "policy.pt", batch=batch, **record)
    param = next(policy.parameters(), None)
    if param is not None and param.device.type != "cpu":
        policy = copy.deepcopy(policy).cpu()  # onnxruntime checks the export on the CPU; the caller's stays put
    with EvalMode(policy):
        flat = FlatPolicy(policy).eval()
        return export_onnx(
            flat,
            torch.zeros(batch, flat.obs_dim),
            path,
            kind="policy",
            layout=layout,
            input_names=["obs"],
            output_name="action",
            opset=opset,
        )
