"""Where a GPU env step waits on the host: torch's profiler over STEPS steps of ``LocomotionEnv`` under random
actions, the host synchronisations and device copies grouped by the Python lines that caused them.

    python tools/env_sync_profile.py --num-envs 4096 --steps 50

``benchmarks/env_throughput.py --profile`` gives the operators by time; this gives the call sites of the ones
that stall the host (``cudaStreamSynchronize``, ``cudaMemcpyAsync``, ``aten::item``/``_local_scalar_dense``),
the first thing to cut on a host-bound step.
"""

from __future__ import annotations

import argparse

WAITS = ("cudaStreamSynchronize", "cudaMemcpyAsync", "aten::_local_scalar_dense", "aten::nonzero", "aten::item")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--terrain", default="flat")
    p.add_argument("--device", default="cuda")
    args = p.parse_args(argv)

    import torch
    from torch.profiler import ProfilerActivity, profile

    from torchloco import keys
    from torchloco.envs import EnvConfig, make_env

    cfg = EnvConfig(num_envs=args.num_envs, device=args.device, terrain={"mix": {args.terrain: 1.0}})
    env = make_env(cfg, num_workers=1)  # in this process, where the profiler sees it
    spec = env.action_spec
    gen = torch.Generator(device=spec.device).manual_seed(0)

    def act(td):
        return td.set(keys.ACTION, 0.5 * torch.randn(spec.shape, device=spec.device, generator=gen))

    td = env.reset()
    for _ in range(20):  # past the graph recording and the first resets
        _, td = env.step_and_maybe_reset(act(td))
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if env.device.type == "cuda" else [])
    verbose = torch._C._profiler._ExperimentalConfig(verbose=True)  # Python frames on each operator
    with profile(activities=activities, with_stack=True, experimental_config=verbose) as prof:
        for _ in range(args.steps):
            _, td = env.step_and_maybe_reset(act(td))
    waits = [ev for ev in prof.key_averages(group_by_stack_n=6) if ev.key in WAITS]
    for ev in sorted(waits, key=lambda e: -e.count)[:30]:  # the most frequent call sites first
        stack = " <- ".join(ev.stack)
        print(f"{ev.count / args.steps:6.2f}/step {ev.key:28s} {ev.self_cpu_time_total / args.steps:8.1f} us  {stack}")
    env.close()


if __name__ == "__main__":
    main()
