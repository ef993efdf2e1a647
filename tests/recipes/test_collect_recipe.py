"""Smoke test: `recipes/train.py +stage=collect` from the command line (conf/stage/collect.yaml, the stage
registry), with the shipped privileged teacher in an analysis run: one log per robot-episode under the run dir."""

import json
import subprocess
import sys
from pathlib import Path

from torchloco.data import find_runs, read_run

ROOT = Path(__file__).resolve().parents[2]


def test_collect_stage_writes_logs(tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "recipes" / "train.py"),
        "+stage=collect",
        f"hydra.run.dir={tmp_path}",
        "collect.policy=pretrained:blind_stairs",
        "collect.allow_privileged=true",
        "collect.seconds=0.3",
        "collect.name_prefix=smoke_",
        "collect.num_workers=1",
        "env.num_envs=2",
        "env.camera.width=32",
        "env.camera.height=24",
        "device=cpu",
    ]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["stage"] == "collect" and summary["latent_source"] == "privileged (mu, delta)"
    assert summary["runs"] == 2 + summary["episodes_ended"] - summary["skipped_no_frame"]
    assert summary["camera"]["width"] == 32 and summary["rate"] > 0
    runs = find_runs(tmp_path / "logs")
    assert len(runs) == summary["runs"] and all(r.name.startswith("smoke_ep") for r in runs)
    logs = [read_run(r) for r in runs]
    assert sum(len(log) for log in logs) == 2 * 30 and {log.meta["policy"] for log in logs} == {
        "pretrained:blind_stairs"
    }
