"""Draws docs/figures/adaptation_cpu_learning_curve.png: g_0's on-policy latent errors and the share of
the teacher's latents over the CPU adaptation run (experiments/adaptation_blind_stairs_cpu/logs).

    python docs/figures/make_adaptation_curve.py
"""

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT / "experiments" / "adaptation_blind_stairs_cpu" / "logs"


def series(name: str) -> tuple[list[float], list[float]]:
    with open(LOGS / f"{name}.csv") as f:
        rows = [(float(a) / 1e6, float(b)) for a, b in csv.reader(f)]
    return [r[0] for r in rows], [r[1] for r in rows]


def smooth(y: list[float], k: int = 9) -> list[float]:
    return [sum(y[max(0, i - k + 1) : i + 1]) / len(y[max(0, i - k + 1) : i + 1]) for i in range(len(y))]


fig, (a0, a1) = plt.subplots(2, 1, figsize=(6.4, 4.2), sharex=True, dpi=100)
for name, label in (("mse_z", "z (8 values)"), ("mse_gamma", "gamma_t")):
    x, y = series(name)
    a0.plot(x, smooth(y), label=label)
a0.set_ylabel("on-policy MSE")
a0.set_yscale("log")
a0.legend(frameon=False)
a0.set_title("g_0 for pretrained:blind_stairs, 2-core CPU, 55 minutes", fontsize=10)
x, y = series("teacher_share")
a1.plot(x, y, color="0.3", label="robots on the teacher's latents")
x, y = series("lr")
a1.plot(x, [v / 5e-3 for v in y], color="tab:green", ls="--", label="learning rate / 5e-3")
a1.set_xlabel("frames [M]")
a1.set_ylabel("share")
a1.legend(frameon=False, fontsize=8)
out = ROOT / "docs" / "figures" / "adaptation_cpu_learning_curve.png"
fig.tight_layout()
fig.savefig(out)
print(out)
