"""What the lifelong stage (:mod:`torchloco.trainers.lifelong`) writes after each day: ``days.json`` (every day done,
and the evaluations beside the days) and ``success_by_day.png``, the paper's Fig. 4."""

from __future__ import annotations

from pathlib import Path

from torchloco.configutil import write_json
from torchloco.trainers.closed_loop import plot_rounds, read_json, success_of

DONE = "DONE.json"
"""A day's marker, written last: the day is done only once it exists."""


def days_done(run_dir: Path) -> int:
    """Days done in ``run_dir`` (their markers are there), counted from day 0.

    Raises:
        ValueError: a later day has a marker and an earlier one has none (a run_dir put together by hand).
    """
    marked = sorted(int(m.parent.name[4:]) for m in run_dir.glob(f"day_*/{DONE}") if m.parent.name[4:].isdigit())
    n = 0
    while n in marked:
        n += 1
    if any(d > n for d in marked):
        raise ValueError(
            f"{str(run_dir)!r}: days {marked} are marked done but day {n} is not; a day builds on the days before it"
        )
    return n


LINES = {
    "baseline": "day-0 policy, no vision",
    "ceiling": "lookahead, simulator's gamma_{t+dt} (ceiling)",
    "perfect_vision": "lookahead + g_0, simulator's gamma_{t+dt}",
    "untrained": "lookahead + g_0 + untrained g_i",
}
"""The evaluations beside the days (``<run_dir>/<name>/eval.json``) and their labels in the figure."""


def line_summary(ev: dict) -> dict:
    """A line's entry in ``days.json``: its success numbers (and the untrained ``g_i``'s CMS error)."""
    return {**success_of(ev), **({"val_cms_error": ev["val_cms_error"]} if "val_cms_error" in ev else {})}


def write_report(run_dir: Path, lines: dict[str, dict]) -> Path | None:
    """``days.json`` and ``success_by_day.png`` from the days marked done; ``lines``: the evaluations beside
    the days (``baseline``, ``ceiling``, ``untrained``)."""
    records = [read_json(run_dir / f"day_{d:02d}" / DONE) for d in range(days_done(run_dir))]
    report = {"days": records, **{name: line_summary(lines[name]) if name in lines else None for name in LINES}}
    write_json(run_dir / "days.json", report)
    return draw(run_dir / "success_by_day.png", report)


def draw(path: Path, report: dict) -> Path | None:
    """The success-by-day figure of a ``days.json`` (``report``); None without days (or without matplotlib).

    python -c "import json, torchloco.trainers.lifelong_report as r; r.draw('fig.png', json.load(open('days.json')))"
    """
    records = report["days"]
    if not records:
        return None
    x = [r["day"] for r in records]
    series = {"vision system (held-out)": [r["success_rate"] for r in records]}
    if any(r.get("success_rate_climbing") is not None for r in records):  # a robot standing before the stairs survives
        series["climbing counted (up-stairs must gain 5 cm)"] = [r.get("success_rate_climbing") for r in records]
    for kind in sorted({k for r in records for k in r["by_kind"]}):
        series[kind] = [r["by_kind"].get(kind) for r in records]
    drawn = {label: report[name]["success_rate"] for name, label in LINES.items() if report.get(name)}
    return plot_rounds(
        Path(path),
        x,
        series,
        xlabel="day (g_i trained on days 0..day)",
        title="Lifelong CMS: held-out success by day",
        lines=drawn or None,
        lower=("val CMS error", [r["val_cms_error"] for r in records]),
    )
