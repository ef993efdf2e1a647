"""Every preset of conf/experiment/ composes; the blind presets hold their recipes (what `make train` runs)."""

import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from torchloco.trainers.ppo import train_config
from torchloco.trainers.reward_schedule import parse_reward_schedule

ROOT = Path(__file__).resolve().parents[2]
PRESETS = sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml"))


def preset(name, *overrides):
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=[f"+experiment={name}", *overrides])


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_composes(name):
    cfg = preset(name)
    assert cfg.stage
    if cfg.stage in ("blind", "lookahead", "student"):
        train_config(cfg.train)  # the trainer accepts its train node


def test_the_cpu_preset_is_the_30_minute_flat_recipe():
    cfg = preset("blind_flat_cpu")
    assert cfg.stage == "blind" and cfg.device == "cpu" and cfg.algo.name == "ppo_gpu"
    assert cfg.algo.num_envs == cfg.env.num_envs == 512 and cfg.algo.steps_per_env == 24 and cfg.train.num_workers == 2
    assert dict(cfg.env.terrain.mix) == {"flat": 1.0} and not cfg.env.curriculum.enabled
    # ends by itself within 35 minutes: the budget counts from the start of training, with time to spare
    # for the start-up, the final checkpoint and the export
    assert cfg.train.max_total_minutes <= 31 and cfg.train.max_minutes is None


def test_the_gpu_stairs_preset_schedules_the_trunk_term():
    cfg = preset("blind_stairs_gpu")
    assert cfg.algo.name == "ppo_gpu" and cfg.algo.num_envs == cfg.env.num_envs == 8192 and cfg.algo.minibatches == 8
    assert dict(cfg.env.terrain.mix) == {"flat": 0.1, "stairs_up": 0.45, "stairs_down": 0.45}
    assert cfg.env.terrain.chamfer == 0
    cur = cfg.env.curriculum
    assert cur.enabled and cur.mode == "performance" and cur.flat_steps == 40_000_000 and cur.init_max_level == 0
    assert list(cur.levels) == [0.05, 0.075, 0.10, 0.13, 0.16, 0.19, 0.21, 0.23] and cur.min_height == 0.05
    assert dict(cfg.env.reward_scales) == {"forward_overshoot": -60, "flat_low_trunk": -200}
    assert list(cfg.env.action_scale) == [0.45, 0.8, 0.8]
    assert cfg.train.max_frames == 220_200_960 and cfg.train.max_frames % (8192 * 24) == 0
    assert cfg.train.max_total_minutes is None and cfg.train.checkpoint_every == 40 and cfg.train.keep_last == 12
    (entry,) = parse_reward_schedule(train_config(cfg.train).reward_schedule)
    assert entry.frames == 204_472_320 and entry.frames % (8192 * 24) == 0  # the end of iteration 1040
    assert entry.scales == {"flat_low_trunk": -600.0}


def test_the_released_preset_is_the_stage_as_released():
    cfg, stage = preset("blind_released"), None
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        stage = compose("config", overrides=["+stage=blind"])
    assert cfg == stage and cfg.train.max_frames == 1_500_000_000 and cfg.algo.name == "ppo_released"


def test_make_train_picks_presets_that_exist():
    names = set(re.findall(r"blind_\w+", (ROOT / "Makefile").read_text()))
    assert {"blind_stairs_gpu", "blind_flat_cpu"} <= names and names <= set(PRESETS)


def test_the_adaptation_stage_names_every_setting_of_its_trainer():
    """Every field of AdaptationTrainConfig is a key of the stage's adaptation node, so that each one can
    be set from the command line (an override of a key the node lacks is refused by Hydra)."""
    import dataclasses

    from torchloco.trainers.adaptation_config import AdaptationTrainConfig

    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["+stage=adaptation", "adaptation.init_g0_from=pretrained:blind_stairs_g0"])
    assert cfg.adaptation.init_g0_from == "pretrained:blind_stairs_g0"
    assert {f.name for f in dataclasses.fields(AdaptationTrainConfig)} <= set(cfg.adaptation)


