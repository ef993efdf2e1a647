"""Stairs climbing of every recorded ``g_0`` of ``pretrained:blind_stairs`` against its teacher (needs matplotlib):

    python docs/figures/make_adaptation_variants.py docs/figures/adaptation_variants.png

One row per record of ``experiments/`` (the list below, each a folder of ``recipes/evaluate.py`` JSON files
``stairs_seed<N>.json`` or a ``benchmarks/blind_goal.py`` line ``goal.json``): a dot per evaluation seed
(stairs 10-17 cm up and down, 100 episodes, climbing success), a bar at the mean (its value on the right); the teacher's mean and the
issue's line, 90% of it, as vertical lines. Rows of another teacher are left out: the line is this teacher's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXP = ROOT / "experiments"
TEACHER = ("teacher, privileged e_t and h_t", EXP / "adaptation_blind_stairs_cpu/teacher")
ROWS = [  # (label, record, where it ran)
    ("released loss, seed 0 (shipped)", EXP / "adaptation_blind_stairs_cpu/evals", "CPU"),
    ("released loss, seed 1", EXP / "adaptation_blind_stairs_cpu/seed1/evals", "CPU"),
    ("released loss, screened (seed 0)", EXP / "adaptation_blind_stairs_cpu/select/goal.json", "CPU"),
    ("mean of the 6 screened checkpoints", EXP / "adaptation_blind_stairs_cpu/select/averaged/avg6", "CPU"),
    ("learning rate decayed twice as early, screened", EXP / "adaptation_blind_stairs_cpu/lr_step100/evals", "CPU"),
    ("windows end at the newest step", EXP / "adaptation_blind_stairs_cpu/aligned/final", "CPU"),
    ("trained on at 5e-4 (seeds 0-1)", EXP / "adaptation_blind_stairs_cpu/continued", "CPU"),
    ("action term, seed 0", EXP / "adaptation_blind_stairs_cpu/action_loss/evals", "CPU"),
    ("action term, seed 1", EXP / "adaptation_blind_stairs_cpu/action_loss/seed1/evals", "CPU"),
    ("action term + trained head, seed 0", EXP / "adaptation_blind_stairs_cpu/train_head/evals", "CPU"),
    ("action term + trained head, seed 1", EXP / "adaptation_blind_stairs_cpu/train_head/seed1/evals", "CPU"),
    ("yaw-rate readout term, seed 0", EXP / "adaptation_blind_stairs_cpu/readout", "CPU"),
    ("readout term over contacts and velocity", EXP / "adaptation_blind_stairs_cpu/readout/contacts_velocity", "CPU"),
    ("yaw-rate readout term + trained head, seed 0", EXP / "adaptation_blind_stairs_cpu/readout_head", "CPU"),
    ("yaw-rate readout term + trained head, seed 1", EXP / "adaptation_blind_stairs_cpu/readout_head/seed1", "CPU"),
    ("released windows, 60 M frames", EXP / "adaptation_blind_stairs_gpu/released", "GPU"),
    ("windows end at the newest step", EXP / "adaptation_blind_stairs_gpu/aligned", "GPU"),
    ("the same, screened", EXP / "adaptation_blind_stairs_gpu/select/goal.json", "GPU"),
    ("yaw-rate readout term, seed 0", EXP / "adaptation_blind_stairs_gpu/readout/w1", "GPU"),
    ("yaw-rate readout term, seed 1", EXP / "adaptation_blind_stairs_gpu/readout/w1_seed1", "GPU"),
    ("readout term at weight 3", EXP / "adaptation_blind_stairs_gpu/readout/w3", "GPU"),
    ("readout term, windows end at the newest step", EXP / "adaptation_blind_stairs_gpu/readout/w1_aligned", "GPU"),
    ("128 channels (released 32)", EXP / "adaptation_blind_stairs_gpu/capacity/embed128", "GPU"),
    ("history of 100 steps (released 50)", EXP / "adaptation_blind_stairs_gpu/capacity/history100", "GPU"),
    ("PPO on the student's head", EXP / "student_blind_stairs_gpu/goal", "GPU"),
]


def stairs(record: Path) -> list[float]:
    """Climbing success [%] per evaluation seed of ``record``, in seed order."""
    if record.is_file():
        line = record.read_text().strip().splitlines()[-1]
        rows = json.loads(line)["stairs"]
        return [100.0 * r["success_rate_climbing"] for r in sorted(rows, key=lambda r: r["seed"])]
    files = sorted(record.glob("stairs_seed*.json"), key=lambda p: int(p.stem.removeprefix("stairs_seed")))
    if not files:
        raise FileNotFoundError(f"{record}: no stairs_seed<N>.json and not a goal.json")
    return [100.0 * json.loads(p.read_text())["success_rate_climbing"] for p in files]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    a = p.parse_args()
    teacher = stairs(TEACHER[1])
    t_mean = sum(teacher) / len(teacher)
    rows = [(TEACHER[0], teacher, "CPU")] + [(label, stairs(rec), where) for label, rec, where in ROWS]
    fig, ax = plt.subplots(figsize=(8.0, 0.34 * len(rows) + 1.3))
    for i, (label, vals, where) in enumerate(rows):
        y = len(rows) - 1 - i
        colour = "0.2" if i == 0 else ("C0" if where == "CPU" else "C1")
        mean = sum(vals) / len(vals)
        ax.barh(y, mean, height=0.6, color=colour, alpha=0.25)
        ax.plot(vals, [y] * len(vals), "o", ms=3.5, color=colour)
        ax.text(101, y, f"{mean:.1f}%", va="center", fontsize=7.5, color=colour)  # the mean, right of the axes
    ax.axvline(t_mean, color="0.2", lw=0.8)
    ax.axvline(0.9 * t_mean, color="C3", ls="--", lw=1.0, label=f"90% of the teacher ({0.9 * t_mean:.1f}%)")
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{label} [{where}]" if i else label for i, (label, _, where) in enumerate(rows)][::-1])
    ax.tick_params(axis="y", labelsize=8)
    ax.set_xlim(0, 100)
    ax.set_xlabel("stairs 10-17 cm: climbing success per seed, 100 episodes each [%]")
    ax.set_title("g_0 behind pretrained:blind_stairs: every recorded variant", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=130)
    print(a.out)


if __name__ == "__main__":
    main()
