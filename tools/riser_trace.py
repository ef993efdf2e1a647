"""What a blind policy does at the first riser of a staircase up: feet, trunk and contacts over time.

    python tools/riser_trace.py POLICY [--height 0.10] [--robots 16] [--steps 400] [--noise 0.0]

Runs ``--robots`` robots on up-stairs with ``--height`` risers (0.4 m treads, randomisation off,
no slow commands) under the policy's mean action (plus Gaussian noise of ``--noise`` per unit
action, to mimic training), prints every 10th step of the first robots (trunk x/z, yaw, pitch and
each foot's x, z, ``*`` = in contact; feet FL FR RL RR), per robot, the highest a front foot
rose and the furthest the trunk got, and which links touched when episodes ended on a body
contact. The first riser stands at x = 0.8 m (``terrain.first_step``).
"""

from __future__ import annotations

import argparse

import torch

from torchloco import keys
from torchloco.envs.config import EnvConfig
from torchloco.envs.locomotion import LocomotionEnv
from torchloco.eval.system import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="exported policy.pt or a checkpoint")
    p.add_argument("--height", type=float, default=0.10, help="riser height [m]")
    p.add_argument("--robots", type=int, default=16)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--noise", type=float, default=0.0, help="action noise std (training's floor: 0.2)")
    p.add_argument("--show", type=int, default=2, help="robots to print step by step")
    a = p.parse_args()
    if not 0 < a.height < 0.3:
        raise SystemExit(f"--height {a.height}; expected a riser in (0, 0.3) m")
    policy = load_policy(a.policy)
    cfg = EnvConfig.from_mapping(
        dict(
            num_envs=a.robots,
            **(policy.actuation or {}),
            randomization={"enabled": False},
            commands={"slow_prob": 0.0},
            terrain={
                "mix": {"stairs_up": 1.0},
                "step_height": [a.height, a.height],
                "step_lengths": [0.4],
                "chamfer": 0.0,
            },
        )
    )
    env = LocomotionEnv(cfg)
    sim, td = env.sim, env.reset()
    trace = []
    ending_links = torch.zeros(len(sim.contact_link_names), dtype=torch.long)
    alive = torch.ones(a.robots, dtype=torch.bool)
    torch.manual_seed(0)
    with torch.no_grad():
        for _ in range(a.steps):
            td = policy.module(td)
            if a.noise > 0:
                td.set(keys.ACTION, td.get(keys.ACTION) + a.noise * torch.randn_like(td.get(keys.ACTION)))
            td = env.step(td)
            ending = alive & td["next", "done"].squeeze(-1) & sim.body_contact
            ending_links += sim.body_contact_links[ending].long().sum(0).cpu()
            trace.append(
                (sim.foot_pos.clone(), sim.foot_contact.clone(), sim.rpy.clone(), sim.base_pos.clone(), alive.clone())
            )
            alive &= ~td["next", "done"].squeeze(-1)
            td = td["next"]
    feet, contact, rpy, base, live = (torch.stack(x) for x in zip(*trace))
    for w in range(min(a.show, a.robots)):
        print(f"--- robot {w}")
        for t in range(0, a.steps, 10):
            if not live[t, w]:
                print(f"  episode over at step {t}")
                break
            f = feet[t, w]
            print(
                f"  t{t:4d} trunk x {base[t, w, 0]:.2f} z {base[t, w, 2]:.2f} yaw {rpy[t, w, 2]:+.2f} pitch {rpy[t, w, 1]:+.2f} | "
                + " ".join(f"{f[i, 0]:.2f},{f[i, 2]:.3f}{'*' if contact[t, w, i] else ' '}" for i in range(4))
            )
    for w in range(a.robots):
        m = live[:, w]
        print(
            f"robot {w:2d}: highest front foot {float(feet[m, w, :2, 2].max()):.3f} m, "
            f"furthest trunk x {float(base[m, w, 0].max()):.2f} m, {int(m.sum())} steps alive"
        )
    touched = {n: int(c) for n, c in zip(sim.contact_link_names, ending_links) if c > 0}
    print(f"links touching when an episode ended on a body contact: {touched or 'none'}")


if __name__ == "__main__":
    main()
