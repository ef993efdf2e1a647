"""Plot policies against the GPU goal's two lines, from a JSON-lines file of evaluations (needs
matplotlib):

    python docs/figures/make_goal_scatter.py OUT.png EVALS.jsonl [--title TEXT]

Each line of EVALS.jsonl is one ``recipes/evaluate.py`` JSON line with a ``policy_label`` added
(as in ``experiments/blind_stairs_gpu/segment2_cpu_evals.jsonl``). Every policy evaluated on
flat ground at all of 0.35, 0.45 and 0.55 m/s (seed 0) is one point: x = its lowest flat success of
the three, y = its stairs climbing success on seed 0, with a bar over the other stairs seeds where
there are any. Labels that start with ``avg`` (weight averages, ``recipes/average.py``) are squares;
policies that meet the goal on every evaluation given (``torchloco.eval.goal``) are green.
The shaded corner is the goal: flat >= 95% at every speed, stairs >= 60% on every seed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from torchloco.eval.goal import FLAT_SPEEDS as SPEEDS, GoalVerdict, goal_verdict  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def collect(path: str) -> dict[str, GoalVerdict]:
    """{label: the goal's verdict over that policy's evaluations} (torchloco.eval.goal reads the JSON)."""
    rows: dict[str, list[dict]] = defaultdict(list)
    for n, line in enumerate(open(path), 1):
        if not line.strip():
            continue
        row = json.loads(line)
        if "policy_label" not in row:
            raise SystemExit(f"{path}:{n}: no 'policy_label' (add one to each evaluation line)")
        rows[row["policy_label"]].append(row)
    return {label: goal_verdict(r) for label, r in rows.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("evals")
    p.add_argument("--title", default="One policy for both goals")
    a = p.parse_args()
    fig, ax = plt.subplots(figsize=(7.2, 5.0))
    ax.fill_between(
        [95, 101],
        60,
        82,
        color="tab:green",
        alpha=0.12,
        zorder=0,
        label="goal: flat ≥ 95% at every speed, stairs ≥ 60% on every seed",
    )
    ax.axvline(95, color="0.5", lw=0.8, ls="--")
    ax.axhline(60, color="0.5", lw=0.8, ls="--")
    drawn, xs, lows = 0, [], []
    for label, e in collect(a.evals).items():
        if not all((v, 0) in e.flat for v in SPEEDS) or 0 not in e.stairs:
            continue
        x, y = min(100.0 * e.flat[(v, 0)][0] for v in SPEEDS), 100.0 * e.stairs[0]
        x += 0.25 * sum(abs(x - other) < 0.2 for other in xs)  # side by side where two share a success rate
        xs.append(x)
        color = "tab:green" if e.met else "tab:orange" if label.startswith("avg") else "tab:blue"
        seeds = [100.0 * s for s in e.stairs.values()]
        lows.append(min(seeds))
        if len(seeds) > 1:
            ax.vlines(x, min(seeds), max(seeds), color=color, lw=1.2, alpha=0.6)
        ax.scatter(x, y, marker="s" if label.startswith("avg") else "o", s=46, color=color, zorder=3)
        left = x > 97.5  # labels near the right edge go to the left of their point, below it
        ax.annotate(
            label + (" (goal met)" if e.met else ""),
            (x, y),
            textcoords="offset points",
            xytext=(-6, -10) if left else (5, 3),
            ha="right" if left else "left",
            fontsize=7,
        )
        drawn += 1
    if not drawn:
        raise SystemExit(f"{a.evals}: no policy with flat evaluations at {SPEEDS} m/s and a stairs one on seed 0")
    ax.set_xlabel("flat ground, lowest success of 0.35 / 0.45 / 0.55 m/s, seed 0 [%]")
    ax.set_ylabel("stairs 10-17 cm, climbing success, seed 0 (bar: seeds 0-4) [%]")
    ax.set_xlim(min(86, min(xs) - 2), 101)  # the goal's corner in view, and every policy
    ax.set_ylim(min(45, min(lows) - 3), 82)
    ax.set_title(a.title, fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
