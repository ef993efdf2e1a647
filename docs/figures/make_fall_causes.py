"""Bar chart of what ended the episodes of one or more evaluations (``recipes/evaluate.py`` JSON,
``fall_causes`` per terrain kind; needs matplotlib):

    python docs/figures/make_fall_causes.py OUT.png LABEL=eval.json [LABEL=eval.json ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(argv: list[str]) -> None:
    if len(argv) < 2 or any("=" not in a for a in argv[1:]):
        raise SystemExit(__doc__)
    out, runs = Path(argv[0]), [a.split("=", 1) for a in argv[1:]]
    evals = [(label, json.loads(Path(path).read_text())) for label, path in runs]
    kinds = list(evals[0][1]["by_kind"])
    causes = list(evals[0][1]["fall_causes"])
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.5 * len(kinds), 3.4), sharey=True)
    axes = np.atleast_1d(axes)
    width = 0.8 / len(evals)
    for ax, kind in zip(axes, kinds):
        for i, (label, ev) in enumerate(evals):
            part = ev["by_kind"][kind]
            shares = [part["fall_causes"][c] for c in causes]
            ax.bar(np.arange(len(causes)) + i * width, shares, width,
                   label=f"{label}: {100 * part['success_rate']:.0f}% success")
        ax.set_xticks(np.arange(len(causes)) + width * (len(evals) - 1) / 2, causes, rotation=30)
        ax.set_title(f"{kind}: share of episodes ended by each rule")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8, loc="upper left")
    top = max(ev["by_kind"][k]["fall_causes"][c] for _, ev in evals for k in kinds for c in causes)
    axes[0].set_ylim(0, max(0.1, 1.4 * top))  # room for the legend above the bars
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    print("wrote", out)


if __name__ == "__main__":
    main(sys.argv[1:])
