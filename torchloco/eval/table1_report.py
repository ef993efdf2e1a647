"""Table I from the evaluations (:mod:`torchloco.eval.table1`): each metric's mean and spread per row and
test terrain, written as ``table1.json``, ``table1.md`` (the paper's numbers beside ours) and ``table1.png``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from torchloco.eval.table1_config import EXTRA_METRICS, METRICS, PAPER, Row, Table1Config
from torchloco.configutil import write_json


def spread(values: list[float]) -> dict[str, Any]:
    """Mean, standard deviation (with n - 1; 0 for one value), min, max and the values themselves."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0, "values": []}
    n = len(vals)
    mean = sum(vals) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in vals) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "std": std, "min": min(vals), "max": max(vals), "n": n, "values": vals}


def aggregate(evaluations: list[dict]) -> dict[str, dict[str, Any]]:
    """Each metric over ``evaluations`` (the summaries of one row on one test terrain)."""
    out = {m: spread([e.get(m) for e in evaluations]) for m in METRICS}
    for m in EXTRA_METRICS:
        if any(m in e for e in evaluations):
            out[m] = spread([e.get(m) for e in evaluations])
    out["episodes"] = sum(int(e.get("episodes", 0)) for e in evaluations)
    return out


def merge_rows(rows: list[Row], results: dict[str, dict[str, list[dict]]], tc: Table1Config) -> list[dict[str, Any]]:
    """One entry per distance: the training seeds of a distance are pooled (their evaluations together)."""
    out = []
    for cm in sorted({r.cm for r in rows}):
        mine = [r for r in rows if r.cm == cm]
        per_test = {}
        for test in tc.tests:
            evals = [e for r in mine for e in results.get(r.run_name, {}).get(test, [])]
            if evals:
                per_test[test] = aggregate(evals)
        out.append(
            {
                "lookahead_cm": cm,
                "name": mine[0].name,
                "policies": [r.policy for r in mine],
                "training": [r.training for r in mine if r.training is not None],
                "results": per_test,
                "paper": PAPER.get(cm),
            }
        )
    return out


def _cell(stat: dict[str, Any] | None, scale: float = 1.0, digits: int = 2) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    return f"{scale * stat['mean']:.{digits}f} ± {scale * stat['std']:.{digits}f}"


def _paper(cm: int, metric: str, shown: bool = True) -> str:
    p = PAPER.get(cm) if shown else None
    if p is None:
        return "—"
    return f"{100 * p[metric]:.0f}" if metric == "success_rate" else f"{p[metric]:.2f}"


def test_description(tc: Table1Config, test: str) -> str:
    r = tc.tests[test]
    kinds = r.get("kinds") or list(tc.terrains[test].get("mix", {}))
    text = ", ".join(kinds)
    if r.get("stair_height"):
        lo, hi = r["stair_height"]
        text += f"; risers {lo:.2f}-{hi:.2f} m"
    if r.get("command"):
        text += f"; command {r['command'][0]:.2f} m/s, {r['command'][1]:.2f} rad/s"
    if r.get("terminations", "training") == "released":
        text += "; the released evaluation's fall rules"
    return text


