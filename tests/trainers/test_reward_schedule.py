"""train.reward_schedule on the stand-in env: an entry applies after the iteration that reaches its frames,
in every worker, survives a resume, and bad entries are errors naming the value."""

import functools
import re

import pytest
from torchrl.envs import ParallelEnv

from helpers import point_env
from torchloco.envs.make import set_reward_scales
from torchloco.checkpoint import load_checkpoint
from torchloco.trainers.ppo import EnvFns, PPOTrainer, train_config
from torchloco.trainers.reward_schedule import parse_reward_schedule, scales_through

FNS = EnvFns(
    point_env.make_env, point_env.curriculum_update, point_env.curriculum_state, point_env.load_curriculum_state
)
FNS_SCHED = EnvFns(
    point_env.make_env,
    point_env.curriculum_update,
    point_env.curriculum_state,
    point_env.load_curriculum_state,
    set_reward_scales=point_env.set_reward_scales,
)
SMALL_MODEL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}


def make_cfg(run_dir, iterations=2, num_envs=16, steps=8, **train):
    return {
        "stage": "blind",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": {"num_envs": num_envs, "max_steps": 6},
        "model": dict(SMALL_MODEL),
        "algo": {"num_envs": num_envs, "steps_per_env": steps, "epochs": 1, "minibatches": 2, "lr": 1e-3},
        "train": {
            "max_frames": num_envs * steps * iterations,
            "checkpoint_every": 1,
            "keep_last": 2,
            "num_workers": 1,
            "loggers": [],
            "export": False,
            **train,
        },
    }


PER_ITER = 16 * 8  # frames per iteration of make_cfg's defaults
OFF_LATERAL = [{"frames": 2 * PER_ITER, "scales": {"lateral": 0}}]


def train(cfg, fns=FNS_SCHED):
    lines = []
    tr = PPOTrainer(cfg, env_fns=fns, log_fn=lines.append)
    try:
        summary = tr.train()
    finally:
        tr.close()
    return tr, summary, lines


def lateral_terms(tr):
    return [h["reward_terms/lateral"] for h in tr.history]


def test_an_entry_applies_after_the_iteration_that_reaches_its_frames(tmp_path):
    cfg = make_cfg(tmp_path, iterations=4, reward_schedule=OFF_LATERAL)
    tr, summary, lines = train(cfg)
    lat = lateral_terms(tr)
    assert lat[0] < 0 and lat[1] < 0  # collected before the threshold: the term at scale 1
    assert lat[2] == 0 and lat[3] == 0  # iteration 2 reached 256 frames: batches 3 and 4 without it
    assert tr.env.reward_scales == {"tracking": 1.0, "lateral": 0.0}
    said = [ln for ln in lines if "reward schedule" in ln]
    assert said == ["[blind] reward schedule: lateral 1 -> 0 from 256 frames on (train.reward_schedule[0], frames 256)"]
    assert summary["scheduled_reward_scales"] == {"lateral": 0.0}
    assert load_checkpoint(summary["checkpoint"])["scheduled_reward_scales"] == {"lateral": 0.0}


def test_an_entry_between_iterations_applies_after_the_first_iteration_past_it(tmp_path):
    sched = [{"frames": PER_ITER + 1, "scales": {"lateral": 0.5}}, {"frames": 3 * PER_ITER, "scales": {"lateral": 0}}]
    tr, summary, lines = train(make_cfg(tmp_path, iterations=4, reward_schedule=sched))
    lat = lateral_terms(tr)
    assert lat[0] < 0 and lat[1] < 0 and lat[2] < 0 and lat[3] == 0
    assert [ln.split(": ", 1)[1].split(" from")[0] for ln in lines if "reward schedule" in ln] == [
        "lateral 1 -> 0.5",
        "lateral 0.5 -> 0",
    ]


def test_a_resume_past_the_threshold_keeps_the_scheduled_scales(tmp_path):
    _, first, _ = train(make_cfg(tmp_path / "a", iterations=3, reward_schedule=OFF_LATERAL))
    # resumed without the schedule in the config: the checkpoint's scales stay in force
    cfg = make_cfg(tmp_path / "b", iterations=5, resume=first["checkpoint"])
    tr, summary, lines = train(cfg)
    assert tr.env.reward_scales["lateral"] == 0.0 and all(v == 0 for v in lateral_terms(tr))
    assert "[blind] reward schedule: resumed at 384 frames with lateral 1 -> 0" in lines
    assert summary["scheduled_reward_scales"] == {"lateral": 0.0}


