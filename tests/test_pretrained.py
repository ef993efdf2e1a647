"""Shipped models resolve by name wherever a checkpoint is read; a bad name lists the available ones."""

import pytest

from torchloco import pretrained


def test_names_resolve_to_small_shipped_files():
    names = pretrained.names()
    assert {
        "blind_stairs",
        "blind_mixed",
        "blind_mixed_ckpt",
        "blind_flat_cpu",
        "blind_stairs_g0",
        "lookahead_stairs_15cm",
        "lookahead_15cm",
        "lookahead_15cm_g0",
        "lookahead_stairs_15cm_g0",
        "vision_sim",
        "vision_sim_g_i",
    } <= set(names)
    for name in names:
        path = pretrained.path(name)
        assert path.is_file()
        assert path.stat().st_size < 2 * 1024 * 1024, f"{name} is over 2 MB"
        assert name in pretrained.MODELS
    assert pretrained.resolve("pretrained:blind_stairs") == str(pretrained.path("blind_stairs"))
    assert pretrained.resolve("runs/x/ckpt.pt") == "runs/x/ckpt.pt"


def test_a_bad_name_lists_the_available_ones():
    with pytest.raises(KeyError, match="no pretrained model 'nope'; available: .*blind_stairs"):
        pretrained.resolve("pretrained:nope")


def test_evaluation_loads_pretrained_names():
    from torchloco.eval.system import load_policy

    teacher = load_policy("pretrained:blind_stairs")
    assert teacher.kind == "exported" and teacher.privileged_inputs and teacher.history_length == 0
    assert teacher.actuation["action_scale"] == [0.45, 0.8, 0.8]


def test_the_deployable_policy_reads_no_privileged_input():
    from torchloco.eval.system import load_policy

    g0 = load_policy("pretrained:blind_stairs_g0")
    assert not g0.privileged_inputs and g0.history_length == 50
    assert [k for k, _ in g0.inputs] == ["proprio", "proprio_history"]


def test_the_shipped_lookahead_pair_is_what_a_vision_system_and_its_ceiling_need():
    """lookahead_stairs_15cm_g0 is a lookahead policy behind g_0 (what g_i feeds), on the encoders of
    blind_stairs (whose g_0 it started from); lookahead_stairs_15cm is its privileged teacher (the ceiling)."""
    from torchloco.eval.system import lookahead_behind_g0, load_policy
    from torchloco.trainers.lifelong import _check_ceiling

    lookahead_behind_g0("pretrained:lookahead_stairs_15cm_g0")
    _check_ceiling("pretrained:lookahead_stairs_15cm")
    teacher = load_policy("pretrained:lookahead_stairs_15cm")
    assert teacher.privileged_inputs and ("priv", "h_ahead") in [k for k, _ in teacher.inputs]


def test_the_shipped_vision_system_loads_whole_from_its_name():
    """pretrained:vision_sim is the CMS loop's system (lookahead policy + g_0 + g_i), a JSON file that
    names its parts; evaluation, prism and the camera settings read it like a system file on disk."""
    from torchloco.eval.system import is_system_file, load_policy, system_parts, with_policy_camera

    assert pretrained.path("vision_sim").suffix == ".json" and is_system_file("pretrained:vision_sim")
    assert not is_system_file("pretrained:blind_stairs") and not is_system_file("pretrained:nope")
    policy, vision = system_parts("pretrained:vision_sim")
    assert policy == "pretrained:lookahead_stairs_15cm_g0" and vision == str(pretrained.path("vision_sim_g_i"))
    system = load_policy("pretrained:vision_sim")
    assert system.kind == "vision_system" and not system.privileged_inputs
    assert system.camera["frame_spacing"] == 4 and system.camera["rate"] == 15.0
    env = with_policy_camera({}, system)
    assert env["camera"]["width"] == 48 and env["camera"]["height"] == 36


def test_the_shipped_g_i_is_a_cms_checkpoint_by_name():
    from torchloco.modules.vision import load_vision_checkpoint

    predictor, sample_cfg, _ = load_vision_checkpoint("pretrained:vision_sim_g_i")
    assert (sample_cfg.height, sample_cfg.width, sample_cfg.frame_spacing) == (36, 48, 4)
