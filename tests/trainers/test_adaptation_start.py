"""adaptation.init_g0_from: g_0 starts from the shipped g_0 when the teacher has the same encoders
(the lookahead case: the blind policy's mu and delta, frozen), and is refused, naming both, when not."""

import pytest
import torch

from torchloco import keys
from torchloco.checkpoint import CheckpointError
from torchloco.modules.adaptation import AdaptationConfig, make_adaptation_module
from torchloco.trainers.adaptation_start import check_history, check_teacher_fits, g0_start, load_resume
from torchloco.trainers.teacher import load_teacher


def test_the_shipped_g0_starts_a_run_on_its_own_encoders():
    teacher = load_teacher("pretrained:blind_stairs")  # the teacher blind_stairs_g0 was trained on
    state = g0_start("pretrained:blind_stairs_g0", teacher, AdaptationConfig())
    g0 = make_adaptation_module(AdaptationConfig())
    g0.load_state_dict(state)
    from tensordict import TensorDict

    td = TensorDict({keys.PROPRIO_HISTORY: torch.zeros(2, 50, 42)}, [2])
    out = g0(td)
    assert out[keys.LATENT_Z].shape == (2, 8) and torch.isfinite(out[keys.LATENT_Z]).all()


def test_other_encoders_or_sizes_are_refused():
    with pytest.raises(ValueError, match="trained on the encoders of 'pretrained:blind_stairs'.*other ones"):
        g0_start("pretrained:blind_stairs_g0", load_teacher("pretrained:blind_flat_cpu"), AdaptationConfig())
    with pytest.raises(ValueError, match="another architecture"):
        g0_start("pretrained:blind_stairs_g0", load_teacher("pretrained:blind_stairs"), AdaptationConfig(history=60))
    with pytest.raises(ValueError, match="align_newest=False.*set adaptation.model.align_newest=false"):
        # the shipped g_0 reads the released windows: continued with aligned ones it would read other steps
        g0_start(
            "pretrained:blind_stairs_g0", load_teacher("pretrained:blind_stairs"), AdaptationConfig(align_newest=True)
        )
    with pytest.raises(ValueError, match="activation=leaky_relu.*set adaptation.model.activation=leaky_relu"):
        g0_start(
            "pretrained:blind_stairs_g0", load_teacher("pretrained:blind_stairs"), AdaptationConfig(activation="elu")
        )
    with pytest.raises(CheckpointError, match="does not exist"):
        g0_start("no/such/g0.pt", load_teacher("pretrained:blind_stairs"), AdaptationConfig())


def _checkpoint(path, **state):
    from torchloco.checkpoint import FORMAT, REQUIRED, VERSION, save_checkpoint

    return str(save_checkpoint(path, {**{k: None for k in REQUIRED}, "format": FORMAT, "version": VERSION, **state}))


def test_a_resume_of_another_stage_or_g0_is_refused_naming_both(tmp_path):
    blind = _checkpoint(tmp_path / "blind.pt", stage="blind")
    with pytest.raises(CheckpointError, match=r"blind.pt' is from stage 'blind', this run is 'adaptation'"):
        load_resume(blind, AdaptationConfig())
    other = _checkpoint(tmp_path / "g0.pt", stage="adaptation", adaptation=AdaptationConfig(history=60).to_dict())
    with pytest.raises(CheckpointError, match=r"holds g_0 of .*'history': 60.*adaptation.model is .*'history': 50"):
        load_resume(other, AdaptationConfig())
    same = _checkpoint(tmp_path / "same.pt", stage="adaptation", adaptation=AdaptationConfig().to_dict())
    assert load_resume(same, AdaptationConfig())["stage"] == "adaptation"


def test_g0_sizes_must_match_the_teacher_and_the_env_history():
    teacher = load_teacher("pretrained:blind_stairs")
    check_teacher_fits(AdaptationConfig(), teacher)
    with pytest.raises(
        ValueError, match=r"z_dim=4.*the teacher 'pretrained:blind_stairs' reads proprio 42 and latents z 8"
    ):
        check_teacher_fits(AdaptationConfig(z_dim=4), teacher)
    from torchrl.data import Composite, Unbounded

    spec = Composite({keys.PROPRIO_HISTORY: Unbounded((3, 40, 42))}, shape=(3,))
    check_history(spec, AdaptationConfig(history=40))
    with pytest.raises(ValueError, match=r"shape \(40, 42\); g_0 is built for \(50, 42\)"):
        check_history(spec, AdaptationConfig())
    with pytest.raises(ValueError, match="the env produces no proprio_history; set env.proprio_history=50"):
        check_history(Composite({}, shape=(3,)), AdaptationConfig())
