"""TorchScript and ONNX export of any deployable network, and loaders that check what they load.

Any ``nn.Module`` taking one or more plain tensors and returning one tensor exports here: the
policy (as :class:`torchloco.deploy.export.FlatPolicy`), the adaptation module ``g_0`` and the
vision module ``g_i`` (:mod:`torchloco.deploy.vision_export` prepares it). Every export writes a
JSON record next to the file:

* TorchScript ``net.pt`` -> ``net.json`` (the rule :func:`torchloco.deploy.export.export_policy` uses);
* ONNX ``net.onnx`` -> ``net.onnx.json`` (the file name plus ``.json``), so a policy's ``policy.pt``
  and ``policy.onnx`` can share a folder without one overwriting the other's record.

The record is the caller's layout (for the policy: the dict ``export_policy`` writes) with
``"format"`` (``"torchscript"`` / ``"onnx"``), ``"kind"`` (``"policy"``, ``"adaptation"``,
``"vision"``, ...) and ``"graph"``: the tensors' names, shapes (``"batch"`` for the batch axis) and
dtypes, and the largest difference from the module measured at export on random inputs.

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
import inspect
import json
import os
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

OPSET = 17
"""ONNX opset written: read by onnxruntime >= 1.13 and TensorRT >= 8.6, so older robot runtimes load it."""
BATCH = "batch"
"""Name of the batch axis (dynamic) in the record's shapes and in the ONNX graph."""
TOLERANCE = 1e-5
"""Largest difference from the module accepted at export (max abs, on random inputs)."""
DEPLOY_EXTRA = "pip install 'torchloco[deploy]' (onnx, onnxruntime)"


class ExportError(RuntimeError):
    """An export is missing, corrupted, of another kind or format than expected, or disagrees with its module."""


# --- records next to the files --------------------------------------------------------------------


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


def _tmp_beside(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = _tmp_beside(path)
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def _dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).removeprefix("torch.")


def _shape(t: torch.Tensor, dynamic_batch: bool) -> list[int | str]:
    dims: list[int | str] = [int(d) for d in t.shape]
    if dynamic_batch and dims:
        dims[0] = BATCH
    return dims


def _input_names(module: nn.Module, n: int, names: Sequence[str] | None) -> list[str]:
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


def _probe_inputs(example: Sequence[torch.Tensor], dynamic_batch: bool) -> tuple[torch.Tensor, ...]:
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


def _graph_record(
    names: list[str], output_name: str, example: Sequence[torch.Tensor], out: torch.Tensor, dynamic_batch: bool
) -> dict[str, Any]:
    return {
        "inputs": [
            {"name": n, "shape": _shape(t, dynamic_batch), "dtype": _dtype_name(t.dtype)}
            for n, t in zip(names, example)
        ],
        "outputs": [{"name": output_name, "shape": _shape(out, dynamic_batch), "dtype": _dtype_name(out.dtype)}],
        "torch": torch.__version__,
    }


def _as_tuple(example_inputs: torch.Tensor | Sequence[torch.Tensor]) -> tuple[torch.Tensor, ...]:
    inputs = (example_inputs,) if isinstance(example_inputs, torch.Tensor) else tuple(example_inputs)
    if not inputs or not all(isinstance(t, torch.Tensor) for t in inputs):
        raise TypeError("example_inputs: one tensor or a sequence of tensors, one per forward argument")
    return inputs


def _reference(module: nn.Module, inputs: tuple[torch.Tensor, ...]) -> torch.Tensor:
    with torch.no_grad():
        out = module(*inputs)
    if not isinstance(out, torch.Tensor):
        raise TypeError(f"{type(module).__name__} returns {type(out).__name__}; an exported network returns one tensor")
    return out


class _EvalMode:
    """Eval mode for the export, the caller's mode back afterwards."""

    def __init__(self, module: nn.Module):
        self.module, self.was_training = module, module.training

    def __enter__(self) -> nn.Module:
        return self.module.eval()

    def __exit__(self, *exc) -> None:
        self.module.train(self.was_training)


