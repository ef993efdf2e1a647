"""The PPO trainer on remote collectors (train.collector=ray) on a local 2-CPU Ray instance: a short
run trains, checkpoints and resumes; the curriculum is one across collectors; a killed collector
stops the run with its state saved; bad settings are clear errors."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ray = pytest.importorskip("ray")  # make test installs the ray extra; a bare install skips

from torchloco.checkpoint import load_checkpoint  # noqa: E402
from torchloco.trainers.ppo import PPOTrainer  # noqa: E402
from torchloco.trainers.ray_collection import (  # noqa: E402
    CollectorLost,
    merge_curriculum_states,
    ray_config,
    split_curriculum_state,
)

TESTS = Path(__file__).resolve().parents[1]
REPO = TESTS.parent
SMALL_MODEL = {
    "mu_hidden": [16],
    "delta_hidden": [8],
    "actor_hidden": [32],
    "lookahead_actor_hidden": [32],
    "critic_hidden": [32],
}
ENVS, STEPS = 8, 8
pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def local_ray():
    """One 2-CPU Ray instance for the module, its workers able to import the test helpers."""
    path = os.pathsep.join([str(TESTS), str(REPO), os.environ.get("PYTHONPATH", "")])
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": {"PYTHONPATH": path}}, log_to_driver=False)
    yield
    ray.shutdown()


def make_cfg(run_dir, iterations=2, **train):
    return {
        "stage": "blind",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": {"num_envs": ENVS, "max_steps": 6},
        "model": dict(SMALL_MODEL),
        "algo": {"num_envs": ENVS, "steps_per_env": STEPS, "epochs": 1, "minibatches": 2, "lr": 1e-3},
        "train": {
            "max_frames": ENVS * STEPS * iterations,
            "checkpoint_every": 1,
            "keep_last": 10,
            "loggers": [],
            "export": False,
            "env_module": "helpers.world_levels_env",
            "collector": "ray",
            "ray": {"num_collectors": 2},
            **train,
        },
    }


def remote_policies(trainer):
    return ray.get([c.get_distant_attr.remote("policy") for c in trainer.collection._actors])


def test_a_short_run_trains_checkpoints_and_resumes(local_ray, tmp_path):
    lines = []
    tr = PPOTrainer(make_cfg(tmp_path / "a", iterations=3), log_fn=lines.append)
    try:
        assert tr.env is None and tr.batch_envs == ENVS
        assert any("2 Ray collectors x 4 envs" in line for line in lines)
        summary = tr.train()
        # weights, normaliser statistics included, are the learner's in every collector
        ours = tr.models.policy.state_dict()
        assert any(k.endswith("norm.count") and float(v) > 0 for k, v in ours.items())
        for remote in remote_policies(tr):
            for k, v in remote.state_dict().items():
                torch.testing.assert_close(v, ours[k])
    finally:
        tr.close()
    assert summary["frames"] == 3 * ENVS * STEPS and summary["iterations"] == 3
    assert tr.history[-1]["episodes"] > 0
    ckpt = load_checkpoint(summary["checkpoint"])
    # one curriculum: collector 0 built worlds 0..3 (seed 0), collector 1 worlds 100..103 (seed 1); each climbed 3
    assert ckpt["curriculum"]["world_levels"] == [3, 4, 5, 6, 103, 104, 105, 106]
    assert ckpt["curriculum"]["frames_seen"] == 3 * ENVS * STEPS

    b = PPOTrainer(make_cfg(tmp_path / "b", iterations=4, resume=summary["checkpoint"]), log_fn=lambda s: None)
    try:
        assert b.frames == summary["frames"]
        assert b.collection.curriculum_state() == ckpt["curriculum"]  # each collector got its own slice back
        for remote in remote_policies(b):  # the resumed weights reached the collectors before the first batch
            for k, v in remote.state_dict().items():
                torch.testing.assert_close(v, ckpt["policy"][k])
        resumed = b.train()
    finally:
        b.close()
    assert resumed["frames"] == 4 * ENVS * STEPS
    assert load_checkpoint(resumed["checkpoint"])["curriculum"]["world_levels"] == [4, 5, 6, 7, 104, 105, 106, 107]


def test_a_killed_collector_stops_the_run_with_its_state_saved(local_ray, tmp_path):
    """Not continued on the rest: the run stops, naming the collector, and saves its last complete iteration."""
    lines = []
    tr = PPOTrainer(make_cfg(tmp_path / "a", iterations=20, checkpoint_every=100), log_fn=lines.append)
    victim = tr.collection._where[1]["pid"]

    def log(line):
        lines.append(line)
        if line.startswith("[blind] it 2 "):
            os.kill(victim, signal.SIGKILL)

    tr.log_fn = log
    try:
        with pytest.raises(
            CollectorLost, match=rf"collector 1 of 2 \(pid {victim} .*died while .*train.resume="
        ) as info:
            tr.train()
    finally:
        tr.close()
    assert info.value.index == 1
    assert any("collector 1 of 2" in line for line in lines)
    path = str(info.value).rsplit("train.resume=", 1)[1]
    ckpt = load_checkpoint(path)
    assert ckpt["iteration"] == tr.iteration and 2 <= tr.iteration < 20
    assert ckpt["curriculum"]["world_levels"] == [lv + tr.iteration for lv in [0, 1, 2, 3, 100, 101, 102, 103]]
    assert ckpt["frames"] == tr.iteration * ENVS * STEPS  # a complete checkpoint (resuming one: the test above)


@pytest.mark.parametrize(
    "train, match",
    [
        ({"ray": {"num_collectors": 3}}, r"num_collectors = 3: .*2 CPUs.*room for 2"),
        ({"ray": {"cpus_per_collectr": 1}}, r"unknown keys \['cpus_per_collectr'\]"),
        ({"ray": {"num_collectors": 0}}, r"num_collectors = 0.*expected an integer >= 1"),
        ({"collector": "dask"}, r"train.collector = 'dask'; expected one of"),
    ],
)
def test_bad_settings_are_clear_errors(local_ray, tmp_path, train, match):
    cfg = make_cfg(tmp_path, iterations=1)
    cfg["train"].update(train)
    with pytest.raises(ValueError, match=match):
        PPOTrainer(cfg, log_fn=lambda s: None)


def test_a_local_checkpoint_resumes_on_ray(local_ray, tmp_path):
    """The same per-world list either way: one env's 8 worlds become the two collectors' 4 and 4."""
    local = make_cfg(tmp_path / "local", iterations=1, collector="local", num_workers=1)
    tr = PPOTrainer(local, log_fn=lambda s: None)
    try:
        summary = tr.train()
    finally:
        tr.close()
    saved = load_checkpoint(summary["checkpoint"])["curriculum"]
    assert saved["world_levels"] == [1, 2, 3, 4, 5, 6, 7, 8]
    on_ray = PPOTrainer(make_cfg(tmp_path / "ray", iterations=2, resume=summary["checkpoint"]), log_fn=lambda s: None)
    try:
        assert on_ray.collection.curriculum_state() == saved
    finally:
        on_ray.close()


def test_a_collector_that_cannot_start_names_the_cause(local_ray, tmp_path):
    cfg = make_cfg(tmp_path, iterations=1)
    cfg["env"]["max_steps"] = "soon"  # the stand-in's make_env raises in the collector's process
    with pytest.raises(CollectorLost, match=r"failed to start: .*invalid literal for int\(\) with base 10: 'soon'"):
        PPOTrainer(cfg, log_fn=lambda s: None)


def test_envs_must_split_over_the_collectors(local_ray, tmp_path):
    cfg = make_cfg(tmp_path, iterations=1)
    cfg["env"]["num_envs"] = 7
    with pytest.raises(ValueError, match=r"env.num_envs = 7 does not split over 2 Ray collectors"):
        PPOTrainer(cfg, log_fn=lambda s: None)


def test_curriculum_states_merge_and_split():
    states = [
        {"level": 1, "frames": 5, "world_levels": [0, 1], "world_kinds": ["flat", "stairs_up"]},
        {"level": 1, "frames": 5, "world_levels": [2, 3], "world_kinds": ["stairs_down", None]},
    ]
    merged = merge_curriculum_states(states)
    assert merged == {
        "level": 1,
        "frames": 5,
        "world_levels": [0, 1, 2, 3],
        "world_kinds": ["flat", "stairs_up", "stairs_down", None],
    }
    assert split_curriculum_state(merged, 2, 2) == states
    with pytest.raises(
        RuntimeError, match=r"disagree on the curriculum's 'level': collector 0 has 1, collector 1 has 2"
    ):
        merge_curriculum_states([{"level": 1}, {"level": 2}])
    with pytest.raises(ValueError, match=r"6 world_levels but this run has 4 worlds \(2 Ray collectors x 2\)"):
        split_curriculum_state({"world_levels": [0] * 6}, 2, 2)
    assert ray_config(None).address == "local"


@pytest.mark.timeout(240)
def test_the_recipe_trains_the_blind_stage_on_ray(local_ray, tmp_path):
    """The real env through the recipe, joining the running Ray instance as a cluster (train.ray.address=HOST:PORT)."""
    run = tmp_path / "run"
    address = ray.get_runtime_context().gcs_address
    args = [
        "+stage=blind",
        "train.collector=ray",
        f"train.ray.address={address}",
        "device=cpu",
        f"run_dir={run}",
        "algo.num_envs=8",
        "algo.steps_per_env=8",
        "algo.epochs=1",
        "algo.minibatches=2",
        "train.max_frames=128",
        "train.checkpoint_every=1",
        "train.loggers=[]",
        "env.curriculum.enabled=true",
        "env.curriculum.mode=performance",
        "env.curriculum.flat_steps=0",
    ]
    out = subprocess.run(
        [sys.executable, str(REPO / "recipes" / "train.py"), *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=230,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "2 Ray collectors x 4 envs" in out.stdout
    ckpt = load_checkpoint(next((run / "checkpoints").glob("ckpt_*128.pt")))
    assert ckpt["frames"] == 128 and len(ckpt["curriculum"]["world_levels"]) == 8
    assert len(ckpt["curriculum"]["world_kinds"]) == 8
    assert (run / "export" / "policy.pt").exists()