def markdown(table: dict[str, Any], tc: Table1Config) -> str:
    """Table I as markdown: one section per test terrain, our mean ± std beside the paper's number."""
    s = table["settings"]
    budget = f"{s['max_frames']:,} frames" + (
        f" or {s['max_total_minutes']} minutes" if s.get("max_total_minutes") else ""
    )
    lines = [
        "# Table I: the lookahead distance",
        "",
        f"The blind policy `{tc.blind}` is the 0 cm row; every lookahead policy started from it "
        f"(actor: {s['start']}) and trained for {budget} (training seeds {tc.train_seeds}). Each policy was evaluated "
        f"with deterministic actions over {tc.episodes} episodes per seed, seeds {tc.eval_seeds}; a cell is the mean ± "
        "standard deviation over those evaluations. *paper*: Table I of Loquercio et al. 2023 (its own simulator and "
        "test terrain). Success: the episode lasted 99% of its steps without a fall; time to fall: the share of the "
        "episode survived (1 without a fall); distance: walked along the heading [m]; smoothness: mean change of "
        "joint torque per step, summed over the joints [N m] (lower is smoother; the paper does not give its unit).",
        "",
    ]
    for test in tc.tests:
        lines += [
            f"## {test} ({test_description(tc, test)})",
            "",
            "| lookahead | success [%] | paper | time to fall | paper | distance [m] | paper | smoothness | paper |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in table["rows"]:
            res = r["results"].get(test, {})
            label = f"{r['lookahead_cm']} cm" + (" (blind)" if r["lookahead_cm"] == 0 else "")
            cells = [label]
            for m, scale, digits in (
                ("success_rate", 100.0, 1),
                ("time_to_fall", 1.0, 3),
                ("distance", 1.0, 2),
                ("smoothness", 1.0, 2),
            ):
                cells += [_cell(res.get(m), scale, digits), _paper(r["lookahead_cm"], m, test in tc.paper_tests)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if table["missing"]:
        lines += ["Not yet done: " + ", ".join(table["missing"]) + " (call the recipe again).", ""]
    return "\n".join(lines)


def figure(table: dict[str, Any], tc: Table1Config, path: Path) -> Path:
    """The four columns against the lookahead distance: one line per test terrain (error bars: std over
    seeds), the paper's numbers dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("success_rate", "success [%]", 100.0),
        ("time_to_fall", "time to fall", 1.0),
        ("distance", "distance [m]", 1.0),
        ("smoothness", "smoothness [N m]", 1.0),
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.2))
    for ax, (metric, label, scale) in zip(axes, panels):
        for i, test in enumerate(tc.tests):
            pts = [
                (r["lookahead_cm"], r["results"][test][metric])
                for r in table["rows"]
                if test in r["results"] and r["results"][test][metric]["mean"] is not None
            ]
            if pts:
                x = [p[0] for p in pts]
                y = [scale * p[1]["mean"] for p in pts]
                e = [scale * p[1]["std"] for p in pts]
                ax.errorbar(x, y, yerr=e, fmt="o-", ms=4, capsize=3, color=f"C{i}", label=test)
        paper = sorted(PAPER.items())
        ax.plot([cm for cm, _ in paper], [scale * v[metric] for _, v in paper], "x--", color="0.45", label="paper")
        ax.set_xlabel("lookahead [cm]")
        ax.set_title(label, fontsize=10)
        ax.set_xticks(sorted({0, *PAPER, *(r["lookahead_cm"] for r in table["rows"])}))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Table I: {tc.episodes} episodes x seeds {tc.eval_seeds} per point", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_outputs(
    rows: list[Row],
    results: dict[str, dict[str, list[dict]]],
    tc: Table1Config,
    settings: dict,
    missing: list[str],
    log: Callable[[str], None],
) -> dict[str, Any]:
    """``table1.json``, ``table1.md`` and ``table1.png`` in ``out_dir`` from what is done so far."""
    out = Path(tc.out_dir)
    table = {
        "settings": settings,
        "rows": merge_rows(rows, results, tc),
        "paper": {str(k): v for k, v in PAPER.items()},
        "complete": not missing,
        "missing": missing,
    }
    paths = {"json": out / "table1.json", "markdown": out / "table1.md", "figure": None}
    write_json(paths["json"], table)
    paths["markdown"].write_text(markdown(table, tc))
    if tc.figure:
        try:
            paths["figure"] = figure(table, tc, out / "table1.png")
        except ImportError as err:  # the table does not need the figure
            log(f"no figure: {err} (pip install -e '.[figures]')")
    return {"table": table, **{k: str(v) if v else None for k, v in paths.items()}}
