"""Plot a training run's learning curve from its CSV logs (needs matplotlib):

    python docs/figures/make_learning_curve.py RUN_DIR OUT.png [--title TEXT]
    python docs/figures/make_learning_curve.py train.log OUT.png --from-log   # the progress lines


Panels: forward velocity against the command, fall rate of finished episodes, episode length and
reward per step, each against collected frames (smoothed over 10 iterations); with the performance
curriculum, also the mean of the robots' own stairs levels.
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read(run: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    path = run / "logs" / "csv" / "scalars" / f"{name}.csv"
    if not path.is_file():
        raise SystemExit(f"{path} not found: is {run} a torchloco run directory?")
    rows = [(float(a), float(b)) for a, b in csv.reader(path.open()) if b not in ("", "nan")]
    x, y = (np.array(v) for v in zip(*rows)) if rows else (np.zeros(0), np.zeros(0))
    return x, y


PROGRESS = re.compile(
    r"it (\d+) \| ([\d.]+)M frames \|.*?\| return ([-\d.]+|-) \| ep len ([\d.]+|-) \| "
    r"vx ([-\d.]+)/([-\d.]+) m/s \| fall ([\d.]+|-)%"
)
LEVEL = re.compile(r"curriculum level (\d+):.*risers \(([\d.]+), ([\d.]+)\)")


def read_log(path: Path) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], list[tuple[float, str]]]:
    """Series from the trainer's progress lines (``[blind] it N | ...``) and the curriculum changes."""
    cols: dict[str, list[tuple[float, float]]] = {
        k: [] for k in ("vx", "vx_cmd", "fall_rate", "episode_length", "return")
    }
    levels, frames = [], 0.0
    for line in path.open(errors="replace"):
        m = PROGRESS.search(line)
        if m:
            frames = float(m.group(2)) * 1e6
            ret, length, vx, cmd, fall = m.group(3, 4, 5, 6, 7)
            cols["vx"].append((frames, float(vx)))
            cols["vx_cmd"].append((frames, float(cmd)))
            for name, v, k in (("return", ret, 1.0), ("episode_length", length, 1.0), ("fall_rate", fall, 0.01)):
                if v != "-":
                    cols[name].append((frames, float(v) * k))
            continue
        m = LEVEL.search(line)
        if m:
            levels.append((frames, f"{float(m.group(3)) * 100:.0f} cm"))
    series = {k: tuple(np.array(c) for c in zip(*v)) if v else (np.zeros(0), np.zeros(0)) for k, v in cols.items()}
    return series, levels


def smooth(y: np.ndarray, k: int = 10) -> np.ndarray:
    """Trailing mean over k iterations (no edge artefacts)."""
    if len(y) < k:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    head = c[1:k] / np.arange(1, k)
    return np.concatenate([head, (c[k:] - c[:-k]) / k])


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("run", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--title", default="")
    p.add_argument("--from-log", action="store_true", help="RUN is a train.log: plot its progress lines")
    args = p.parse_args()
    levels = []
    if args.from_log:
        series, levels = read_log(args.run)
        read_series = lambda name: series["return" if name == "reward_per_step" else name]  # noqa: E731
    else:
        read_series = lambda name: read(args.run, name)  # noqa: E731
    world_levels = None if args.from_log else args.run / "logs" / "csv" / "scalars" / "curriculum_mean_world_level.csv"
    with_levels = world_levels is not None and world_levels.is_file()
    fig, axes = plt.subplots(1, 5 if with_levels else 4, figsize=(18.5 if with_levels else 15, 3.4))
    x, vx = read_series("vx")
    _, cmd = read_series("vx_cmd")
    axes[0].plot(x / 1e6, smooth(vx), label="forward velocity")
    axes[0].plot(x / 1e6, smooth(cmd), "--", label="command")
    axes[0].set_ylabel("[m/s]")
    axes[0].legend()
    last = "episode return" if args.from_log else "reward per step"
    for ax, (name, label) in zip(
        axes[1:],
        [
            ("fall_rate", "fall rate (finished episodes)"),
            ("episode_length", "episode length [steps]"),
            ("reward_per_step", last),
        ],
    ):
        xs, ys = read_series(name)
        ax.plot(xs / 1e6, smooth(ys))
        ax.set_title(label)
    if with_levels:  # performance curriculum: the mean of the robots' own levels
        xs, ys = read_series("curriculum_mean_world_level")
        axes[4].plot(xs / 1e6, ys)
        axes[4].set_title("mean per-robot stairs level")
    axes[0].set_title("forward velocity vs command")
    for ax in axes:
        ax.set_xlabel("frames [M]")
        ax.grid(alpha=0.3)
        for f, text in levels:  # curriculum: the highest riser from here on
            ax.axvline(f / 1e6, color="0.6", lw=0.8, ls=":")
    for f, text in levels:
        axes[1].text(f / 1e6, 1.0, text, rotation=90, fontsize=7, va="top", ha="right", color="0.4")
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
