"""Why stairs episodes end on the yaw rule: heading, yaw-rate command and yaw rate over time.

    python tools/yaw_trace.py POLICY [--robots 100] [--stair-height 0.10 0.17] [--seed 0] [overrides...]

Runs ``--robots`` robots on the evaluation's up-stairs (``conf/terrain/stairs.yaml``, risers in
``--stair-height``, randomised dynamics, mean action, the heading-holding yaw-rate command
``wz = clip(-gain * yaw, stairs_wz)``) for one episode each and prints, for the episodes that the
yaw rule (|yaw| > 0.5 rad on stairs) ended: when (step, trunk x, height gained), the yaw 2 s, 1 s and
0.5 s before, the mean commanded and measured yaw rates over the last second, and how fast yaw grew.
For the other episodes it prints the same tracking figures, to compare. Trailing ``key=value``
arguments are Hydra overrides of the env (e.g. ``env.commands.stairs_wz=[-0.5,0.5]``).
"""

from __future__ import annotations

import argparse

import torch

from torchloco import keys


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="exported policy.pt or a checkpoint")
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--stair-height", nargs=2, type=float, default=(0.10, 0.17), metavar=("LOW", "HIGH"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--kind", default="stairs_up", help="terrain kind of the stairs preset (stairs_up, stairs_down)")
    p.add_argument("overrides", nargs="*")
    a = p.parse_intermixed_args()
    from _policy_env import policy_and_env_node
    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.config import EvalConfig, eval_env_config
    from torchloco.sim.config import TERRAIN_KINDS

    torch.set_num_threads(1)
    policy, env_node = policy_and_env_node(a.policy, a.overrides)
    ev = EvalConfig(checkpoint=a.policy, kinds=[a.kind], stair_height=list(a.stair_height))
    env_cfg = eval_env_config(env_node, ev, a.robots)
    env_cfg.seed = a.seed
    env = LocomotionEnv(env_cfg)
    sim, n, steps = env.sim, a.robots, env_cfg.episode_length
    dt = sim.control_dt
    yaw = torch.zeros(steps, n)
    wz_cmd, wz = torch.zeros(steps, n), torch.zeros(steps, n)
    height, x = torch.zeros(steps, n), torch.zeros(steps, n)
    end = torch.full((n,), steps, dtype=torch.long)
    cause = torch.zeros(n, dtype=torch.long)
    alive = torch.ones(n, dtype=torch.bool)
    td = env.reset()
    with torch.no_grad():
        for t in range(steps):
            td = policy.module(td)
            td = env.step(td)
            nxt = td["next"]
            yaw[t], wz[t] = sim.rpy[:, 2], sim.base_ang_vel_b[:, 2]
            wz_cmd[t] = nxt[keys.COMMAND][:, 2]
            height[t], x[t] = nxt[keys.TERRAIN_HEIGHT].reshape(n), sim.base_pos[:, 0]
            done = nxt[keys.DONE].reshape(n) & alive
            end[done] = t
            tc = nxt.get(keys.TERMINATION_CAUSE, None)
            if tc is not None:
                cause[done] = tc.reshape(n)[done].long()
            alive &= ~done
            if not alive.any():
                break
            td = nxt
    yaw_bit = 1 << list(keys.TERMINATION_CAUSES).index("yaw")
    fell = cause > 0  # an episode that ran its full length ends with done too, with no cause
    by_yaw = (cause & yaw_bit) > 0
    sec = int(round(1.0 / dt))

    def report(sel: torch.Tensor, name: str) -> None:
        ids = sel.nonzero().flatten().tolist()
        if not ids:
            print(f"{name}: none")
            return
        rows = []
        for i in ids:
            e = int(min(end[i], steps - 1))
            lo = max(0, e - sec)
            back = lambda s: float(yaw[max(0, e - s), i])  # noqa: E731
            rows.append(
                (
                    e,
                    float(x[e, i]),
                    float(height[e, i] - height[0, i]),
                    back(2 * sec),
                    back(sec),
                    back(sec // 2),
                    float(yaw[e, i]),
                    float(wz_cmd[lo : e + 1, i].mean()),
                    float(wz[lo : e + 1, i].mean()),
                )
            )
        r = torch.tensor(rows)
        m = r.mean(0)
        print(
            f"{name}: {len(ids)} episodes; mean: step {m[0]:.0f}, trunk x {m[1]:.2f} m, height {m[2]:+.3f} m; "
            f"yaw 2 s / 1 s / 0.5 s before the end and at it {m[3]:+.2f} / {m[4]:+.2f} / {m[5]:+.2f} / {m[6]:+.2f} rad "
            f"(signed); over the last second: commanded yaw rate {m[7]:+.3f}, measured {m[8]:+.3f} rad/s"
        )
        s = torch.sign(r[:, 6]).clamp(min=-1, max=1)
        s[s == 0] = 1
        print(
            f"  in the direction of the final yaw: |yaw| 1 s before {float((r[:, 4] * s).mean()):.2f} rad, at the end "
            f"{float((r[:, 6] * s).mean()):.2f}; commanded {float((r[:, 7] * s).mean()):+.3f}, measured "
            f"{float((r[:, 8] * s).mean()):+.3f} rad/s (a negative command steers back)"
        )

    if a.kind not in TERRAIN_KINDS or set(env.terrain_kinds()) != {a.kind}:
        raise SystemExit(f"--kind {a.kind!r}; expected one of {TERRAIN_KINDS}")
    print(
        f"{n} robots, {a.kind} {a.stair_height[0]:.2f}-{a.stair_height[1]:.2f} m, heading gain "
        f"{env_cfg.commands.stairs_heading_gain}, stairs_wz {env_cfg.commands.stairs_wz}"
    )
    print(
        f"ended by the yaw rule: {int(by_yaw.sum())}, by another rule: {int((fell & ~by_yaw).sum())}, "
        f"survived: {int((~fell).sum())}"
    )
    report(by_yaw, "yaw rule")
    report(fell & ~by_yaw, "other falls")
    report(~fell, "survivors")
    # yaw-rate tracking on the stairs while alive: how well the policy follows the command
    live = torch.arange(steps)[:, None] <= end[None, :]
    err = (wz - wz_cmd)[live]
    print(
        f"yaw-rate tracking while alive: mean |wz - wz_cmd| {float(err.abs().mean()):.3f} rad/s, "
        f"mean |wz_cmd| {float(wz_cmd[live].abs().mean()):.3f}, share of steps with the command at its limit "
        f"{float((wz_cmd[live].abs() >= max(abs(v) for v in env_cfg.commands.stairs_wz) - 1e-6).float().mean()):.2f}"
    )


if __name__ == "__main__":
    main()
