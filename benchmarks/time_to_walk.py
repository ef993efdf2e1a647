"""Time to walk: wall time from ``recipes/train.py``'s start until the run's first checkpoint that walks
flat ground: success >= 95% at 0.45 m/s over 100 episodes with a tracking error <= 0.15 m/s
(``torchloco.eval.goal.walks``; success alone passes a policy that stands still). The last line printed
is one JSON object.

    python benchmarks/time_to_walk.py --train                       # runs +experiment=blind_flat_cpu, then looks
    python benchmarks/time_to_walk.py --train --experiment blind_stairs_gpu --dir /tmp/ttw_gpu
    python benchmarks/time_to_walk.py --run-dir runs/blind/<date>   # a finished run (e.g. make train's)

The checkpoints are evaluated after training, oldest first, two at a time (one per core), until one
walks: evaluating beside the training would slow it and so change what is measured. A checkpoint's
time is its file's modification time minus the run's start: with ``--train`` the moment the training
process was started; for ``--run-dir`` the moment Hydra wrote ``.hydra/config.yaml`` (a few seconds
after the process started: its imports). The resolution is the preset's ``train.checkpoint_every``
(``blind_flat_cpu``: 50 iterations, about 1.5 minutes on the 2-core VM); the run must keep its
checkpoints (``train.keep_last=0``, as ``blind_flat_cpu`` does). Evaluation JSON is kept in ``--dir``
and reused when the command is run again.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from blind_goal import run_one  # noqa: E402  (one evaluation, its JSON reused when present)

from torchloco.checkpoint import run_checkpoints  # noqa: E402
from torchloco.eval.goal import WALK_SUCCESS, WALK_VX_ERROR, walks  # noqa: E402

SPEED = 0.45


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--train", action="store_true", help="train the preset first (its run goes in --dir/run)")
    src.add_argument("--run-dir", type=Path, help="a finished run's folder (its checkpoints/ and .hydra/)")
    p.add_argument("--experiment", default="blind_flat_cpu", help="the preset --train runs (default blind_flat_cpu)")
    p.add_argument(
        "--dir", type=Path, default=Path("/tmp/time_to_walk"), help="where evaluations (and --train's run) go"
    )
    p.add_argument("--seed", type=int, default=1, help="evaluation seed (the presets train with seed 0)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="evaluations at once (default: cores)")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for --train (key=value)")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.jobs < 1:
        p.error(f"--episodes {args.episodes}, --jobs {args.jobs}: expected integers >= 1")
    if args.run_dir is not None and not (args.run_dir / "checkpoints").is_dir():
        p.error(f"--run-dir {str(args.run_dir)!r} has no checkpoints/ folder; expected a training run's folder")
    return args


def train(args: argparse.Namespace) -> tuple[Path, float, float]:
    """Run the preset; returns its folder, its start (epoch seconds) and how long it took."""
    run = args.dir / "run"
    if run.exists() and any(run.iterdir()):
        raise SystemExit(f"time_to_walk: {run} already holds a run; pick another --dir (or use --run-dir {run})")
    cmd = [sys.executable, str(ROOT / "recipes" / "train.py"), f"+experiment={args.experiment}"]
    cmd += [f"hydra.run.dir={run}", "train.keep_last=0", *args.overrides]
    print("time_to_walk: " + " ".join(cmd), file=sys.stderr)
    start = time.time()
    subprocess.run(cmd, cwd=ROOT, check=True)
    return run, start, time.time() - start


def evaluate(ckpt: Path, args: argparse.Namespace) -> dict:
    """``recipes/evaluate.py`` at 0.45 m/s on flat ground, through blind_goal's cached runner."""
    where = argparse.Namespace(dir=args.dir / "evals", checkpoint=str(ckpt), episodes=args.episodes, device="cpu")
    return run_one(where, f"{ckpt.stem}_seed{args.seed}", ["--command", str(SPEED), "0", "--seed", str(args.seed)])


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    (args.dir / "evals").mkdir(parents=True, exist_ok=True)
    train_s = None
    if args.train:
        run, start, train_s = train(args)
    else:
        run = args.run_dir
        marker = run / ".hydra" / "config.yaml"
        if not marker.is_file():
            raise SystemExit(f"time_to_walk: {marker} is missing; the run's start time is unknown")
        start = marker.stat().st_mtime
    ckpts = run_checkpoints(run)
    if not ckpts:
        raise SystemExit(f"time_to_walk: no checkpoints in {run / 'checkpoints'}")
    rows, first = [], None
    with ThreadPoolExecutor(args.jobs) as pool:
        for i in range(0, len(ckpts), args.jobs):
            batch = ckpts[i : i + args.jobs]
            for ckpt, res in zip(batch, pool.map(lambda c: evaluate(c, args), batch)):
                row = {
                    "checkpoint": ckpt.name,
                    "frames": int(ckpt.stem.split("_")[1]),
                    "t_s": round(ckpt.stat().st_mtime - start, 1),
                    "success_rate": res["success_rate"],
                    "vx_error": res.get("vx_error"),
                }
                rows.append(row)
                print(
                    f"time_to_walk: {row['checkpoint']} at {row['t_s'] / 60:5.1f} min: "
                    f"{100 * row['success_rate']:.0f}% at {SPEED} m/s, tracking error {row['vx_error']:.3f} m/s",
                    file=sys.stderr,
                )
            first = next((r for r in rows if walks(r["success_rate"], r["vx_error"])), None)
            if first is not None:
                break
    summary = {
        "benchmark": "time_to_walk",
        "walked_at_s": None if first is None else first["t_s"],
        "walked_at_min": None if first is None else round(first["t_s"] / 60, 2),
        "frames": None if first is None else first["frames"],
        "checkpoint": None if first is None else str(run / "checkpoints" / first["checkpoint"]),
        "criterion": f"success >= {WALK_SUCCESS} and tracking error <= {WALK_VX_ERROR} m/s at {SPEED} m/s, "
        f"{args.episodes} episodes, eval seed {args.seed}",
        "evaluated": rows,
        "run_dir": str(run),
        "train_s": None if train_s is None else round(train_s, 1),
        "experiment": args.experiment if args.train else None,
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "loadavg": os.getloadavg(),
    }
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
