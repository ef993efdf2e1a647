"""Smoke test of the recipes as people run them: train the blind stage for two tiny iterations, then
evaluate its checkpoint (``train.py +stage=eval``) and its export (``evaluate.py``), each in a subprocess.

About a minute on one CPU core (most of it interpreter start-up and env builds).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 150  # [s] per subprocess


def run(args, check=True):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    if check and proc.returncode != 0:
        raise AssertionError(f"{args[0]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def last_json(stdout: str) -> dict:
    lines = [ln for ln in stdout.strip().splitlines() if ln.strip()]
    assert lines, "no output"
    return json.loads(lines[-1])


@pytest.fixture(scope="module")
def blind_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("blind")
    proc = run(
        [
            "recipes/train.py",
            "+stage=blind",
            "device=cpu",
            "algo.num_envs=4",
            "algo.steps_per_env=16",
            "train.max_frames=128",
            "train.num_workers=1",
            "env.action_scale=0.4",
            f"hydra.run.dir={out}",
        ]
    )
    return out, proc


def test_blind_recipe_trains_checkpoints_and_exports(blind_run):
    out, proc = blind_run
    summary = last_json(proc.stdout)
    assert summary["stage"] == "blind" and summary["frames"] == 128 and summary["iterations"] == 2
    assert summary["stopped_by"] == "max_frames"
    assert summary["physics_overflow"] == 0.0  # no contact dropped for want of solver capacity
    assert "[blind] it 1 |" in proc.stdout + proc.stderr  # the progress line
    # where the policy is and how to evaluate it, just before the summary
    said = proc.stdout.strip().splitlines()[-3:-1]
    assert said[0] == f"[blind] policy: {summary['export']}"
    assert said[1].endswith(f"recipes/evaluate.py --checkpoint {summary['export']} --command 0.45 0")
    ckpt, export = Path(summary["checkpoint"]), Path(summary["export"])
    assert ckpt.is_file() and ckpt.parent == out / "checkpoints"
    assert export == out / "export" / "policy.pt" and export.is_file() and export.with_suffix(".json").is_file()
    assert (out / "logs" / "csv").is_dir()
    trained = {"action_scale": 0.4, "action_clip": 1.0, "action_delay": 2}  # the run's env.action_scale=0.4
    layout = json.loads(export.with_suffix(".json").read_text())
    assert layout["actuation"] == trained
    assert layout["commands"]["stairs_wz"] == [-0.2, 0.2]  # the command rule it was trained under


def test_eval_stage_on_the_checkpoint(blind_run):
    out, proc = blind_run
    ckpt = last_json(proc.stdout)["checkpoint"]
    res = run(
        [
            "recipes/train.py",
            "+stage=eval",
            "device=cpu",
            f"eval.checkpoint={ckpt}",
            "eval.episodes=2",
            "env.episode_length=50",
            "+env.commands.stairs_wz=[-0.4,0.4]",
            f"hydra.run.dir={out / 'eval'}",
        ]
    )
    s = last_json(res.stdout)
    # another command rule than in training: evaluated as asked, with a note and a record of it
    assert "env.commands.stairs_wz=[-0.2, 0.2] (here: [-0.4, 0.4])" in res.stderr
    assert s["settings"]["trained_commands_differ"] == {"stairs_wz": [[-0.2, 0.2], [-0.4, 0.4]]}
    assert s["stage"] == "eval" and s["policy"] == "checkpoint" and s["trained_stage"] == "blind"
    assert s["episodes"] == 2 and s["settings"]["episode_length"] == 50 and s["settings"]["curriculum"] is False
    assert s["terrain"]["name"] == "flat" and s["by_kind"]["flat"]["episodes"] == 2
    for k in ("success_rate", "time_to_fall", "fall_rate"):
        assert 0.0 <= s[k] <= 1.0
    for k in ("distance", "vx_error", "smoothness", "energy"):
        assert isinstance(s[k], float) and abs(s[k]) < 1e6
    assert 1 <= s["episode_length"] <= 50 and s["steps"] <= 50
    assert 0.0 <= s["physics_overflow"] <= 1.0


def test_evaluate_recipe_on_the_export_with_pictures(blind_run):
    out, proc = blind_run
    export = last_json(proc.stdout)["export"]
    video, strip, rows = out / "fig" / "stairs.mp4", out / "fig" / "stairs.png", out / "episodes.csv"
    res = run(
        [
            "recipes/evaluate.py",
            "--checkpoint",
            export,
            "--device",
            "cpu",
            "--terrain",
            "stairs",
            "--kinds",
            "stairs_up",
            "--stair-height",
            "0.10",
            "0.17",
            "--episodes",
            "2",
            "--episode-length",
            "50",
            "--video",
            str(video),
            "--strip",
            str(strip),
            "--episodes-csv",
            str(rows),
            "--terminations",
            "released",
        ]
    )
    s = last_json(res.stdout)
    assert s["policy"] == "exported" and s["episodes"] == 2
    assert s["settings"]["terminations"] == "released"
    assert s["terrain"] == {"name": "stairs", "mix": {"stairs_up": 1.0}, "step_height": [0.10, 0.17]}
    assert set(s["by_kind"]) == {"stairs_up"}
    assert s["recording"]["terrain_kind"] == "stairs_up" and s["recording"]["steps"] >= 1
    # evaluated under the action scale it was trained with, not the config's default
    assert s["settings"]["actuation"]["action_scale"] == 0.4
    assert "using the policy's env.action_scale=0.4 (config: 0.45)" in res.stderr
    assert 0 < video.stat().st_size < 2**20 and 0 < strip.stat().st_size < 2**20
    assert cv2.imread(str(strip)) is not None
    assert len(rows.read_text().strip().splitlines()) == 1 + 2


def test_corrupted_checkpoint_gets_a_clear_error(tmp_path):
    bad = tmp_path / "ckpt_broken.pt"
    bad.write_bytes(b"\x00not a checkpoint")
    res = run(["recipes/evaluate.py", "--checkpoint", str(bad), "--episodes", "2"], check=False)
    assert res.returncode != 0
    assert f"checkpoint {str(bad)!r} is corrupted or not a torch file" in res.stderr
    assert "Traceback" not in res.stderr
    res = run(
        ["recipes/train.py", "+stage=eval", f"eval.checkpoint={bad}", f"hydra.run.dir={tmp_path / 'h'}"], check=False
    )
    assert res.returncode != 0 and "is corrupted or not a torch file" in res.stderr


def test_summary_line_is_strict_json():
    import json
    import math

    from torchloco.configutil import strict_json

    line = json.dumps(strict_json({"fall_rate": math.nan, "nested": [math.inf, 1.0], "ok": 2}))
    assert json.loads(line, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c))) == {
        "fall_rate": None,
        "nested": [None, 1.0],
        "ok": 2,
    }


def test_ctrl_c_names_the_checkpoint_to_resume_from(tmp_path):
    """SIGINT (Ctrl-C) during training: exit 130 with the newest checkpoint and the resume command, no
    traceback, and the checkpoints already written intact."""
    import signal
    import time

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    args = ["recipes/train.py", "+stage=blind", "device=cpu", "algo.num_envs=4", "algo.steps_per_env=16"]
    args += ["train.max_frames=100000000", "train.num_workers=1", "train.checkpoint_every=1", "train.loggers=[]"]
    proc = subprocess.Popen(
        [sys.executable, *args, f"hydra.run.dir={tmp_path}"], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + TIMEOUT
    while not list((tmp_path / "checkpoints").glob("ckpt_*.pt")) and time.monotonic() < deadline:
        time.sleep(0.5)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    newest = sorted((tmp_path / "checkpoints").glob("ckpt_*.pt"))[-1]
    assert f"[blind] continue with the same command and train.resume={newest}" in err
    from torchloco.checkpoint import load_checkpoint

    assert load_checkpoint(newest)["frames"] > 0
