"""Draws docs/figures/adaptation_diagram.png: in simulation mu and delta feed the policy head from
privileged inputs; on a robot g_0 replaces them, reading the proprio history.

    python docs/figures/make_adaptation_diagram.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402


def box(ax, x, y, text, color, w=1.9, h=0.62):
    ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.03", fc=color, ec="0.3"))
    ax.text(x, y, text, ha="center", va="center", fontsize=8.5)


def arrow(ax, x0, y0, x1, y1, style="-|>", color="0.25", ls="-"):
    ax.annotate("", xy=(x1, y1), xytext=(x0, y0), arrowprops=dict(arrowstyle=style, color=color, lw=1.1, ls=ls))


fig, ax = plt.subplots(figsize=(8.0, 3.3), dpi=110)
ax.set_xlim(0, 10)
ax.set_ylim(0, 4.2)
ax.axis("off")
priv, robot, net, head = "#f6d5cf", "#d5e8d4", "#dae8fc", "#fff2cc"
box(ax, 1.1, 3.5, "e_t (23)\nprivileged", priv)
box(ax, 1.1, 2.6, "h_t (2)\nprivileged", priv)
box(ax, 3.5, 3.5, "mu", net, w=1.2)
box(ax, 3.5, 2.6, "delta", net, w=1.2)
box(ax, 1.1, 1.0, "proprio_history\n[50, 42]", robot)
box(ax, 3.5, 1.0, "g_0\nLinear + 3 x Conv1d", net, w=1.9)
box(ax, 6.0, 2.3, "z_t (8)\ngamma_t (1)", "white", w=1.5)
box(ax, 6.0, 1.0, "proprio (42)", robot, w=1.5)
box(ax, 8.5, 1.8, "policy head\n(frozen)\n-> 12 joint targets", head, w=2.0, h=0.9)
for y in (3.5, 2.6):
    arrow(ax, 2.05, y, 2.9, y, color="#b85450")
arrow(ax, 4.1, 3.5, 5.25, 2.45, color="#b85450")
arrow(ax, 4.1, 2.6, 5.25, 2.35, color="#b85450")
arrow(ax, 2.05, 1.0, 2.55, 1.0, color="#82b366")
arrow(ax, 4.45, 1.1, 5.25, 2.15, color="#82b366")
arrow(ax, 6.75, 2.3, 7.5, 1.95)
arrow(ax, 6.75, 1.0, 7.5, 1.6)
ax.text(3.5, 4.1, "simulation: teacher (labels)", ha="center", fontsize=9, color="#b85450")
ax.text(2.6, 0.2, "robot: g_0 (trained by DAgger to match the teacher)", ha="center", fontsize=9, color="#4d7a3d")
out = Path(__file__).with_name("adaptation_diagram.png")
fig.savefig(out, bbox_inches="tight")
print(out)
