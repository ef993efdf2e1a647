"""Collection throughput: env steps per second of the whole collection, ``ParallelEnv`` workers behind
one collector (``train.collector=local``) against K remote Ray collectors (``train.collector=ray``),
measured side by side in one run.

    python benchmarks/collector_throughput.py --backend parallel ray --collectors 2 --seconds 60

Both backends run what the PPO trainer runs: the real ``LocomotionEnv`` (``--num-envs`` robots in all,
split over ``--collectors`` env processes or Ray collectors), the blind policy of ``conf/model/released``
sampling actions, ``--steps`` steps per env per batch, and the policy's weights pushed after every batch.
Both are built first and then measured in alternating rounds (``--rounds``), so that load from other
processes on a shared machine falls on both alike. A rate counts batch frames over the wall time of
those iterations (collection and weight push; no PPO update).

The last line printed is one JSON object: ``steps_per_s`` per backend, ``ray_over_parallel`` (with
both), and ``ray_bytes_per_iteration`` (weights to every collector and the batch back, from the
tensors themselves).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

BACKENDS = ("parallel", "ray")


def build(backend: str, args, policy):
    from torchloco.trainers.collection import EnvFns, LocalCollection
    from torchloco.trainers.ray_collection import RayCollection, ray_config

    env_cfg = {"num_envs": args.num_envs, "device": "cpu", "seed": 0, "terrain": {"mix": {"flat": 1.0}}}
    if backend == "parallel":
        col = LocalCollection(EnvFns.from_module("torchloco.envs.make"), env_cfg, _cpu(), args.collectors, seed=0)
    else:
        cfg = ray_config({"address": args.address, "num_collectors": args.collectors})
        col = RayCollection("torchloco.envs.make", env_cfg, cfg, seed=0, learner_device=_cpu(), log_fn=lambda s: None)
    col.open(policy, args.steps)
    col.start()
    return col


def _cpu():
    import torch

    return torch.device("cpu")


def measure(col, seconds: float, it=None) -> tuple[float, int, object]:
    """Iterate for about ``seconds`` (at least one batch); returns (steps/s, frames, the iterator)."""
    it = it if it is not None else iter(col)
    frames, start = 0, time.perf_counter()
    while True:
        batch = next(it)
        col.update_policy_weights()
        frames += batch.numel()
        if time.perf_counter() - start >= seconds:
            break
    return frames / (time.perf_counter() - start), frames, it


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    ap.add_argument("--collectors", type=int, default=2, help="env processes (parallel) or Ray collectors (ray)")
    ap.add_argument(
        "--num-envs", type=int, default=512, help="robots in all, split over the collectors (blind_flat_cpu: 512)"
    )
    ap.add_argument("--steps", type=int, default=24, help="steps per env per batch (blind_flat_cpu: 24)")
    ap.add_argument("--seconds", type=float, default=60.0, help="measured seconds per backend, over all rounds")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--address", default="local", help="train.ray.address for the ray backend")
    args = ap.parse_args()
    if args.collectors < 1 or args.num_envs % args.collectors:
        raise SystemExit(f"--num-envs {args.num_envs} must split over --collectors {args.collectors} (>= 1)")

    import torch

    torch.set_num_threads(1)
    from hydra import compose, initialize_config_dir

    from torchloco.modules import make_models

    conf = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "conf")
    with initialize_config_dir(conf, version_base="1.3"):
        model_cfg = compose("config", overrides=["+stage=blind"]).model
    policy = make_models(model_cfg).policy

    cols, its, t_build = {}, {}, {}
    result: dict = {
        "backends": args.backend,
        "collectors": args.collectors,
        "num_envs": args.num_envs,
        "steps_per_env": args.steps,
        "frames_per_batch": args.num_envs * args.steps,
        "rounds": args.rounds,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    try:
        for b in args.backend:
            t0 = time.perf_counter()
            cols[b] = build(b, args, policy)
            _, _, its[b] = measure(cols[b], 0.0)  # warm-up: kernels, first resets
            t_build[b] = time.perf_counter() - t0
            print(f"[{b}] built and warmed up in {t_build[b]:.1f} s", flush=True)
        rates: dict[str, list[float]] = {b: [] for b in args.backend}
        for r in range(args.rounds):
            for b in args.backend:
                rate, frames, its[b] = measure(cols[b], args.seconds / args.rounds, its[b])
                rates[b].append(rate)
                print(f"[{b}] round {r + 1}: {rate:,.0f} env steps/s ({frames} frames)", flush=True)
        for b in args.backend:
            result[f"{b}_steps_per_s"] = sum(rates[b]) / len(rates[b])
            result[f"{b}_rounds_steps_per_s"] = [round(x, 1) for x in rates[b]]
            result[f"{b}_setup_s"] = round(t_build[b], 1)
        if set(BACKENDS) <= set(args.backend):
            result["ray_over_parallel"] = result["ray_steps_per_s"] / result["parallel_steps_per_s"]
        if "ray" in cols:
            from torchloco.trainers.ray_collection import traffic_per_iteration

            batch = next(its["ray"])
            result["ray_bytes_per_iteration"] = traffic_per_iteration(policy, batch, args.collectors)
    finally:
        for col in cols.values():
            col.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