# --- TorchScript ----------------------------------------------------------------------------------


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
    inputs = _as_tuple(example_inputs)
    names = _input_names(module, len(inputs), input_names)
    with _EvalMode(module), torch.no_grad(), warnings.catch_warnings():
        # the networks' shape checks are constant for one input layout (TracerWarning); torch.jit is
        # deprecated in favour of torch.export but stays the format C++ robot code loads
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        out = _reference(module, inputs)
        traced = torch.jit.trace(module, inputs, check_trace=False)
        if freeze:
            traced = torch.jit.freeze(traced)
        probe = _probe_inputs(inputs, dynamic_batch=True)
        diff = float((traced(*probe) - _reference(module, probe)).abs().max())
    if not diff <= tolerance:
        raise ExportError(
            f"TorchScript export of {type(module).__name__} differs from the module by {diff:.3g} "
            f"(> {tolerance:g}); nothing written to {str(path)!r}"
        )
    tmp = _tmp_beside(path)
    try:
        traced.save(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    record = dict(layout or {})
    record.update(format="torchscript", kind=kind)
    record["graph"] = {**_graph_record(names, output_name, inputs, out, True), "frozen": freeze, "max_abs_diff": diff}
    _write_json(record_path(path, "torchscript"), record)
    return record


def _zip_kind(path: Path) -> str | None:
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


def _read_record(path: Path, fmt: str, expect: str | None) -> dict[str, Any]:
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


def _not_a_checkpoint(path: Path, zip_kind: str | None, what: str) -> None:
    if zip_kind == "checkpoint":
        raise ExportError(
            f"{str(path)!r} is a PyTorch checkpoint (torch.save archive), not {what}: export it first "
            "(recipes/export.py or torchloco.deploy.export.export_checkpoint for a PPO checkpoint)"
        )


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
    if not path.is_file():
        raise ExportError(f"{str(path)!r} does not exist (or is not a file); expected {what}")
    zkind = _zip_kind(path)
    _not_a_checkpoint(path, zkind, what)
    if zkind is None:
        onnx_hint = " (it has an ONNX record: load it with OnnxModule)" if record_path(path, "onnx").is_file() else ""
        raise ExportError(
            f"{str(path)!r} is not a TorchScript archive (not a readable zip file: damaged, or another "
            f"format){onnx_hint}; expected {what}"
        )
    record = _read_record(path, "torchscript", expect)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(str(path), map_location=map_location).eval()
    except Exception as err:  # torch raises several types for damaged archives
        raise ExportError(
            f"TorchScript export {str(path)!r} is corrupted ({type(err).__name__}: {err}); expected {what}"
        ) from err
    return module, record


# --- ONNX -----------------------------------------------------------------------------------------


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


def _session(path: Path, threads: int):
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
    inputs = _as_tuple(example_inputs)
    names = _input_names(module, len(inputs), input_names)
    if output_name in names:
        raise ValueError(f"output name {output_name!r} is also an input name")
    axes = {n: {0: BATCH} for n in [*names, output_name]} if dynamic_batch else None
    tmp = _tmp_beside(path)
    try:
        with _EvalMode(module), torch.no_grad():
            out = _reference(module, inputs)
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
            probe = _probe_inputs(inputs, dynamic_batch)
            got = _session(tmp, threads=1).run([output_name], {n: t.numpy() for n, t in zip(names, probe)})[0]
            diff = float(np.abs(got - _reference(module, probe).numpy()).max())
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
        **_graph_record(names, output_name, inputs, out, dynamic_batch),
        "opset": opset,
        "exporter": "torch.onnx.export(dynamo=False)",
        "onnx": onnx.__version__,
        "max_abs_diff": diff,
    }
    _write_json(record_path(path, "onnx"), record)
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
    with _EvalMode(policy):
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
