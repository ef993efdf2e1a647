"""Soak: many env steps of random and extreme actions on every terrain kind with randomisation on, counting
what must not happen.

    python benchmarks/soak.py --steps 10_000_000 --workers 2 --num-envs 512 --max-minutes 27

Each of ``--workers`` processes steps one :class:`LocomotionEnv` of ``--num-envs`` robots (the training
path: ``step_and_maybe_reset``, TorchRL's resets) until the processes together reach ``--steps`` env steps
or ``--max-minutes`` pass. Every ``--mode-every`` steps each robot draws one of the action modes:
Gaussian (sigma 1), bang-bang (random +-1 per joint and step), chatter (+-1 flipping every step),
saturated (a constant +-1 per joint, pressing joints into their stops) and garbage (values of +-1e6,
NaN and inf, which the env must clip). Pushes, command resampling and domain randomisation run as in
training.

Counted: ``exploded`` (robot-steps flagged ``log/exploded``: each is terminated and reset),
``exploded_twice`` (flagged on two steps in a row: the reset did not bring it back; must be 0),
``non_finite_values`` (NaN / inf in any float the env handed out, after a step or a reset: must be 0),
``overflow_robot_substeps`` (robot-substeps in which the solver dropped contacts or constraint rows),
and each process's resident memory after a warm-up and at the end (``rss_growth``: must stay below
5%). The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time

MIX = {"flat": 1.0, "stairs_up": 1.0, "stairs_down": 1.0, "incline_up": 1.0, "incline_down": 1.0, "rough": 1.0}
MODES = ("gaussian", "bang_bang", "chatter", "saturated", "garbage")


def rss_mb() -> float:
    """This process's resident set size [MiB] (``VmRSS``)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.machine()


def actions(mode, sign, step: int, gen):
    """Actions ``[N, J]`` for per-robot ``mode`` indices (``MODES``) and a fixed per-robot ``sign`` pattern."""
    import torch

    n, j = sign.shape
    out = torch.randn(n, j, generator=gen)  # gaussian
    rand_sign = torch.randint(0, 2, (n, j), generator=gen).float() * 2 - 1
    out = torch.where((mode == 1)[:, None], rand_sign, out)
    out = torch.where((mode == 2)[:, None], sign * (1.0 if step % 2 else -1.0), out)
    out = torch.where((mode == 3)[:, None], sign, out)
    garbage = torch.tensor([1e6, -1e6, float("nan"), float("inf"), float("-inf")])[
        torch.randint(0, 5, (n, j), generator=gen)
    ]
    return torch.where((mode == 4)[:, None], garbage, out)


def count_non_finite(td, skip=("action",)) -> int:
    """NaN / inf values among ``td``'s floats; ``skip``: the action, our own (garbage) input carried over."""
    import torch

    return sum(
        int((~torch.isfinite(v)).sum()) for k, v in td.items(True, True) if v.is_floating_point() and k not in skip
    )


