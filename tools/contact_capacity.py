"""Does the solver have room for every contact? Dropped-constraint share and speed against ``njmax``.

    python tools/contact_capacity.py POLICY [--kind stairs_up] [--robots 100] [--steps 400]
        [--njmax 64 96 128] [--nconmax 24] [--stair-height 0.10 0.17] [overrides...]

MuJoCo Warp keeps ``njmax`` constraint rows and ``nconmax`` contacts per world; beyond them it drops
rows (a contact then does not push back for that substep). For each ``njmax`` this runs ``--robots``
robots of a policy (mean action, randomised dynamics, episodes reset as they end) on the evaluation's
terrain of ``--kind`` and prints one JSON line: the share of robot-substeps in which something was
dropped, the share of robots that had such a substep, which capacities overflowed, and env steps/s
(on this process's device; Warp's CPU kernels use one thread). Trailing ``key=value`` arguments are
Hydra overrides of the env.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

WARMUP = 20  # control steps before counting and timing (the drop onto the terrain, graph capture)


def measure(
    policy, env_node: dict, kind: str, robots: int, steps: int, stair_height, njmax: int, nconmax: int, seed: int
) -> dict:
    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.config import EvalConfig, eval_env_config
    from torchloco.sim.contacts import overflow_names

    ev = EvalConfig(checkpoint="-", kinds=[kind], stair_height=list(stair_height) if kind != "flat" else None)
    cfg = eval_env_config({**env_node, "njmax": njmax, "nconmax": nconmax}, ev, robots)
    cfg.seed = seed
    env = LocomotionEnv(cfg)
    sim = env.sim
    td = env.reset()
    with torch.no_grad():
        for t in range(WARMUP + steps):
            if t == WARMUP:
                sim.clear_overflow()
                t0 = time.perf_counter()
            td = policy.module(td)
            _, td = env.step_and_maybe_reset(td)
    seconds = time.perf_counter() - t0
    bits = 0
    for b in sim.overflow_bits.tolist():
        bits |= int(b)
    return {
        "kind": kind,
        "njmax": sim.solver.mjw_data.njmax,
        "nconmax": nconmax,
        "robots": robots,
        "steps": steps,
        "dropped_share": sim.overflow_share(),
        "robots_affected": float((sim.overflow_substeps > 0).float().mean()),
        "overflowed": overflow_names(bits),
        "steps_per_s": steps * robots / seconds,
        "device": str(sim.device),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="exported policy.pt or a checkpoint")
    p.add_argument(
        "--kind", default="stairs_up", help="terrain kind of the stairs preset (stairs_up, stairs_down, flat)"
    )
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--steps", type=int, default=400, help="control steps counted, after a warm-up")
    p.add_argument("--njmax", type=int, nargs="+", default=[64, 96, 128])
    p.add_argument("--nconmax", type=int, default=24)
    p.add_argument("--stair-height", nargs=2, type=float, default=(0.10, 0.17), metavar=("LOW", "HIGH"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("overrides", nargs="*")
    a = p.parse_intermixed_args()
    from _policy_env import policy_and_env_node

    torch.set_num_threads(1)
    policy, env_node = policy_and_env_node(a.policy, a.overrides)
    for njmax in a.njmax:
        print(
            json.dumps(measure(policy, env_node, a.kind, a.robots, a.steps, a.stair_height, njmax, a.nconmax, a.seed)),
            flush=True,
        )


if __name__ == "__main__":
    main()
