"""What each z tells of e_t: the R^2 of a linear readout (ridge least squares, fit on 40 robots, scored on the
other 10) from the teacher's z, from each g_0's z, and from the proprio history itself, to each value of e_t
that moves along a stairs rollout, on one rollout of 50 robots x 800 steps (stairs up 10-17 cm, the first
g_0 driving, mean action).

    python experiments/adaptation_blind_stairs_cpu/latent_swap/readout_probe.py --seed 100 --g0 pretrained:blind_stairs_g0 CKPT ...

The history's readout bounds what a g_0 could put into z with a linear last layer: a value it tells well and
g_0's z tells badly is information g_0 reads and drops.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from latent_swap import stairs_env  # noqa: E402

from torchloco import keys  # noqa: E402

VALUES = {"contact FR": 0, "contact FL": 1, "contact RR": 2, "contact RL": 3, "vx": 20, "vy": 21, "yaw rate": 22}


def r2(x: torch.Tensor, y: torch.Tensor, train: torch.Tensor, ridge: float = 1e-4) -> float:
    """Held-out R^2 of a ridge readout ``x -> y`` fit on the rows ``train``, scored on the others."""
    x, y = x.double(), y.double()
    mu, sd = x[train].mean(0), x[train].std(0) + 1e-6
    x = torch.cat([(x - mu) / sd, torch.ones(len(x), 1, dtype=x.dtype)], 1)
    a = x[train].T @ x[train] + ridge * len(x) * torch.eye(x.shape[1], dtype=x.dtype)
    w = torch.linalg.solve(a, x[train].T @ y[train])
    res = y[~train] - x[~train] @ w
    return float(1 - res.pow(2).mean() / y[~train].var())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", default="pretrained:blind_stairs")
    p.add_argument("--g0", nargs="+", default=["pretrained:blind_stairs_g0"], help="deployable exports or checkpoints")
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--steps", type=int, default=800)
    a = p.parse_args()
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.trainers.teacher import load_teacher

    torch.set_num_threads(1)
    teacher = load_teacher(a.teacher)
    policies = [tensordict_policy(path).module for path in a.g0]
    env, _ = stairs_env(a.teacher, "stairs_up", a.seed, 50)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        ro = env.rollout(a.steps, policies[0], break_when_any_done=False).reshape(-1)
        z = teacher.models.encoder(ro.select(*teacher.models.encoder.in_keys).clone()).get(keys.LATENT_Z)
        hist = ro.get(keys.PROPRIO_HISTORY)
        zs = [adaptation_module(pol).eval().module(hist)[0] for pol in policies]
    env.close()
    e = ro.get(keys.EXTRINSICS)
    train = torch.arange(len(z)) < int(0.8 * len(z))  # rows are robot-major: the first 40 robots
    inputs = {"teacher z": z, **{f"z of {path}": zi for path, zi in zip(a.g0, zs)}, "history": hist.flatten(1)}
    print("held-out R^2 of a linear readout to each value of e_t (rollout driven by", a.g0[0] + ")")
    print(f"{'':>12s}" + "".join(f"{name:>12s}" for name in VALUES))
    for label, x in inputs.items():
        print(label)
        print(f"{'':>12s}" + "".join(f"{r2(x, e[:, i : i + 1], train):12.2f}" for i in VALUES.values()))


if __name__ == "__main__":
    main()
