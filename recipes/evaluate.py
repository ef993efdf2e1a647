"""Evaluate a trained policy on chosen terrain; the last line printed is the JSON summary.

    python recipes/evaluate.py --checkpoint runs/blind/<date>/checkpoints/ckpt_<frames>.pt
    python recipes/evaluate.py --checkpoint runs/blind/<date>/export/policy.pt --terrain stairs \\
        --kinds stairs_up --stair-height 0.10 0.17 --episodes 100 --num-envs 50 \\
        --video docs/figures/blind_stairs.mp4 --strip docs/figures/blind_stairs.png
    python recipes/evaluate.py --checkpoint PATH env.randomization.enabled=false   # any Hydra override

The same as ``python recipes/train.py +stage=eval eval.checkpoint=PATH ...`` (``conf/stage/eval.yaml``,
``torchloco/eval/run.py``) with plain flags; trailing ``key=value`` arguments are Hydra overrides.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

CONF = Path(__file__).resolve().parents[1] / "conf"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    terrains = sorted(p.stem for p in (CONF / "terrain").glob("*.yaml"))
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--checkpoint", required=True, help="PPO checkpoint (ckpt_*.pt) or exported policy (export/policy.pt)"
    )
    p.add_argument(
        "--terrain", choices=terrains, default=None, help="terrain preset (conf/terrain); default: the env's (flat)"
    )
    p.add_argument(
        "--kinds",
        nargs="+",
        default=None,
        metavar="KIND",
        help="keep only these terrain kinds of the preset (flat stairs_up stairs_down incline_up incline_down rough)",
    )
    p.add_argument("--stair-height", nargs=2, type=float, default=None, metavar=("LOW", "HIGH"), help="riser range [m]")
    p.add_argument("--episodes", type=int, default=None, help="finished episodes to count (default 100)")
    p.add_argument("--num-envs", type=int, default=None, help="robots at once (default min(episodes, 128))")
    p.add_argument("--episode-length", type=int, default=None, help="control steps per episode (default 1200)")
    p.add_argument(
        "--command", nargs=2, type=float, default=None, metavar=("VX", "WZ"), help="fixed command [m/s, rad/s]"
    )
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of taking the mean")
    p.add_argument(
        "--terminations",
        choices=["training", "released"],
        default=None,
        help="what ends an episode: the env's training rules (default) or the released evaluation's "
        "(|pitch| <= 0.8 rad, trunk >= 0.10 m on every terrain, no yaw rule)",
    )
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--device", default=None, help="cpu, cuda:0 or auto (default: auto)")
    p.add_argument("--video", default=None, help="mp4 of one robot (camera frames and a side view)")
    p.add_argument("--strip", default=None, help="PNG strip of one robot (camera frames, side and top views)")
    p.add_argument("--record-steps", type=int, default=None, help="control steps to record (default: one episode)")
    p.add_argument("--episodes-csv", default=None, help="one row per episode")
    p.add_argument("--output", default=None, help="also write the JSON summary here")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. env.randomization.enabled=false")
    return p.parse_args(argv)


def _list(values) -> str:
    return "[" + ",".join(str(v) for v in values) + "]"


def overrides_from(args: argparse.Namespace) -> list[str]:
    """The Hydra overrides equivalent to the flags."""
    ov = ["+stage=eval", f"eval.checkpoint='{args.checkpoint}'"]
    if args.terrain:
        ov += [f"terrain@env.terrain={args.terrain}", f"eval.terrain_name={args.terrain}"]
    simple = {
        "episodes": "eval.episodes",
        "num_envs": "eval.num_envs",
        "episode_length": "env.episode_length",
        "seed": "seed",
        "device": "device",
        "record_steps": "eval.record_steps",
    }
    for name, key in simple.items():
        if getattr(args, name) is not None:
            ov.append(f"{key}={getattr(args, name)}")
    for name, key in {
        "video": "eval.video",
        "strip": "eval.strip",
        "episodes_csv": "eval.episodes_csv",
        "output": "eval.output",
    }.items():
        if getattr(args, name):
            ov.append(f"{key}='{getattr(args, name)}'")
    if args.kinds:
        ov.append(f"eval.kinds={_list(args.kinds)}")
    if args.stair_height:
        ov.append(f"eval.stair_height={_list(args.stair_height)}")
    if args.command:
        ov.append(f"eval.command={_list(args.command)}")
    if args.stochastic:
        ov.append("eval.deterministic=false")
    if args.terminations:
        ov.append(f"eval.terminations={args.terminations}")
    return ov + list(args.overrides)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    import torch
    from hydra import compose, initialize_config_dir

    from torchloco.eval.run import run
    from torchloco.checkpoint import CheckpointError

    torch.set_num_threads(1)  # the simulator runs on one core; torch's pool only contends with it
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides_from(args))
    try:
        summary = run(cfg)
    except (CheckpointError, ValueError) as err:
        sys.exit(f"evaluate.py: {err}")
    print(json.dumps(summary, default=str))


if __name__ == "__main__":
    main()
