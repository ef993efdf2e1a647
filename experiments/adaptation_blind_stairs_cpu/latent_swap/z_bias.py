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

from torchloco import keys  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", default="pretrained:blind_stairs")
    p.add_argument("--g0", nargs="+", default=["pretrained:blind_stairs_g0"], help="adaptation checkpoints or exports")
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--steps", type=int, default=400)
    a = p.parse_args()
    from _policy_env import policy_and_env_node
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.config import EvalConfig, eval_env_config
    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.trainers.teacher import load_teacher

    torch.set_num_threads(1)
    teacher = load_teacher(a.teacher)
    _, node = policy_and_env_node(a.teacher, [])
    cfg = eval_env_config(node, EvalConfig(checkpoint=a.teacher, kinds=["stairs_up"], stair_height=[0.10, 0.17]), 50)
    cfg.seed, cfg.proprio_history = a.seed, 50
    env = LocomotionEnv(cfg)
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
