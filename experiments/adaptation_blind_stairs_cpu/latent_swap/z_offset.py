"""The teacher on stairs up 10-17 cm with its privileged z shifted by a constant offset: does its head climb
differently when z carries the mean error of one g_0 or another (z_bias.py's "bias" line)?

    python experiments/adaptation_blind_stairs_cpu/latent_swap/z_offset.py --offset 0,-0.06,0.09,0.05,0.02,0.16,0.01,-0.06 --seed 100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))

from torchloco import keys  # noqa: E402


class Shifted(TensorDictModuleBase):
    """Privileged encoder, z + ``offset``, the teacher's head; the mean action."""

    def __init__(self, encoder, head, offset: torch.Tensor) -> None:
        super().__init__()
        self.encoder, self.head, self.offset = encoder, head, offset
        self.in_keys = sorted(set(encoder.in_keys) | set(head.in_keys), key=str)
        self.out_keys = [keys.ACTION]

    def forward(self, td):
        td = self.encoder(td)
        td.set(keys.LATENT_Z, td.get(keys.LATENT_Z) + self.offset)
        td = self.head(td)
        td.set(keys.ACTION, td.get(keys.LOC))
        return td


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", default="pretrained:blind_stairs")
    p.add_argument("--offset", required=True, help="eight comma-separated numbers, added to z")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=100)
    a = p.parse_args()
    offset = torch.tensor([float(v) for v in a.offset.split(",")])
    if offset.numel() != 8:
        p.error(f"--offset {a.offset!r}: expected 8 comma-separated numbers (z has 8 values)")
    from _policy_env import policy_and_env_node

    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.config import EvalConfig, eval_env_config
    from torchloco.eval.rollout import evaluate
    from torchloco.trainers.teacher import load_teacher

    torch.set_num_threads(1)
    teacher = load_teacher(a.teacher)
    _, node = policy_and_env_node(a.teacher, [])
    cfg = eval_env_config(node, EvalConfig(checkpoint=a.teacher, kinds=["stairs_up"], stair_height=[0.10, 0.17]), 50)
    cfg.seed = a.seed
    env = LocomotionEnv(cfg)
    policy = Shifted(teacher.models.encoder, teacher.models.head, offset).eval()
    per, _ = evaluate(env, policy, a.episodes, cfg.episode_length, env.sim.control_dt)
    print(f"z offset {a.offset} | stairs_up seed {a.seed}: success {per['success'].mean():.2f} ({a.episodes} episodes)")


if __name__ == "__main__":
    main()
