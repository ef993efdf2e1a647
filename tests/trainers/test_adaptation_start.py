"""adaptation.init_g0_from: g_0 starts from the shipped g_0 when the teacher has the same encoders
(the lookahead case: the blind policy's mu and delta, frozen), and is refused, naming both, when not."""

import pytest
import torch

from torchloco import keys
from torchloco.checkpoint import CheckpointError
from torchloco.modules.adaptation import AdaptationConfig, make_adaptation_module
from torchloco.trainers.adaptation_start import g0_start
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
