"""Smoke test of ``recipes/table1.py`` as people run it, on the real env with tiny sizes: lookahead policies
at two distances trained from pretrained:blind_stairs for one iteration each, every policy evaluated on
the three test terrains (stairs, mixed, flat ground at 0.45 m/s) with two seeds, the table, its JSON and its figure written; a second call reuses
everything. About a minute on one CPU core."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 300  # [s] per subprocess
TINY = [
    "train.init_from=pretrained:blind_stairs",
    "device=cpu",
    "env.action_scale=[0.45,0.8,0.8]",
    "algo.num_envs=4",
    "algo.steps_per_env=16",
    "algo.epochs=1",
    "algo.minibatches=2",
    "train.max_frames=64",
    "train.num_workers=1",
    "train.loggers=[csv]",
    "env.episode_length=30",
    "table1.distances=[0.05,0.15]",
    "table1.eval_seeds=[0,1]",
    "table1.episodes=2",
]


def run(args, check=True):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "recipes/table1.py", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"table1.py failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    return out, run([*TINY, f"table1.out_dir={out}"])


def test_the_sweep_trains_evaluates_and_writes_the_table(sweep):
    out, proc = sweep
    s = last_json(proc.stdout)
    assert s["stage"] == "table1" and s["complete"] and s["missing"] == []
    assert s["rows"] == ["blind", "lookahead_5cm_seed0", "lookahead_15cm_seed0"]
    assert s["trained"] == ["lookahead_5cm_seed0", "lookahead_15cm_seed0"] and s["evaluations"] == 3 * 3 * 2
    assert "started from the blind policy pretrained:blind_stairs" in proc.stdout
    table = json.loads((out / "table1.json").read_text())
    assert [r["lookahead_cm"] for r in table["rows"]] == [0, 5, 15]
    for r in table["rows"]:
        for test in ("stairs", "mixed", "flat"):
            cell = r["results"][test]
            assert cell["episodes"] == 4 and cell["success_rate"]["n"] == 2
            assert 0 <= cell["success_rate"]["mean"] <= 1 and 0 <= cell["time_to_fall"]["mean"] <= 1
            assert cell["smoothness"]["mean"] > 0
    assert table["settings"]["start"] == "the blind actor, gamma_ahead weights at zero"
    ev = json.loads((out / "eval" / "lookahead_15cm_seed0_stairs_seed1.json").read_text())
    assert ev["terrain"]["mix"] == {"stairs_up": 1.0, "stairs_down": 1.0} and ev["terrain"]["step_height"] == [
        0.10,
        0.17,
    ]
    assert ev["settings"]["seed"] == 1 and ev["trained_stage"] == "lookahead" and ev["episodes"] == 2
    assert "priv/h_ahead" in ev["inputs"]
    flat = json.loads((out / "eval" / "blind_flat_seed0.json").read_text())
    assert flat["terrain"]["mix"] == {"flat": 1.0} and flat["settings"]["command"] == [0.45, 0.0]
    md = (out / "table1.md").read_text()
    assert "| 0 cm (blind) |" in md and "| 15 cm |" in md and "## mixed" in md
    assert " | 58 | " in md and " | 0.95 | " in md and " | 4.73 | " in md and " | 30.77 |" in md  # the paper's beside
    flat_md = md[md.index("## flat") :]
    assert " | 58 | " not in flat_md and "| 0 cm (blind) |" in flat_md  # nothing in the paper to compare with
    assert (out / "table1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_second_call_reuses_every_run_and_evaluation(sweep):
    out, _ = sweep
    files = sorted((out / "train").rglob("*.pt")) + sorted((out / "eval").glob("*.json"))
    before = {p: p.stat().st_mtime_ns for p in files}
    proc = run([*TINY, f"table1.out_dir={out}"])
    s = last_json(proc.stdout)
    assert s["complete"] and s["trained"] == [] and s["evaluations"] == 0 and s["evaluations_reused"] == 18
    assert "[lookahead] it" not in proc.stdout  # no training iteration
    assert {p: p.stat().st_mtime_ns for p in files} == before


def test_a_distance_the_env_cannot_measure_is_a_clear_error(tmp_path):
    proc = run([*TINY, "table1.distances=[0.15,0.02]", f"table1.out_dir={tmp_path}"], check=False)
    assert proc.returncode != 0
    assert (
        "table1.distances: 0.02 m cannot be a lookahead distance (lookahead = 0.02; expected >= 0.05 [m]" in proc.stderr
    )
    assert "Traceback" not in proc.stderr and not (tmp_path / "train").exists()
