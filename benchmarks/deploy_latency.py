"""Latency of the deployed networks on one CPU thread: PyTorch eager, TorchScript, ONNX Runtime.

    python benchmarks/deploy_latency.py [--calls 400] [--widths 0.5 1.0] [--height 240 --width 320]

* control step: ``g_0`` then the policy head, batch 1 (``proprio [1, 42]`` + ``proprio_history
  [1, 50, 42]`` -> ``action [1, 12]``), one network. ``g_0`` is a stand-in of the released
  architecture (normalise, Linear 42 -> 32, Conv1d k 8/5/5 stride 4/1/1, Linear 96 -> 9); the
  head is ``make_models()``'s blind head at its default (released) sizes.
* vision step: ``g_i`` at x0.5 and x1.0, three uint8 frames at 240 x 320 + a 50-step IMU history,
  batch 1. Eager is the deployable copy (BatchNorm folded, channels-last: ``inference_model``).

Each backend is measured as a deployment loads it: TorchScript and ONNX from the files
:mod:`torchloco.deploy.torchscript_export` and :mod:`torchloco.deploy.onnx_export` write, ONNX Runtime through ``OnnxModule.run`` on numpy inputs.
``torch.set_num_threads(1)`` and onnxruntime ``intra_op_num_threads=1``. The backends take turns in
blocks of calls, so a change of load on a shared machine falls on all of them. Reports median and
p99 [ms] per backend, the largest output difference from eager, and the machine's load average.
The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from torchloco.deploy.export import FlatPolicy
from torchloco.deploy.onnx_export import export_onnx
from torchloco.deploy.torchscript_export import export_torchscript, load_torchscript
from torchloco.deploy.onnx_runtime import OnnxModule
from torchloco.deploy.vision_export import export_vision_onnx, export_vision_torchscript
from torchloco.modules import make_models, with_latent_producer
from torchloco.modules.vision import inference_model, make_vision_predictor

TARGETS_MS = {"control_step": 1.0, "vision_x0.5": 5.0}
"""Median latency goals of issue 33."""
VISION_TARGETS = [f"z_{i}" for i in range(8)] + ["gamma_t", "gamma_ahead"]


class G0StandIn(nn.Module):
    """The released ``g_0``'s layers: normalise, per-step Linear 42 -> 32, three Conv1d over time, Linear -> 9."""

    def __init__(self, history: int = 50, obs_dim: int = 42):
        super().__init__()
        self.register_buffer("mean", torch.randn(obs_dim) * 0.1)
        self.register_buffer("std", torch.rand(obs_dim) + 0.5)
        self.embed = nn.Linear(obs_dim, 32)
        self.convs = nn.Sequential(
            nn.Conv1d(32, 32, 8, 4),
            nn.LeakyReLU(),
            nn.Conv1d(32, 32, 5),
            nn.LeakyReLU(),
            nn.Conv1d(32, 32, 5),
            nn.LeakyReLU(),
        )
        self.out = nn.Linear(32 * 3, 9)

    def forward(self, proprio_history: torch.Tensor) -> torch.Tensor:
        x = ((proprio_history - self.mean) / self.std).clamp(-10.0, 10.0)
        x = nn.functional.leaky_relu(self.embed(x)).transpose(1, 2)
        return self.out(self.convs(x).flatten(1))


class ControlStep(nn.Module):
    """``g_0`` -> ``[z, gamma_t]``, then the head on ``[proprio, z, gamma_t]``: one control step."""

    def __init__(self):
        super().__init__()
        self.g0 = G0StandIn()
        self.head = FlatPolicy(with_latent_producer(make_models().policy, None))
        assert self.head.obs_dim == 42 + 9, self.head.layout

    def forward(self, proprio: torch.Tensor, proprio_history: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat((proprio, self.g0(proprio_history)), -1))


