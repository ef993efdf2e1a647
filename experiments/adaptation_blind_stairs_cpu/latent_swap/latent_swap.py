"""Which of g_0's estimates costs the blind teacher its climb: the teacher on stairs 10-17 cm with each latent
taken from the privileged encoder or from g_0, and with parts of e_t replaced by their mean.

    python experiments/adaptation_blind_stairs_cpu/latent_swap/latent_swap.py --from-g0 z --seed 0
    python experiments/adaptation_blind_stairs_cpu/latent_swap/latent_swap.py --mean-part contact --seed 0
    python experiments/adaptation_blind_stairs_cpu/latent_swap/latent_swap.py --z-offset=0,0,0.1,0,0,0.16,0,0 --seed 100
    python experiments/adaptation_blind_stairs_cpu/latent_swap/latent_swap.py --from-g0 z gamma_t --teacher-along wz --seed 0

--from-g0 names the latents g_0 supplies (z, gamma_t, both or none); --mean-part replaces one part of e_t
(contact, payload_com, motor, friction, vel, vx, vy, wz, vx_vy) by its mean over the teacher's own stairs rollouts (MEANS,
50 robots x 400 steps, seed 5) before mu encodes it; --z-offset adds a constant to the z the head reads (the mean
error of one g_0 or another, z_bias.py's "bias" line); --teacher-along gives g_0's z the teacher's value along the
directions of z that a linear readout to those parts of e_t uses (fit on the teacher's own rollouts, as MEANS), g_0's
value elsewhere: the deployed policy as if g_0 estimated just those parts as well as the teacher's z holds them
(wz: what a gyro in g_0's input could give). Prints one line: the success and fall rates over
100 episodes (recipes/evaluate.py's metrics, mean action, randomised dynamics).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))

from torchloco import keys  # noqa: E402

E, V = keys.EXTRINSICS_PARTS, keys.BASE_VELOCITY_VALUES
PARTS = {  # the script's short names for the parts of e_t (keys.py says where each lies)
    "contact": E["contacts"],
    "payload_com": E["payload_com"],
    "motor": E["motor_strength"],
    "friction": E["friction"],
    "vel": E["base_velocity"],
    "vx": V["vx"],
    "vy": V["vy"],
    "wz": V["yaw_rate"],
    "vx_vy": (V["vx"][0], V["vy"][1]),  # the yaw rate kept: what an IMU's gyro would give g_0
}
MEANS = [0.5846, 0.4907, 0.5008, 0.5724, 0.6855, -0.0003, -0.0015, 0.9998, 0.9988, 0.9974, 0.9962, 0.9989,
         0.9972, 0.9987, 1.0036, 0.9929, 0.9943, 1.0043, 0.9979, 1.1398, 0.3108, -0.0032, 0.0108]  # fmt: skip


class Mixed(TensorDictModuleBase):
    """Privileged encoder, then g_0; the head reads g_0's value of the latents in ``from_g0``, and ``z`` plus
    ``z_offset``."""

    def __init__(
        self, encoder, g0, head, from_g0: list[str], part: tuple[int, int] | None, z_offset=None, along=None
    ) -> None:
        super().__init__()
        self.encoder, self.g0, self.head, self.from_g0, self.part = encoder, g0, head, from_g0, part
        self.z_offset = z_offset
        self.along = along  # [8, 8] projection onto the directions of z the teacher's value is kept along
        self.in_keys = sorted(set(encoder.in_keys) | set(g0.in_keys) | set(head.in_keys), key=str)
        self.out_keys = [keys.ACTION]

    def forward(self, td):
        if self.part is not None:
            e = td.get(keys.EXTRINSICS).clone()
            e[..., self.part[0] : self.part[1]] = torch.tensor(MEANS[self.part[0] : self.part[1]], dtype=e.dtype)
            td.set(keys.EXTRINSICS, e)
        td = self.encoder(td)
        priv = {k: td.get(k).clone() for k in (keys.LATENT_Z, keys.LATENT_GAMMA_NOW)}
        td = self.g0(td)
        for k, v in priv.items():
            if k[1] not in self.from_g0:
                td.set(k, v)
        if self.along is not None:
            z = td.get(keys.LATENT_Z)
            td.set(keys.LATENT_Z, z + (priv[keys.LATENT_Z] - z) @ self.along)
        if self.z_offset is not None:
            td.set(keys.LATENT_Z, td.get(keys.LATENT_Z) + self.z_offset)
        td = self.head(td)
        td.set(keys.ACTION, td.get(keys.LOC))
        return td


def stairs_env(teacher: str, kind: str, seed: int, history: int):
    """The evaluation env of ``teacher`` on stairs of ``kind``, 10-17 cm, 50 robots, with the proprio history on."""
    from _policy_env import policy_and_env_node

    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.config import EvalConfig, eval_env_config

    _, node = policy_and_env_node(teacher, [])
    cfg = eval_env_config(node, EvalConfig(checkpoint=teacher, kinds=[kind], stair_height=[0.10, 0.17]), 50)
    cfg.seed, cfg.proprio_history = seed, history
    return LocomotionEnv(cfg), cfg


def readout_projection(teacher, name: str, parts: list[str]) -> torch.Tensor:
    """The projection onto the directions of z that the readout term's least-squares map from the teacher's z to
    ``parts`` of e_t uses (``fit_readout``), fit on the teacher's own stairs-up rollout (50 robots x 400 steps,
    seed 5, the MEANS rollout)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchloco.trainers.adaptation_update import fit_readout

    cols = [i for part in parts for i in range(*PARTS[part])]
    env, _ = stairs_env(name, "stairs_up", 5, 0)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        ro = env.rollout(400, teacher.models.policy, break_when_any_done=False).reshape(-1)
        z = teacher.models.encoder(ro.select(*teacher.models.encoder.in_keys).clone()).get(keys.LATENT_Z)
    env.close()
    w, _ = fit_readout(z, ro.get(keys.EXTRINSICS)[:, cols])  # [8, k]: the readout's weights on z
    q, _ = torch.linalg.qr(w.double())
    return (q @ q.T).float()  # symmetric: z @ P projects the rows


