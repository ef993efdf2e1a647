"""Latency and training throughput of the CMS vision module g_i on the CPU.

    python benchmarks/vision_latency.py [--calls 200] [--height 240 --width 320]

Latency: one sample (batch 1: three stacked 240 x 320 frames + a 50-step IMU history), one thread,
median over ``--calls`` calls after warm-up, for each width and each inference variant:
``train_module`` (the module as trained, eval mode), ``+inference_mode``, ``+fused_bn``,
``+channels_last``, ``+jit`` (freeze + optimize_for_inference). Training throughput: forward +
backward + Adam step on batches of ``--batch`` samples with the default thread count; reported as
samples/s and frames/s (3 frames per sample). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import torch

from torchloco.modules.vision import count_parameters, fused_for_inference, inference_model, make_vision_predictor

TARGETS = [f"z_{i}" for i in range(8)] + ["gamma_t", "gamma_ahead"]


def _median_ms(fn, calls: int, warmup: int = 10) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(calls):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def latency(width_mult: str, h: int, w: int, calls: int) -> dict:
    torch.manual_seed(0)
    model = make_vision_predictor(width_mult, h, w, 50, TARGETS).eval()
    x = torch.randint(0, 256, (1, 3, h, w), dtype=torch.uint8)
    hist = torch.randn(1, 50, 6)
    out = {}
    with torch.no_grad():
        out["train_module"] = _median_ms(lambda: model(x, hist), calls)
    with torch.inference_mode():
        out["+inference_mode"] = _median_ms(lambda: model(x, hist), calls)
        fused = fused_for_inference(model)
        out["+fused_bn"] = _median_ms(lambda: fused(x, hist), calls)
        cl = inference_model(model, channels_last=True)
        out["+channels_last"] = _median_ms(lambda: cl(x, hist), calls)
    jit = inference_model(model, channels_last=True, jit=True)
    with torch.inference_mode():
        out["+jit"] = _median_ms(lambda: jit(x, hist), calls)
        ref = model(x, hist)
        err = max(float((m(x, hist) - ref).abs().max()) for m in (fused, cl, jit))
    return {
        "params": count_parameters(model),
        "latency_ms": {k: round(v, 3) for k, v in out.items()},
        "max_abs_diff": err,
    }


def throughput(width_mult: str, h: int, w: int, batch: int, steps: int) -> dict:
    torch.manual_seed(0)
    model = make_vision_predictor(width_mult, h, w, 50, TARGETS).train()
    opt = torch.optim.Adam(model.parameters(), lr=5e-3, weight_decay=5e-4)
    x = torch.randint(0, 256, (batch, 3, h, w), dtype=torch.uint8)
    hist = torch.randn(batch, 50, 6)
    y = torch.randn(batch, len(TARGETS))

    def step():
        opt.zero_grad(set_to_none=True)
        loss = torch.nn.functional.mse_loss(model(x, hist), y)
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    dt = time.perf_counter() - t
    sps = batch * steps / dt
    return {
        "samples_per_s": round(sps, 1),
        "frames_per_s": round(3 * sps, 1),
        "batch": batch,
        "threads": torch.get_num_threads(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--widths", nargs="+", default=["0.5", "1.0"])
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--train-steps", type=int, default=10)
    args = ap.parse_args()
    threads = torch.get_num_threads()
    result = {
        "resolution": [args.height, args.width],
        "calls": args.calls,
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
    }
    for wm in args.widths:
        torch.set_num_threads(1)
        lat = latency(wm, args.height, args.width, args.calls)
        torch.set_num_threads(threads)
        thr = throughput(wm, args.height, args.width, args.batch, args.train_steps)
        result[f"x{wm}"] = {**lat, "best_latency_ms": min(lat["latency_ms"].values()), "train": thr}
        print(f"x{wm}: {lat['params']} params, latency (ms, 1 thread) {lat['latency_ms']}, train {thr}", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