def test_a_resume_before_the_threshold_applies_the_entry_later(tmp_path):
    _, first, _ = train(make_cfg(tmp_path / "a", iterations=1, reward_schedule=OFF_LATERAL))
    assert "scheduled_reward_scales" not in load_checkpoint(first["checkpoint"])
    tr, _, lines = train(
        make_cfg(tmp_path / "b", iterations=4, resume=first["checkpoint"], reward_schedule=OFF_LATERAL)
    )
    lat = lateral_terms(tr)  # iterations 2-4 of the run
    assert lat[0] < 0 and lat[1] == 0 and lat[2] == 0
    assert not [ln for ln in lines if "resumed" in ln]


def test_a_schedule_reaches_every_worker(tmp_path):
    def parallel(cfg_env, device, num_workers, seed):
        return ParallelEnv(
            2, [functools.partial(point_env.PointEnv, num_envs=8, max_steps=6, seed=seed + i) for i in range(2)]
        )

    fns = EnvFns(
        parallel, lambda env, frames: None, lambda env: {}, lambda env, state: None, set_reward_scales=set_reward_scales
    )
    cfg = make_cfg(tmp_path, iterations=3, num_workers=2, reward_schedule=OFF_LATERAL)
    tr = PPOTrainer(cfg, env_fns=fns, log_fn=lambda s: None)
    try:
        tr.train()
        per_worker = tr.env.set_reward_scales({})  # a ParallelEnv asks each worker
        assert per_worker == [{"tracking": 1.0, "lateral": 0.0}] * 2
        assert lateral_terms(tr)[-1] == 0  # the mean over both workers' robots
    finally:
        tr.close()


@pytest.mark.parametrize(
    "schedule, message",
    [
        (
            [{"frames": 256, "scales": {"lateral": "-600x"}}],
            "train.reward_schedule[0].scales.lateral = '-600x'; expected a finite number",
        ),
        ([{"frames": 256, "scales": {"lateral": True}}], "scales.lateral = True"),
        ([{"frames": 256, "scales": {"lateral": float("nan")}}], "scales.lateral = nan"),
        (
            [{"frames": 512, "scales": {"lateral": 0}}, {"frames": 256, "scales": {"lateral": 1}}],
            "train.reward_schedule[1].frames = 256 is not above the previous entry's 512",
        ),
        (
            [{"frames": 256, "scales": {"lateral": 0}}, {"frames": 256, "scales": {"tracking": 2}}],
            "reward_schedule[1].frames = 256 is not above",
        ),
        (
            [{"frames": -5, "scales": {"lateral": 0}}],
            "train.reward_schedule[0].frames = -5; expected a positive integer",
        ),
        ([{"frames": "many", "scales": {"lateral": 0}}], "frames = 'many'"),
        ([{"frames": 256, "scales": {}}], "train.reward_schedule[0].scales = {}"),
        ([{"frames": 256}], "train.reward_schedule[0] = {'frames': 256}; expected {frames: N"),
        ({"frames": 256, "scales": {"lateral": 0}}, "expected a list"),
    ],
)
def test_bad_entries_are_errors_naming_the_value(schedule, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        train_config({"reward_schedule": schedule})


def test_a_term_the_env_does_not_compute_is_an_error_before_training(tmp_path):
    cfg = make_cfg(tmp_path, reward_schedule=[{"frames": 256, "scales": {"flat_low_trunk": -600}}])
    with pytest.raises(
        ValueError,
        match=r"train.reward_schedule\[0\] \(frames 256\): 'flat_low_trunk' is not a reward "
        r"term of this env; its terms are \['lateral', 'tracking'\]",
    ):
        PPOTrainer(cfg, env_fns=FNS_SCHED)
    assert not (tmp_path / "checkpoints").exists()


def test_an_env_module_without_set_reward_scales_is_named(tmp_path):
    with pytest.raises(RuntimeError, match="needs set_reward_scales in the environment module"):
        PPOTrainer(make_cfg(tmp_path, reward_schedule=OFF_LATERAL), env_fns=FNS)


def test_scales_through_takes_the_later_entries_over_the_earlier():
    entries = parse_reward_schedule([{"frames": 10, "scales": {"a": 1, "b": 2}}, {"frames": 2.0e1, "scales": {"a": 3}}])
    assert entries[1].frames == 20 and isinstance(entries[1].frames, int)
    assert scales_through(entries, 9) == {} and scales_through(entries, 10) == {"a": 1.0, "b": 2.0}
    assert scales_through(entries, 25) == {"a": 3.0, "b": 2.0}
