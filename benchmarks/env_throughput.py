"""Environment throughput: env steps per second of LocomotionEnv under random actions, against the
bare simulation core at the same settings, so the env's own overhead is measured side by side.

    python benchmarks/env_throughput.py --num-envs 1024 --workers 2 --terrain flat --seconds 20

``--num-envs`` is the total, split over ``--workers`` processes (one batched env each). The last
line printed is one JSON object with ``env_steps_per_s``; ``sim_steps_per_s``, the rate of the physics
alone under the same actions, falls and resets (a second run in which each worker times its
``sim.step``; kept apart because on a GPU that timing waits for the device every step);
``overhead_fraction``, the share of that second run's wall time spent outside the physics
(observations, rewards, resets, TorchRL and inter-process transfer); and ``sim_standing_steps_per_s``, the bare core with standing
robots as in ``sim_throughput.py`` (random actions make falls and contacts, so physics costs more).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from sim_throughput import TERRAINS, run_newton  # noqa: E402


def run_env(args) -> dict:
    import torch

    torch.set_num_threads(1)
    from torchloco import keys
    from torchloco.envs import EnvConfig, make_env

    cfg = EnvConfig(
        num_envs=args.num_envs,
        device=args.device,
        terrain={"mix": TERRAINS[args.terrain]},
        physics_dt=args.dt,
        substeps=args.substeps,
        cuda_graph=not args.no_graph,
    )
    t0 = time.perf_counter()
    env = make_env(cfg, num_workers=args.workers)
    td = env.reset()
    spec = env.action_spec
    gen = torch.Generator(device=spec.device).manual_seed(0)

    def act(td):
        return td.set(keys.ACTION, 0.5 * torch.randn(spec.shape, device=spec.device, generator=gen))

    for _ in range(5):
        _, td = env.step_and_maybe_reset(act(td))
    setup = time.perf_counter() - t0
    base = env  # make_env without transforms: a LocomotionEnv or a ParallelEnv of them

    def run(seconds: float) -> tuple[int, float]:
        steps, start = 0, time.perf_counter()
        nonlocal td
        while time.perf_counter() - start < seconds:
            for _ in range(args.chunk):
                _, td = env.step_and_maybe_reset(act(td))
            steps += args.chunk
        if spec.device.type == "cuda":
            torch.cuda.synchronize()
        return steps, time.perf_counter() - start

    # 1) the env's rate, untouched by any timing; 2) a second run that times the physics inside each
    # step (on a GPU that waits for the device every step, so it is kept apart from the rate).
    steps, elapsed = run(args.seconds)
    physics0 = _physics_seconds(base, True)
    steps2, elapsed2 = run(max(1.0, args.seconds / 2))
    physics = _physics_seconds(base, False) - physics0
    if args.profile:
        _profile(env, act, td, args.profile)
    env.close()
    # Physics rate under the same actions, falls and resets; the rest of the second run's wall time
    # is the env's overhead (measured within one run: the physics cost drifts as robots fall).
    per_worker = physics / args.workers
    return {
        "env_steps_per_s": args.num_envs * steps / elapsed,
        "env_setup_s": setup,
        "sim_steps_per_s": args.num_envs * steps2 / per_worker,
        "overhead_fraction": 1.0 - per_worker / elapsed2,
        "timed_run_env_steps_per_s": args.num_envs * steps2 / elapsed2,
    }


WAITS = ("cudaStreamSynchronize", "cudaMemcpyAsync", "aten::_local_scalar_dense", "aten::nonzero", "aten::item")
"""Operators that stall the host (synchronisations, device copies): on a host-bound GPU step, the first to cut."""


def _profile(env, act, td, steps: int) -> None:
    """Where the wall time of ``steps`` env steps goes, by operator, then the call sites of the operators
    that stall the host (printed to stderr; with one worker, the env runs where the profiler sees it)."""
    import torch
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if env.device.type == "cuda" else [])
    verbose = torch._C._profiler._ExperimentalConfig(verbose=True)  # Python frames on each operator
    with profile(activities=activities, with_stack=True, experimental_config=verbose) as prof:
        for _ in range(steps):
            _, td = env.step_and_maybe_reset(act(td))
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25), file=sys.stderr)
    waits = [ev for ev in prof.key_averages(group_by_stack_n=6) if ev.key in WAITS]
    for ev in sorted(waits, key=lambda e: -e.count)[:30]:  # the most frequent call sites first
        where = " <- ".join(ev.stack)
        print(
            f"{ev.count / steps:6.2f}/step {ev.key:28s} {ev.self_cpu_time_total / steps:8.1f} us  {where}",
            file=sys.stderr,
        )


def _physics_seconds(env, enabled: bool) -> float:
    """Total physics seconds over the workers (each worker times its own ``sim.step``)."""
    out = env.time_physics(enabled)
    return float(sum(out)) if isinstance(out, list) else float(out)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=1024, help="robots in all")
    p.add_argument("--workers", type=int, default=1, help="env processes (one batched env each)")
    p.add_argument("--terrain", choices=sorted(TERRAINS), default="flat")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--dt", type=float, default=0.005)
    p.add_argument("--substeps", type=int, default=2)
    p.add_argument("--chunk", type=int, default=10)
    p.add_argument("--no-graph", action="store_true", help="run the env's per-step pass eagerly (no CUDA graph)")
    p.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="STEPS",
        help="afterwards, profile STEPS steps: by operator, then the call sites that stall the host (stderr)",
    )
    p.add_argument("--skip-sim", action="store_true", help="skip the standing-robot sim-only reference run")
    args = p.parse_args(argv)
    if args.num_envs % args.workers:
        p.error(f"--num-envs {args.num_envs} must be a multiple of --workers {args.workers}")
    result = {
        "settings": vars(args).copy(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": sys.version.split()[0]},
    }
    result.update(run_env(args))
    print(f"env: {result['env_steps_per_s']:.0f} steps/s", file=sys.stderr)
    if not args.skip_sim:
        sim_args = argparse.Namespace(
            num_worlds=args.num_envs // args.workers,
            processes=args.workers,
            terrain=args.terrain,
            device=args.device,
            seconds=args.seconds,
            dt=args.dt,
            substeps=args.substeps,
            chunk=args.chunk,
            no_contacts=False,
        )
        sim = run_newton(sim_args)
        result["sim_standing_steps_per_s"] = sim["control_steps_per_s"]
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
