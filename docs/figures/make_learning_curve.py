"""Plot a training run's learning curve from its CSV logs (needs matplotlib):

    python docs/figures/make_learning_curve.py RUN_DIR OUT.png [--title TEXT]

Panels: forward velocity against the command, fall rate of finished episodes, episode length and
reward per step, each against collected frames (smoothed over 10 iterations).
"""

from __future__ import annotations

import argparse
import csv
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
    args = p.parse_args()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.4))
    x, vx = read(args.run, "vx")
    _, cmd = read(args.run, "vx_cmd")
    axes[0].plot(x / 1e6, smooth(vx), label="forward velocity")
    axes[0].plot(x / 1e6, smooth(cmd), "--", label="command")
    axes[0].set_ylabel("[m/s]")
    axes[0].legend()
    for ax, (name, label) in zip(axes[1:], [("fall_rate", "fall rate (finished episodes)"),
                                            ("episode_length", "episode length [steps]"),
                                            ("reward_per_step", "reward per step")]):
        xs, ys = read(args.run, name)
        ax.plot(xs / 1e6, smooth(ys))
        ax.set_title(label)
    axes[0].set_title("forward velocity vs command")
    for ax in axes:
        ax.set_xlabel("frames [M]")
        ax.grid(alpha=0.3)
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
