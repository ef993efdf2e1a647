"""ONNX exports run with onnxruntime on the CPU (what :mod:`torchloco.deploy.onnx_export` writes):
:class:`OnnxModule` for any kind, :class:`OnnxPolicy` for a policy with its input layout."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from torchloco.deploy.export_record import (
    BATCH,
    ExportError,
    existing_export,
    read_record,
    record_kind,
    record_path,
)
from torchloco.deploy.onnx_export import inference_session


class OnnxModule:
    """An ONNX export run with onnxruntime on the CPU.

    ``module(*tensors)`` returns a torch tensor (a drop-in for the TorchScript module);
    ``module.run(*arrays)`` a numpy array. Inputs are checked against the export's record: their
    number, dtype (floats are cast to the graph's float type) and every axis but the batch.

    Args:
        path: the ``.onnx`` file; its record is ``path`` + ``.json``.
        expect: the kind it must be (``"policy"``, ``"adaptation"``, ``"vision"``; None: any).
        threads: onnxruntime intra-op threads (1 for a control loop; 0: one per core).

    Raises:
        ExportError: the file is missing, a TorchScript export or checkpoint, corrupted, or of
            another kind; the message names the file and what was expected.
    """

    def __init__(self, path: str | os.PathLike, expect: str | None = None, threads: int = 1):
        path = Path(path)
        what = f"a {expect!r} ONNX export" if expect else "an ONNX export"
        zkind = existing_export(path, what)
        if zkind == "torchscript":
            raise ExportError(
                f"{str(path)!r} is a TorchScript export, not ONNX; expected {what} "
                "(load TorchScript with torchloco.deploy.torchscript_export.load_torchscript)"
            )
        self.path, self.record = path, read_record(path, "onnx", expect)
        self.kind = record_kind(self.record)
        try:
            self.session = inference_session(path, threads)
        except ImportError:
            raise
        except Exception as err:  # onnxruntime raises its own types for a damaged model
            raise ExportError(
                f"ONNX export {str(path)!r} is corrupted or not an ONNX model ({type(err).__name__}: {err}); "
                f"expected {what}"
            ) from err
        self.inputs = list(self.session.get_inputs())
        self.input_names = [i.name for i in self.inputs]
        self.output_name = self.session.get_outputs()[0].name
        recorded = [i["name"] for i in self.record.get("graph", {}).get("inputs", [])]
        if recorded and recorded != self.input_names:
            raise ExportError(
                f"{str(path)!r} takes inputs {self.input_names}, its record {str(record_path(path, 'onnx'))!r} "
                f"says {recorded}: the two do not belong together"
            )
        self._dtypes = [_ORT_DTYPES.get(i.type) for i in self.inputs]

    def _feed(self, values: Sequence[Any]) -> dict[str, np.ndarray]:
        if len(values) != len(self.inputs):
            raise ValueError(
                f"{str(self.path)!r} takes {len(self.inputs)} inputs {self.input_names}, got {len(values)}"
            )
        feed = {}
        for spec, dtype, v in zip(self.inputs, self._dtypes, values):
            a = v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)
            if dtype is not None and a.dtype != dtype:
                if np.issubdtype(a.dtype, np.floating) and np.issubdtype(dtype, np.floating):
                    a = a.astype(dtype)
                else:
                    raise ValueError(
                        f"{str(self.path)!r}: input {spec.name!r} must be {np.dtype(dtype).name}, got {a.dtype.name}"
                    )
            want = list(spec.shape)
            if a.ndim != len(want) or any(isinstance(w, int) and w != s for w, s in zip(want, a.shape)):
                shown = [w if isinstance(w, int) else BATCH for w in want]
                raise ValueError(f"{str(self.path)!r}: input {spec.name!r} has shape {list(a.shape)}, expected {shown}")
            feed[spec.name] = np.ascontiguousarray(a)
        return feed

    def run(self, *inputs: Any) -> np.ndarray:
        """The output for ``inputs`` (numpy arrays or tensors, in the record's order), as numpy."""
        return self.session.run([self.output_name], self._feed(inputs))[0]

    def __call__(self, *inputs: Any) -> torch.Tensor:
        return torch.from_numpy(self.run(*inputs))


class OnnxPolicy(OnnxModule):
    """A policy exported by :func:`export_policy_onnx`: ``policy(obs [B, obs_dim]) -> action [B, 12]``.

    ``layout`` (the record), ``obs_dim`` and ``actuation`` (None if not recorded) describe it as
    ``export_policy``'s JSON does.
    """

    def __init__(self, path: str | os.PathLike, threads: int = 1):
        super().__init__(path, expect="policy", threads=threads)
        self.layout = self.record
        try:
            self.obs_dim = int(self.record["obs_dim"])
        except (KeyError, TypeError, ValueError) as err:
            raise ExportError(f"{str(path)!r}: its record has no usable obs_dim ({type(err).__name__}: {err})") from err
        self.actuation = self.record.get("actuation")


_ORT_DTYPES = {
    "tensor(float)": np.float32,
    "tensor(double)": np.float64,
    "tensor(float16)": np.float16,
    "tensor(uint8)": np.uint8,
    "tensor(int8)": np.int8,
    "tensor(int32)": np.int32,
    "tensor(int64)": np.int64,
    "tensor(bool)": np.bool_,
}
"""onnxruntime's input type names -> numpy dtypes."""