def _time_blocks(fns: dict, calls: int, warmup: int, block: int = 50) -> dict[str, list[float]]:
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    while len(next(iter(times.values()))) < calls:
        for k, fn in fns.items():
            for _ in range(block):
                t = time.perf_counter()
                fn()
                times[k].append(time.perf_counter() - t)
    return times


def _stats(ts: list[float]) -> dict[str, float]:
    ms = np.asarray(ts) * 1e3
    return {"median_ms": round(float(statistics.median(ms)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4)}


def _measure(
    eager: nn.Module, ts_path: Path, onnx_path: Path, kind: str, inputs: tuple, calls: int, warmup: int
) -> dict:
    ts, _ = load_torchscript(ts_path, expect=kind)
    ort = OnnxModule(onnx_path, expect=kind, threads=1)
    arrays = [t.numpy() for t in inputs]
    with torch.inference_mode():
        ref = eager(*inputs)
        diffs = {
            "torchscript": float((ts(*inputs) - ref).abs().max()),
            "onnxruntime": float(np.abs(ort.run(*arrays) - ref.numpy()).max()),
        }
        times = _time_blocks(
            {
                "eager": lambda: eager(*inputs),
                "torchscript": lambda: ts(*inputs),
                "onnxruntime": lambda: ort.run(*arrays),
            },
            calls,
            warmup,
        )
    return {**{k: _stats(v) for k, v in times.items()}, "max_abs_diff_from_eager": diffs}


def control_step(out: Path, calls: int, warmup: int) -> dict:
    torch.manual_seed(0)
    model = ControlStep().eval()
    example = (torch.zeros(1, 42), torch.zeros(1, 50, 42))
    export_torchscript(model, example, out / "control.pt", kind="control")
    export_onnx(model, example, out / "control.onnx", kind="control", output_name="action")
    g = torch.Generator().manual_seed(1)
    inputs = (torch.randn(1, 42, generator=g), torch.randn(1, 50, 42, generator=g))
    return _measure(model, out / "control.pt", out / "control.onnx", "control", inputs, calls, warmup)


def vision_step(width_mult: str, h: int, w: int, out: Path, calls: int, warmup: int) -> dict:
    torch.manual_seed(0)
    predictor = make_vision_predictor(width_mult, h, w, 50, VISION_TARGETS).eval()
    export_vision_torchscript(predictor, out / f"vision_{width_mult}.pt")
    export_vision_onnx(predictor, out / f"vision_{width_mult}.onnx")
    g = torch.Generator().manual_seed(1)
    inputs = (torch.randint(0, 256, (1, 3, h, w), dtype=torch.uint8, generator=g), torch.randn(1, 50, 6, generator=g))
    eager = inference_model(predictor, channels_last=True)
    return _measure(
        eager, out / f"vision_{width_mult}.pt", out / f"vision_{width_mult}.onnx", "vision", inputs, calls, warmup
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=400, help="timed calls per backend (control step: 10x)")
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--widths", nargs="+", default=["0.5", "1.0"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    import onnxruntime

    result = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "load_avg_before": [round(v, 2) for v in os.getloadavg()],
        },
        "settings": {
            "torch_threads": torch.get_num_threads(),
            "onnxruntime_intra_op_threads": 1,
            "batch": 1,
            "resolution": [args.height, args.width],
            "calls": args.calls,
            "control_calls": 10 * args.calls,
        },
        "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__},
        "targets_ms": TARGETS_MS,
    }
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        result["control_step"] = control_step(out, 10 * args.calls, 10 * args.warmup)
        print(f"control step: {result['control_step']}", flush=True)
        for wm in args.widths:
            key = f"vision_x{wm}"
            result[key] = vision_step(wm, args.height, args.width, out, args.calls, args.warmup)
            print(f"{key}: {result[key]}", flush=True)
    result["machine"]["load_avg_after"] = [round(v, 2) for v in os.getloadavg()]
    result["meets_targets"] = {
        k: {b: result[k][b]["median_ms"] <= t for b in ("eager", "torchscript", "onnxruntime")}
        for k, t in TARGETS_MS.items()
        if k in result
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
