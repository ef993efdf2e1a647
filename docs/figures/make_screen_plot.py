"""Plot a checkpoint screen (``tools/gpu_screen.sh``) against training frames (needs matplotlib):

    python docs/figures/make_screen_plot.py OUT.png SCREEN.jsonl=LABEL [SCREEN2.jsonl=LABEL2 ...]

Each SCREEN.jsonl holds ``recipes/evaluate.py`` JSON lines of one run's kept checkpoints (one seed):
stairs 10-17 cm (climbing success) and flat ground at fixed commands. One panel per evaluation
(stairs, then each flat speed), one line per run, the goal's line dashed.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LINES = {"stairs": 60.0, "flat": 95.0}


def read(path: str) -> dict[str, list[tuple[float, float]]]:
    """{panel: [(frames in M, success %)]}; panel "stairs" or "flat 0.35 m/s"."""
    out: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for line in open(path):
        if not line.strip():
            continue
        row = json.loads(line)
        command = row["settings"].get("command")
        if row["terrain"].get("name") == "stairs":
            panel, rate = "stairs", row.get("success_rate_climbing", row["success_rate"])
        elif command is not None:
            panel, rate = f"flat {command[0]:.2f} m/s", row["success_rate"]
        else:
            continue
        out[panel].append((row["trained_frames"] / 1e6, 100.0 * rate))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("screens", nargs="+", metavar="SCREEN.jsonl=LABEL")
    p.add_argument("--title", default="Kept checkpoints, seed 0 (100 episodes each)")
    a = p.parse_args()
    runs = []
    for spec in a.screens:
        path, _, label = spec.partition("=")
        runs.append((label or path, read(path)))
    panels = sorted({k for _, r in runs for k in r}, key=lambda k: (k != "stairs", k))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.0 * len(panels), 3.4), sharex=True)
    for ax, panel in zip(axes if len(panels) > 1 else [axes], panels):
        for i, (label, r) in enumerate(runs):
            pts = sorted(r.get(panel, []))
            if pts:  # a run's colour stays the same across panels, also where another lacks the panel
                ax.plot(*zip(*pts), "o-", ms=4, color=f"C{i}", label=label)
        ax.axhline(LINES["stairs" if panel == "stairs" else "flat"], color="0.4", ls="--", lw=0.8)
        ax.set_title("stairs 10-17 cm, climbing success" if panel == "stairs" else panel, fontsize=10)
        ax.set_xlabel("training frames [M]")
        ax.set_ylabel("success [%]")
        ax.grid(alpha=0.3)
    (axes if len(panels) > 1 else [axes])[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(a.title, fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