def worker(rank: int, args, deadline: float, queue) -> None:
    import torch

    torch.set_num_threads(1)
    from torchloco import keys
    from torchloco.envs.config import EnvConfig
    from torchloco.envs.locomotion import LocomotionEnv

    t0 = time.perf_counter()
    cfg = EnvConfig(
        num_envs=args.num_envs,
        seed=args.seed + rank,
        terrain={"mix": MIX},
        episode_id_offset=rank,
        episode_id_stride=args.workers,
    )
    env = LocomotionEnv(cfg)
    n, j = args.num_envs, env.num_joints
    gen = torch.Generator().manual_seed(1000 + args.seed + rank)
    td = env.reset()
    stats = {
        "rank": rank,
        "env_build_s": time.perf_counter() - t0,
        "exploded": 0,
        "exploded_twice": 0,
        "non_finite_values": 0,
        "terminated": 0,
        "overflow_robot_substeps": 0.0,
        "steps": 0,
        "mode_steps": {m: 0 for m in MODES},
    }
    mode = torch.zeros(n, dtype=torch.long)
    sign = torch.ones(n, j)
    per_worker = args.steps // (args.workers * n)
    rss_samples = []
    since_overflow = 0
    t_start = None
    last_boom = torch.zeros(n, dtype=torch.bool)
    for step in range(per_worker + args.warmup):
        if step == args.warmup:  # the allocator, Warp and TorchRL caches are filled: memory from here on
            env.take_physics_overflow()
            since_overflow = 0
            stats["rss_start_mb"] = rss_mb()
            t_start = time.perf_counter()
        if step % args.mode_every == 0:
            mode = torch.randint(0, len(MODES), (n,), generator=gen)
            sign = torch.randint(0, 2, (n, j), generator=gen).float() * 2 - 1
        td.set(keys.ACTION, actions(mode, sign, step, gen))
        out, td = env.step_and_maybe_reset(td)
        since_overflow += 1
        if step < args.warmup:
            continue
        nxt = out["next"]
        stats["non_finite_values"] += count_non_finite(nxt) + count_non_finite(td)
        boom = nxt[keys.EXPLODED].reshape(n)
        stats["exploded"] += int(boom.sum())
        stats["exploded_twice"] += int((boom & last_boom).sum())  # a reset that did not bring the world back
        last_boom = boom
        stats["terminated"] += int(nxt[keys.TERMINATED].sum())
        stats["steps"] += n
        for i, m in enumerate(MODES):
            stats["mode_steps"][m] += int((mode == i).sum())
        if since_overflow >= 100:
            stats["overflow_robot_substeps"] += env.take_physics_overflow() * n * cfg.substeps * since_overflow
            since_overflow = 0
        if step % 1000 == 0:
            rss_samples.append(rss_mb())
        if time.perf_counter() > deadline:
            stats["stopped_by"] = "max_minutes"
            break
    else:
        stats["stopped_by"] = "steps"
    stats["overflow_robot_substeps"] += env.take_physics_overflow() * n * cfg.substeps * since_overflow
    stats["seconds"] = time.perf_counter() - (t_start or time.perf_counter())
    stats["rss_end_mb"] = rss_mb()
    stats["rss_max_mb"] = max(rss_samples + [stats["rss_end_mb"]])
    stats["rss_growth"] = stats["rss_end_mb"] / stats["rss_start_mb"] - 1.0
    stats["terrain_kinds"] = sorted(set(env.terrain_kinds()))
    stats["substeps"] = cfg.substeps
    env.close()
    queue.put(stats)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=float, default=10_000_000, help="env steps in all (robot-steps, all workers)")
    p.add_argument("--workers", type=int, default=2, help="processes, one env each (one per core)")
    p.add_argument("--num-envs", type=int, default=512, help="robots per process")
    p.add_argument(
        "--max-minutes", type=float, default=None, help="stop the stepping after this long (then fewer steps)"
    )
    p.add_argument("--mode-every", type=int, default=50, help="control steps between two draws of the action modes")
    p.add_argument("--warmup", type=int, default=200, help="control steps before counting and the first memory reading")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    args.steps = int(args.steps)
    t0 = time.time()
    deadline = time.perf_counter() + (args.max_minutes * 60 if args.max_minutes else float("inf"))
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=worker, args=(r, args, deadline, queue)) for r in range(args.workers)]
    for proc in procs:
        proc.start()
    results = sorted((queue.get() for _ in procs), key=lambda s: s["rank"])
    for proc in procs:
        proc.join()
    total = {
        k: sum(r[k] for r in results)
        for k in ("steps", "exploded", "exploded_twice", "non_finite_values", "terminated", "overflow_robot_substeps")
    }
    seconds = max(r["seconds"] for r in results)
    summary = {
        "benchmark": "soak",
        **total,
        "steps_asked": args.steps,
        "stopped_by": sorted({r["stopped_by"] for r in results}),
        "exploded_per_million_steps": 1e6 * total["exploded"] / max(total["steps"], 1),
        "overflow_share": total["overflow_robot_substeps"] / max(total["steps"] * results[0]["substeps"], 1),
        "rss_start_mb": [round(r["rss_start_mb"], 1) for r in results],
        "rss_end_mb": [round(r["rss_end_mb"], 1) for r in results],
        "rss_max_mb": [round(r["rss_max_mb"], 1) for r in results],
        "rss_growth_max": max(r["rss_growth"] for r in results),
        "stepping_s": seconds,
        "env_steps_per_s": total["steps"] / max(seconds, 1e-9),
        "wall_s": time.time() - t0,
        "mode_steps": {m: sum(r["mode_steps"][m] for r in results) for m in MODES},
        "terrain_kinds": results[0]["terrain_kinds"],
        "settings": {
            "workers": args.workers,
            "num_envs_per_worker": args.num_envs,
            "mix": MIX,
            "randomization": True,
            "mode_every": args.mode_every,
            "warmup_steps": args.warmup,
            "seed": args.seed,
            "max_minutes": args.max_minutes,
        },
        "machine": {"cpu_count": os.cpu_count(), "cpu": cpu_name(), "python": platform.python_version()},
    }
    ok = summary["non_finite_values"] == 0 and summary["exploded_twice"] == 0 and summary["rss_growth_max"] <= 0.05
    summary["passed"] = ok
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
