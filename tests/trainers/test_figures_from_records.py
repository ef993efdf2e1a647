"""The lifelong and prism figures redraw from the JSON a run wrote (the records under experiments/), and every
reference line's legend entry carries its value: two lines at nearly the same height stay readable."""

import json
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

from torchloco.trainers import closed_loop, lifelong_report, prism  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _labels(monkeypatch):
    seen = {}
    real = closed_loop.plot_rounds

    def spy(path, x, series, **kw):
        seen.update(series=list(series), lines=dict(kw.get("lines") or {}))
        return real(path, x, series, **kw)

    monkeypatch.setattr(lifelong_report, "plot_rounds", spy)
    monkeypatch.setattr(prism, "plot_rounds", spy)
    return seen


def test_lifelong_figure_redraws_from_days_json(tmp_path, monkeypatch):
    seen = _labels(monkeypatch)
    report = json.loads((ROOT / "experiments/lifelong_mixed_cpu/days.json").read_text())
    out = lifelong_report.draw(tmp_path / "days.png", report)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert seen["series"][0] == "vision system (held-out)" and len(seen["lines"]) == 4
    assert lifelong_report.draw(tmp_path / "none.png", {**report, "days": []}) is None


def test_prism_figure_redraws_from_prism_json(tmp_path, monkeypatch):
    seen = _labels(monkeypatch)
    report = json.loads((ROOT / "experiments/prism_stairs_cpu/prism.json").read_text())
    assert prism.draw(tmp_path / "prism.png", report).is_file()
    assert seen["lines"] == {"camera as trained": report["reference_success"]}


def test_reference_lines_are_labelled_with_their_values(tmp_path, monkeypatch):
    labels = []
    from matplotlib.axes import Axes

    real = Axes.axhline
    monkeypatch.setattr(Axes, "axhline", lambda self, y, **kw: labels.append(kw.get("label")) or real(self, y, **kw))
    closed_loop.plot_rounds(tmp_path / "f.png", [0, 1], {"a": [0.4, 0.5]}, xlabel="x", title="t",
                            lines={"day-0": 0.433, "perfect": 0.44})  # fmt: skip
    assert labels == ["day-0: 43%", "perfect: 44%"]
