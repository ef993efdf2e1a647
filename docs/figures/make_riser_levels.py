"""Plot the curriculum's mean top riser per terrain kind against frames, from training logs (needs
matplotlib):

    python docs/figures/make_riser_levels.py OUT.png LOG[=LABEL] [LOG[=LABEL] ...]

Reads the env's log lines ``curriculum: top riser per world ... (stairs_up X m, stairs_down Y m)``
(the performance curriculum writes one every few iterations) and places each at the frames of the
progress line before it. Solid lines: up-stairs worlds; dashed: down-stairs worlds.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FRAMES = re.compile(r"\| ([\d.]+)M frames \|")
RISERS = re.compile(r"top riser per world .*?stairs_up ([\d.]+) m, stairs_down ([\d.]+) m")


def read(path: Path) -> tuple[list[float], list[float], list[float]]:
    """(frames [M], up-stairs mean top riser [cm], down-stairs [cm]) from one log."""
    frames, up, down, now = [], [], [], 0.0
    for line in path.open(errors="replace"):
        m = FRAMES.search(line)
        if m:
            now = float(m.group(1))
            continue
        m = RISERS.search(line)
        if m:
            frames.append(now)
            up.append(float(m.group(1)) * 100)
            down.append(float(m.group(2)) * 100)
    if not frames:
        raise SystemExit(f"{path}: no 'top riser per world' lines (a run with the performance curriculum?)")
    return frames, up, down


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("output", type=Path)
    p.add_argument("logs", nargs="+", help="LOG or LOG=LABEL")
    a = p.parse_args()
    fig, ax = plt.subplots(figsize=(9.5, 4.2))
    for i, spec in enumerate(a.logs):
        path, _, label = spec.partition("=")
        frames, up, down = read(Path(path))
        color = f"C{i}"
        ax.plot(frames, up, color=color, label=f"{label or Path(path).name}: up")
        ax.plot(frames, down, color=color, linestyle="--", label=f"{label or Path(path).name}: down")
    ax.axhspan(10, 17, color="0.9", zorder=0, label="evaluation risers (10-17 cm)")
    ax.set_xlabel("frames [M]")
    ax.set_ylabel("mean top riser of the worlds [cm]")
    ax.set_title("Stairs curriculum: where the robots' levels got to")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # outside: the lines fill the axes
    fig.tight_layout()
    a.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.output, dpi=110)
    print(a.output)


if __name__ == "__main__":
    main()
