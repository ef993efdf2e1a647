"""How g_0s' estimates of z differ on the teacher's own stairs rollout: per latent value, the mean error (bias)
and the RMS error of each g_0 against the privileged encoder's z, on one rollout of 50 robots x 400 steps
(stairs up 10-17 cm, the teacher driving, mean action).

    python experiments/adaptation_blind_stairs_cpu/latent_swap/z_bias.py --seed 100 --g0 pretrained:blind_stairs_g0 CKPT ...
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", default="pretrained:blind_stairs")
    p.add_argument("--g0", nargs="+", default=["pretrained:blind_stairs_g0"], help="adaptation checkpoints or exports")
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--steps", type=int, default=400)
    a = p.parse_args()
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.trainers.teacher import load_teacher

    torch.set_num_threads(1)
    teacher = load_teacher(a.teacher)
    env, _ = stairs_env(a.teacher, "stairs_up", a.seed, 50)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        ro = env.rollout(a.steps, teacher.models.policy, break_when_any_done=False).reshape(-1)
        z = teacher.models.encoder(ro.select(*teacher.models.encoder.in_keys).clone()).get(keys.LATENT_Z)
        print("teacher z, std per value:", " ".join(f"{v:5.2f}" for v in z.std(0).tolist()))
        for path in a.g0:
            pz, _ = adaptation_module(tensordict_policy(path).module).eval().module(ro.get(keys.PROPRIO_HISTORY))
            err = pz - z
            print(f"{path}\n  bias {' '.join(f'{v:5.2f}' for v in err.mean(0).tolist())}")
            print(
                f"  rmse {' '.join(f'{v:5.2f}' for v in err.pow(2).mean(0).sqrt().tolist())}  (MSE {err.pow(2).mean():.3f})"
            )
    env.close()


if __name__ == "__main__":
    main()
