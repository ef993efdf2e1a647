"""Collection rate: simulated robot-seconds per wall-second of ``+stage=collect`` with the camera on.

    python benchmarks/collect_rate.py --num-envs 512 --workers 2 --width 48 --height 36 --seconds 5
    python benchmarks/collect_rate.py --policy runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt --workers 2

Runs the stage's own loop (:func:`torchloco.trainers.collect.collect`: policy + ``g_0`` as TensorDict
modules, env step, the 15 Hz camera, per-robot buffers, one native log per robot-episode written by
background threads) after a short warm-up, on the ``stairs`` preset by default. The policy is ``--policy``,
else ``pretrained:blind_stairs_g0`` when shipped, else ``pretrained:blind_stairs``'s head behind a fresh
``g_0`` (same cost per step; its robots fall more, so resets weigh a little more). The logs go to a temp
folder that is removed afterwards (``--keep DIR`` keeps them). The last line printed is one JSON object
with ``rate`` (robot-seconds per wall-second) and the settings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def say(msg: str) -> None:
    """Progress on stderr, so that stdout's last line stays the JSON record."""
    print(f"[collect_rate] {msg}", file=sys.stderr, flush=True)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--policy", default="auto", help="adaptation checkpoint / export, vision system file, or pretrained:NAME"
    )
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--workers", type=int, default=2, help="env processes (num-envs must split over them)")
    p.add_argument("--width", type=int, default=48)
    p.add_argument("--height", type=int, default=36)
    p.add_argument("--rate", type=float, default=15.0, help="camera rate [Hz]")
    p.add_argument("--terrain", default="stairs", help="terrain preset (conf/terrain)")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per robot (measured part)")
    p.add_argument("--warmup", type=float, default=0.5, help="simulated seconds per robot before measuring")
    p.add_argument("--device", default="cpu")
    p.add_argument("--keep", default=None, help="keep the logs in this folder")
    p.add_argument("--note", default="", help="free text for the record, e.g. what else ran on the machine")
    return p.parse_args(argv)


def deployed(policy: str, device: str):
    """``(LoadedPolicy, description)`` of the policy to collect with (TensorDict modules)."""
    from torchloco.pretrained import names

    if policy == "auto":
        policy = "pretrained:blind_stairs_g0" if "blind_stairs_g0" in names() else ""
    if policy:
        from torchloco.trainers.collect import load_deployed

        loaded, source, _ = load_deployed(policy, device)
        return loaded, f"{policy} (latents: {source})"
    from torchloco.eval.policy import LoadedPolicy
    from torchloco.modules.adaptation import copy_proprio_stats, deployable_policy, make_adaptation_module
    from torchloco.trainers.teacher import load_teacher

    teacher = load_teacher("pretrained:blind_stairs", device)
    g0 = make_adaptation_module()
    copy_proprio_stats(g0, teacher.models.head)
    module = deployable_policy(teacher.models.policy, g0).to(device).eval()
    from torchloco import keys

    loaded = LoadedPolicy(
        module,
        [(keys.PROPRIO, 42), (keys.PROPRIO_HISTORY, 50 * 42)],
        "checkpoint",
        None,
        None,
        teacher.actuation,
        teacher.commands,
    )
    return loaded, "pretrained:blind_stairs head behind a fresh (untrained) g_0"


def main(argv=None) -> None:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)  # the simulator runs on one core; torch's pool would only contend with it
    from hydra import compose, initialize_config_dir

    from torchloco.configutil import to_container
    from torchloco.envs import make_env
    from torchloco.eval.config import EvalConfig, eval_env_config, with_policy_actuation
    from torchloco.eval.system import vision_producer, with_policy_camera
    from torchloco.trainers.collect import collect

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                "+stage=collect",
                f"terrain@env.terrain={args.terrain}",
                f"env.num_envs={args.num_envs}",
                f"env.camera_rate={args.rate}",
                f"env.camera.width={args.width}",
                f"env.camera.height={args.height}",
            ],
        )
    loaded, what = deployed(args.policy, args.device)
    node = with_policy_actuation(to_container(cfg.env), loaded)
    node["proprio_history"] = loaded.history_length
    node = with_policy_camera(node, loaded)
    env_cfg = eval_env_config(node, EvalConfig(), args.num_envs)
    dt = env_cfg.physics_dt * env_cfg.substeps
    load_before = os.getloadavg()
    say(f"building {args.num_envs} robots on {args.device} ({args.terrain}; the first run compiles Warp's kernels)")
    t_build = time.perf_counter()
    env = make_env(env_cfg, device=args.device, num_workers=args.workers, seed=0)
    build_s = time.perf_counter() - t_build
    out = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="collect_rate_"))
    common = dict(
        dt=dt,
        camera_rate=args.rate,
        episode_length=env_cfg.episode_length,
        meta={"benchmark": True},
        log_gamma_ahead=vision_producer(loaded.module) is not None,
    )
    try:
        say(f"built in {build_s:.1f} s; warm-up: {args.warmup:g} simulated s per robot")
        warm = collect(
            env, loaded.module, out / "warmup", steps=max(1, round(args.warmup / dt)), name_prefix="w_", **common
        )
        say(f"measuring: {args.seconds:g} simulated s per robot, camera {args.width}x{args.height} at {args.rate:g} Hz")
        res = collect(
            env, loaded.module, out / "logs", steps=max(1, round(args.seconds / dt)), name_prefix="b_", **common
        )
    finally:
        env.close()
        if not args.keep:
            shutil.rmtree(out, ignore_errors=True)
    summary = {
        "benchmark": "collect_rate",
        "rate": res["rate"],
        "robot_seconds": res["robot_seconds"],
        "wall_s": res["wall_s"],
        "loop_s": res["loop_s"],
        "drain_s": res["drain_s"],
        "num_envs": args.num_envs,
        "workers": args.workers,
        "camera": {"width": args.width, "height": args.height, "rate": args.rate},
        "control_dt": dt,
        "terrain": args.terrain,
        "policy": what,
        "runs": res["runs"],
        "frames": res["frames"],
        "episodes_ended": res["episodes_ended"],
        "warmup_rate": warm["rate"],
        "env_build_s": build_s,
        "device": args.device,
        "cpu_count": os.cpu_count(),
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "machine": platform.processor() or platform.machine(),
        "torch_threads": torch.get_num_threads(),
        "note": args.note,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    sys.exit(main())
