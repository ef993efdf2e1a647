"""How far a blind policy's trunk pitches and sinks on flat ground: the margins to the flat rules
(pitch 0.2 rad, trunk height above the ground 0.24 m).

    python tools/pitch_trace.py POLICY [--vx 0.55] [--robots 100] [--steps 1200]

Runs ``--robots`` robots on flat ground at a fixed forward command (no slow commands, no turning,
randomised dynamics) under the policy's mean action, with the flat pitch rule relaxed to 0.8 rad
and the height rule to 0.10 m so that (nearly) every robot runs the whole time, and prints the
per-robot peak |pitch| (quantiles), the standard deviation of the pitch and how many robots would
have been stopped by the 0.2 rad rule; then the same for the trunk height: per-robot lowest height
(quantiles), the mean height and how many robots would have been stopped by the 0.24 m rule.
The first 100 steps (the start from standing) are left out, and so is everything after a robot's
episode ends on a rule that is not relaxed (body contact, roll): the statistics are of first
episodes only, and the count of robots that ended early is printed.
"""

from __future__ import annotations

import argparse

import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig
from torchloco.envs.locomotion import LocomotionEnv
from torchloco.eval.system import load_policy

SKIP = 100  # steps of the start from standing


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="exported policy.pt or a checkpoint")
    p.add_argument("--vx", type=float, default=0.55, help="forward command [m/s]")
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--steps", type=int, default=1200)
    p.add_argument("--limit", type=float, default=0.2, help="the pitch rule to compare with [rad]")
    p.add_argument("--min-height", type=float, default=0.24, help="the height rule to compare with [m]")
    a = p.parse_args()
    if a.steps <= SKIP:
        raise SystemExit(f"--steps {a.steps}; expected more than the {SKIP} start steps left out")
    policy = load_policy(a.policy)
    cfg = EnvConfig.from_mapping(
        dict(
            num_envs=a.robots,
            episode_length=a.steps + 1,
            **(policy.actuation or {}),
            terminations={"max_pitch_flat": 0.8, "min_height_flat": 0.10},
            commands={"slow_prob": 0.0, "vx": [a.vx, a.vx], "wz": [0.0, 0.0]},
        )
    )
    env = LocomotionEnv(cfg)
    td, pitch, height, live = env.reset(), [], [], []
    ended = torch.zeros(a.robots, dtype=torch.bool)
    with torch.no_grad():
        for _ in range(a.steps):
            td = env.step(policy.module(td))
            # a robot counts until its first episode ends: what follows is no longer the gait
            # (clone: the sim updates its state tensors in place, and .cpu() of a CPU tensor is no copy)
            ended |= td["next", keys.DONE].reshape(-1).cpu()
            live.append(~ended)
            pitch.append(env.sim.rpy[:, 1].clone().cpu())
            height.append(env.sim.base_pos[:, 2].clone().cpu())  # flat ground at z = 0
            td = td["next"]
    live, pitch, height = (torch.stack(x)[SKIP:] for x in (live, pitch, height))
    kept = live.any(0)  # robots still in their first episode after the start
    if not kept.any():
        raise SystemExit(f"every robot's episode ended within the first {SKIP} steps: nothing to trace")
    live, pitch, height = live[:, kept], pitch[:, kept], height[:, kept]
    early = int((~live[-1]).sum()) + a.robots - int(kept.sum())
    print(
        f"{early} of {a.robots} robots ended their episode early (body contact or roll: rules not relaxed); "
        f"their steps after that are left out"
    )
    peak = torch.where(live, pitch.abs(), 0.0).max(0).values
    q = peak.quantile(torch.tensor([0.1, 0.5, 0.9, 1.0]))
    print(
        f"vx {a.vx} m/s, {a.robots} robots, steps {SKIP}-{a.steps}: per-robot peak |pitch| "
        f"p10 {q[0]:.3f} / median {q[1]:.3f} / p90 {q[2]:.3f} / max {q[3]:.3f} rad; pitch mean {pitch[live].mean():+.3f}, "
        f"std {pitch[live].std():.3f} rad; {int((peak > a.limit).sum())} robots past {a.limit} rad "
        f"({float((pitch[live].abs() > a.limit).float().mean()):.2%} of robot-steps)"
    )
    low = torch.where(live, height, float("inf")).min(0).values
    q = low.quantile(torch.tensor([0.0, 0.1, 0.5, 0.9]))
    print(
        f"trunk height: per-robot lowest min {q[0]:.3f} / p10 {q[1]:.3f} / median {q[2]:.3f} / p90 {q[3]:.3f} m; "
        f"mean {height[live].mean():.3f}, std {height[live].std():.3f} m; {int((low < a.min_height).sum())} robots below "
        f"{a.min_height} m ({float((height[live] < a.min_height).float().mean()):.2%} of robot-steps)"
    )


if __name__ == "__main__":
    main()
