"""Smoke test: `recipes/train.py +stage=cms` on synthetic logs (native + authors' format), then fine-tune."""

import json
import subprocess
import sys
from pathlib import Path

from torchloco.data import write_authors, write_native
from torchloco.data.synthetic import make_synthetic_log

ROOT = Path(__file__).resolve().parents[2]
TINY = [
    "cms.vision.width_mult=0.5",
    "cms.vision.height=16",
    "cms.vision.width=16",
    "data.history=24",
    "cms.num_threads=1",
]


def _train(tmp_path, name, *overrides):
    cmd = [
        sys.executable,
        str(ROOT / "recipes" / "train.py"),
        "+stage=cms",
        f"hydra.run.dir={tmp_path / name}",
        *TINY,
        *overrides,
    ]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stdout


def test_cms_stage_trains_and_finetunes(tmp_path):
    logs = tmp_path / "logs"
    for i in range(2):
        write_native(
            make_synthetic_log(f"native_{i}", seed=i, episode_s=3.0, height=20, width=24), logs / f"native_{i}"
        )
    authors = make_synthetic_log(
        "rollout_23-05-01_10-00-00", seed=7, n_episodes=1, episode_s=4.0, height=20, width=24, with_velocity=False
    )
    write_authors(authors, tmp_path / "robot" / authors.name)
    summary, stdout = _train(
        tmp_path,
        "train",
        f"data.logs=[{logs},{tmp_path / 'robot'}]",
        "cms.epochs=2",
        "data.val_runs=[native_1]",
        f"data.buffer_dir={tmp_path / 'buffer'}",
    )
    assert summary["stage"] == "cms" and summary["runs"]["val"] == ["native_1"]
    assert summary["label_modes"]["rollout_23-05-01_10-00-00"] == "time/time"  # no velocity in that format
    assert summary["label_modes"]["native_0"] == "distance/odometry"
    assert summary["samples"]["train"] > 0 and summary["val_cms_error"] is not None
    assert "epoch 2/2" in stdout and Path(summary["checkpoint"]).is_file()
    assert list((tmp_path / "train").rglob("*.csv"))  # TorchRL CSV logger
    assert (tmp_path / "buffer" / "cms_runs.json").is_file()
    assert not list((tmp_path / "train").glob("buffer_scratch*"))  # the working copy went with the run

    ft, stdout = _train(
        tmp_path,
        "finetune",
        f"data.logs=[{logs / 'native_0'}]",
        "data.val_fraction=0",
        f"cms.finetune.checkpoint={summary['checkpoint']}",
        "cms.finetune.last_k=3",
        "cms.finetune.epochs=1",
    )
    assert ft["finetune"] and ft["epochs"] == 1 and ft["runs"]["val"] == []
    assert "fine-tuning ['fc1', 'fc2', 'fc3']" in stdout