@pytest.mark.parametrize("name", ["lookahead_stairs_15cm", "lookahead_stairs_15cm_cpu", "lookahead_15cm"])
def test_lookahead_presets_are_anchored_fine_tunes(name):
    """A lookahead run continues a blind policy, and PPO left alone walks it away from its skill
    (docs/lookahead.md): every lookahead preset anchors the run to its start on every terrain kind it
    trains on, with the fine-tune's smaller steps and a learning-rate floor the schedule can reach."""
    cfg = preset(name)
    im = cfg.algo.imitation
    assert im.enabled and im.reference == "start" and im.rl_weight == 1.0 and im.imitation_weight > 0
    assert set(cfg.env.terrain.mix) <= set(cfg.env.imitation_kinds)
    assert cfg.algo.desired_kl == 0.005 and cfg.algo.min_lr < 1e-5
    assert cfg.train.init_actor_from_blind


def test_the_student_preset_trains_where_its_teacher_ended():
    """The student fine-tunes on the terrain, rewards and actuation the teacher of pretrained:blind_stairs_g0
    (blind_stairs_gpu) had at the end of its run, with worlds over every riser level."""
    cfg, teacher = preset("student_blind_stairs_cpu"), preset("blind_stairs_gpu")
    assert cfg.stage == "student" and cfg.train.init_from == "pretrained:blind_stairs_g0" and cfg.device == "cpu"
    assert dict(cfg.env.terrain.mix) == dict(teacher.env.terrain.mix) and cfg.env.terrain.chamfer == 0
    assert list(cfg.env.action_scale) == list(teacher.env.action_scale)
    (last,) = parse_reward_schedule(train_config(teacher.train).reward_schedule)
    assert dict(cfg.env.reward_scales) == {**dict(teacher.env.reward_scales), **last.scales}
    cur, theirs = cfg.env.curriculum, teacher.env.curriculum
    assert list(cur.levels) == list(theirs.levels) and cur.mode == theirs.mode and cur.min_height == theirs.min_height
    assert cur.flat_steps == 0 and cur.init_max_level == len(cur.levels) - 1
    assert cfg.env.proprio_history == 50  # g_0's
    # held to its start everywhere: unanchored, the student learns to stand still on the stairs
    assert cfg.algo.imitation.enabled and cfg.algo.imitation.reference == "start"
    assert set(cfg.env.imitation_kinds) >= set(cfg.env.terrain.mix)
    assert cfg.algo.num_envs == cfg.env.num_envs == 512 and cfg.train.num_workers == 2


def test_the_paper_terrain_presets_train_on_one_terrain():
    """Table I's 0 cm row must have seen the lookahead rows' terrain: blind_mixed_gpu (behind
    pretrained:blind_mixed) trains on the mix lookahead_15cm trains on, conf/terrain/mixed.yaml's, and so does the
    g_0 of that lookahead policy. The blind fine-tune is held to its climb on the stairs only, so that PPO is free
    to learn the fractal ground its start never saw, and its screen scores the mixed terrain."""
    blind, look, g0 = preset("blind_mixed_gpu"), preset("lookahead_15cm"), preset("adaptation_lookahead_15cm")
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        mixed = compose("terrain/mixed")["terrain"]
    for cfg in (blind, look, g0):
        assert dict(cfg.env.terrain.mix) == dict(mixed.mix) and cfg.env.terrain.chamfer == mixed.chamfer
    assert blind.stage == "blind" and blind.train.init_from == "pretrained:blind_stairs"
    assert look.train.init_from == "pretrained:blind_mixed_ckpt" and g0.train.init_from == "pretrained:lookahead_15cm"
    im = blind.algo.imitation
    assert im.enabled and im.reference == "init_from" and set(blind.env.imitation_kinds) == {"stairs_up", "stairs_down"}
    assert blind.select.score == "mixed" and blind.select.tests.mixed.terrain == "mixed"
    assert list(blind.env.action_scale) == list(look.env.action_scale)
    assert dict(blind.env.reward_scales) == dict(look.env.reward_scales)