def parse_offset(text: str | None) -> torch.Tensor | None:
    if text is None:
        return None
    offset = torch.tensor([float(v) for v in text.split(",")])
    if offset.numel() != 8:
        raise SystemExit(f"--z-offset {text!r}: expected 8 comma-separated numbers (z has 8 values)")
    return offset


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", default="pretrained:blind_stairs")
    p.add_argument("--g0", default="pretrained:blind_stairs_g0")
    p.add_argument("--from-g0", nargs="*", default=[], choices=["z", "gamma_t"])
    p.add_argument("--mean-part", choices=sorted(PARTS), default=None)
    p.add_argument("--z-offset", default=None, help="eight comma-separated numbers added to the z the head reads")
    p.add_argument(
        "--teacher-along",
        nargs="*",
        default=[],
        choices=sorted(PARTS),
        help="parts of e_t whose directions in z take the teacher's value",
    )
    p.add_argument("--kind", default="stairs_up")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=100)
    a = p.parse_args()
    from torchloco.eval.rollout import evaluate
    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.trainers.teacher import load_teacher

    torch.set_num_threads(1)
    teacher = load_teacher(a.teacher)
    g0 = adaptation_module(tensordict_policy(a.g0).module)
    offset = parse_offset(a.z_offset)
    along = readout_projection(teacher, a.teacher, a.teacher_along) if a.teacher_along else None
    policy = Mixed(teacher.models.encoder, g0, teacher.models.head, a.from_g0, PARTS.get(a.mean_part), offset, along)
    policy.eval()
    env, cfg = stairs_env(a.teacher, a.kind, a.seed, g0.module.cfg.history)
    per, _ = evaluate(env, policy, a.episodes, cfg.episode_length, env.sim.control_dt)
    print(
        f"from g_0: {a.from_g0 or 'none'} | e_t part at its mean: {a.mean_part or 'none'} | "
        f"z offset: {a.z_offset or 'none'} | teacher's z along: {a.teacher_along or 'none'} | {a.kind} seed {a.seed}: "
        f"success {per['success'].mean():.2f}, fell {per['fell'].mean():.2f} ({a.episodes} episodes)"
    )


if __name__ == "__main__":
    main()
