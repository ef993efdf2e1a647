"""How far a blind policy's trunk pitches and sinks on flat ground: the margins to the flat rules
(pitch 0.2 rad, trunk height above the ground 0.24 m).

    python benchmarks/pitch_trace.py POLICY [--vx 0.55] [--robots 100] [--steps 1200]

Runs ``--robots`` robots on flat ground at a fixed forward command (no slow commands, no turning,
randomised dynamics) under the policy's mean action, with the flat pitch rule relaxed to 0.8 rad
and the height rule to 0.10 m so that (nearly) every robot runs the whole time, and prints the
per-robot peak |pitch| (quantiles), the standard deviation of the pitch and how many robots would
have been stopped by the 0.2 rad rule; then the same for the trunk height: per-robot lowest height
(quantiles), the mean height and how many robots would have been stopped by the 0.24 m rule.
The first 100 steps (the start from standing) are left out.
"""

from __future__ import annotations

import argparse

import torch

from torchloco.envs.config import EnvConfig
from torchloco.envs.locomotion import LocomotionEnv
from torchloco.eval.run import load_policy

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
    cfg = EnvConfig.from_mapping(dict(
        num_envs=a.robots, episode_length=a.steps + 1, **(policy.actuation or {}), terminations={"max_pitch_flat": 0.8, "min_height_flat": 0.10},
        commands={"slow_prob": 0.0, "vx": [a.vx, a.vx], "wz": [0.0, 0.0]}))
    env = LocomotionEnv(cfg)
    td, pitch, height = env.reset(), [], []
    with torch.no_grad():
        for _ in range(a.steps):
            td = env.step(policy.module(td))
            pitch.append(env.sim.rpy[:, 1].clone())
            height.append(env.sim.base_pos[:, 2].clone())  # flat ground at z = 0
            td = td["next"]
    pitch, height = torch.stack(pitch)[SKIP:], torch.stack(height)[SKIP:]
    peak = pitch.abs().max(0).values
    q = peak.quantile(torch.tensor([0.1, 0.5, 0.9, 1.0]))
    print(f"vx {a.vx} m/s, {a.robots} robots, steps {SKIP}-{a.steps}: per-robot peak |pitch| "
          f"p10 {q[0]:.3f} / median {q[1]:.3f} / p90 {q[2]:.3f} / max {q[3]:.3f} rad; pitch mean {pitch.mean():+.3f}, "
          f"std {pitch.std():.3f} rad; {int((peak > a.limit).sum())} robots past {a.limit} rad "
          f"({float((pitch.abs() > a.limit).float().mean()):.2%} of robot-steps)")
    low = height.min(0).values
    q = low.quantile(torch.tensor([0.0, 0.1, 0.5, 0.9]))
    print(f"trunk height: per-robot lowest min {q[0]:.3f} / p10 {q[1]:.3f} / median {q[2]:.3f} / p90 {q[3]:.3f} m; "
          f"mean {height.mean():.3f}, std {height.std():.3f} m; {int((low < a.min_height).sum())} robots below "
          f"{a.min_height} m ({float((height < a.min_height).float().mean()):.2%} of robot-steps)")


if __name__ == "__main__":
    main()
