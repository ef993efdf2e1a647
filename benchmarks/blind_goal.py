"""Check one blind policy against the GPU goal: flat ground at 0.35, 0.45 and 0.55 m/s and stairs
10-17 cm, 100 episodes each, on several seeds, one evaluation process per core (Warp runs CPU
kernels on one thread). Prints a table and, last, one JSON line with the verdict
(``torchloco.eval.goal``).

    python benchmarks/blind_goal.py --checkpoint ckpt.pt --dir /tmp/goal_ckpt            # seeds 0-4
    python benchmarks/blind_goal.py --checkpoint avg.pt --dir /tmp/goal_avg --seeds 0 --label "avg"
    python benchmarks/blind_goal.py ... --jsonl experiments/NAME/cpu_evals.jsonl   # for docs/figures/make_goal_scatter.py

Each evaluation's JSON is kept in ``--dir`` and reused when the command is run again with the same
policy (so an interrupted check resumes and a wider one, more seeds, adds only what is new). On the
2-core CPU VM an evaluation takes 26-45 s: the default 20 took 6 minutes with two jobs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from torchloco.eval.goal import FLAT_SPEEDS, STAIRS_HEIGHT, goal_verdict  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="checkpoint or exported policy")
    p.add_argument("--dir", required=True, help="folder for the evaluations' JSON (reused when present)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="stairs seeds (default 0-4)")
    p.add_argument("--flat-seeds", nargs="+", type=int, default=None, help="flat-ground seeds (default: --seeds)")
    p.add_argument("--speeds", nargs="+", type=float, default=list(FLAT_SPEEDS), help="flat commands [m/s]")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--device", default="cpu")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="evaluations at once (default: cores)")
    p.add_argument("--label", default=None, help="policy_label for --jsonl (default: the checkpoint's name)")
    p.add_argument("--jsonl", default=None, help="append every evaluation, labelled, to this JSON-lines file")
    a = p.parse_args(argv)
    from torchloco.pretrained import resolve

    try:
        a.checkpoint = str(resolve(a.checkpoint))  # pretrained:NAME -> its file
    except KeyError as err:
        p.error(str(err))
    if not Path(a.checkpoint).is_file():
        p.error(f"--checkpoint {a.checkpoint!r} is not a file")
    if a.episodes < 1 or a.jobs < 1:
        p.error(f"--episodes {a.episodes} and --jobs {a.jobs} must be positive")
    if any(v <= 0 for v in a.speeds):
        p.error(f"--speeds {a.speeds}: expected forward commands > 0 m/s")
    return a


def evaluations(a: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """(name, evaluate.py flags) for each evaluation of the check."""
    out = [
        (
            f"stairs_seed{s}",
            [
                "--seed",
                str(s),
                "--terrain",
                "stairs",
                "--kinds",
                "stairs_up",
                "stairs_down",
                "--stair-height",
                *map(str, STAIRS_HEIGHT),
            ],
        )
        for s in a.seeds
    ]
    out += [
        (f"flat{v:.2f}_seed{s}", ["--seed", str(s), "--command", str(v), "0"])
        for s in (a.flat_seeds if a.flat_seeds is not None else a.seeds)
        for v in a.speeds
    ]
    return out


def run_one(a: argparse.Namespace, name: str, flags: list[str]) -> dict:
    """One evaluation, or its earlier JSON when it evaluated this same policy file with these settings."""
    out, log = Path(a.dir) / f"{name}.json", Path(a.dir) / f"{name}.log"
    if out.is_file():
        row = json.loads(out.read_text())
        if row.get("checkpoint") == str(Path(a.checkpoint).resolve()) and row.get("episodes") == a.episodes:
            print(f"  {name}: reused {out}", flush=True)
            return row
    cmd = [
        sys.executable,
        str(ROOT / "recipes" / "evaluate.py"),
        "--checkpoint",
        str(Path(a.checkpoint).resolve()),
        "--episodes",
        str(a.episodes),
        "--num-envs",
        str(min(a.episodes, 100)),
        "--device",
        a.device,
        *flags,
        "--output",
        str(out),
    ]
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise SystemExit(f"evaluation {name} failed (exit {proc.returncode}): see {log}")
    row = json.loads(out.read_text())
    print(
        f"  {name}: success {100 * row['success_rate']:.0f}%"
        f" climbing {100 * row.get('success_rate_climbing', row['success_rate']):.0f}%"
        f" vx error {row['vx_error']:.3f} m/s ({row['seconds']:.0f} s)",
        flush=True,
    )
    return row


def append_jsonl(path: str, rows: list[dict]) -> None:
    """Add the rows to the file through a temporary copy and a rename (a crash leaves the old file)."""
    p = Path(path)
    old = p.read_text() if p.is_file() else ""
    if old and not old.endswith("\n"):
        old += "\n"
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(old + "".join(json.dumps(r) + "\n" for r in rows))
    os.replace(tmp, p)


def main(argv: list[str] | None = None) -> None:
    a = parse_args(argv)
    Path(a.dir).mkdir(parents=True, exist_ok=True)
    todo = evaluations(a)
    print(f"[goal] {a.checkpoint}: {len(todo)} evaluations of {a.episodes} episodes, {a.jobs} at once", flush=True)
    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(lambda job: run_one(a, *job), todo))
    verdict = goal_verdict(rows)
    print("[goal] flat ground (success / vx error):")
    for (v, seed), (s, e) in sorted(verdict.flat.items()):
        print(f"  {v:.2f} m/s seed {seed}: {100 * s:3.0f}% / {e:.3f} m/s")
    print(
        "[goal] stairs 10-17 cm (climbing success): "
        + ", ".join(f"seed {seed} {100 * s:.0f}%" for seed, s in sorted(verdict.stairs.items()))
    )
    print(f"[goal] {'MET' if verdict.met else 'not met: ' + '; '.join(verdict.misses())}")
    if a.jsonl:
        label = a.label or Path(a.checkpoint).stem
        append_jsonl(a.jsonl, [{"policy_label": label, **r} for r in rows])
    print(json.dumps({"checkpoint": a.checkpoint, "label": a.label, **verdict.to_dict()}))


if __name__ == "__main__":
    main()
