"""The vision module g_i and its ShuffleNetV2 backbone."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys as K
from torchloco.modules.shufflenet import ShuffleNetV2Features
from torchloco.modules.vision import (
    count_parameters,
    inference_model,
    make_vision_module,
    make_vision_predictor,
)

TORCHVISION_WITH_FC = {"0.5": 1_366_792, "1.0": 2_278_604}  # torchvision.models.shufflenet_v2_x*_*
FC = 1024 * 1000 + 1000
STAGES = {"0.5": (24, 48, 96, 192, 1024), "1.0": (24, 116, 232, 464, 1024)}


def shufflenet_params_by_hand(ch, repeats=(4, 8, 4), in_channels=3):
    """Count ShuffleNetV2 (no fc) from its layer arithmetic: conv k*k*in*out, BN 2 per channel."""
    bn = lambda c: 2 * c  # noqa: E731
    n = in_channels * ch[0] * 9 + bn(ch[0])  # conv1
    inp = ch[0]
    for r, oup in zip(repeats, ch[1:4]):
        h = oup // 2
        n += inp * 9 + bn(inp) + inp * h + bn(h)  # branch1: dw 3x3 s2, 1x1
        n += inp * h + bn(h) + h * 9 + bn(h) + h * h + bn(h)  # branch2: 1x1, dw 3x3 s2, 1x1
        n += (r - 1) * (h * h + bn(h) + h * 9 + bn(h) + h * h + bn(h))  # stride-1 units on half the channels
        inp = oup
    return n + inp * ch[4] + bn(ch[4])  # conv5


@pytest.mark.parametrize("width", ["0.5", "1.0"])
def test_backbone_parameter_count_matches_torchvision(width):
    expected = TORCHVISION_WITH_FC[width] - FC
    assert shufflenet_params_by_hand(STAGES[width]) == expected
    assert count_parameters(ShuffleNetV2Features(width, in_channels=3)) == expected


def test_feature_size_and_head_input_follow_the_resolution():
    assert ShuffleNetV2Features.feature_size(240, 320) == (8, 10)
    assert make_vision_predictor("0.5", 240, 320, 50, ["gamma_ahead"]).fc1.in_features == 288  # as released
    m = make_vision_predictor("0.5", 60, 80, 50, ["gamma_t", "gamma_ahead"])
    assert m.fc1.in_features == 2 * 2 * 3 + 128
    assert m(torch.zeros(2, 3, 60, 80, dtype=torch.uint8), torch.zeros(2, 50, 6)).shape == (2, 2)
    assert [n for n, _ in m.layers()][-3:] == ["fc1", "fc2", "fc3"]


def test_tensordict_module_and_inference_copy_agree():
    torch.manual_seed(0)
    mod = make_vision_module(width_mult="0.5", height=64, width=64, history=50, target_names=["z"] * 8 + ["g", "h"])
    td = TensorDict(
        {K.FRAMES: torch.randint(0, 256, (3, 3, 64, 64), dtype=torch.uint8), K.IMU_HISTORY: torch.randn(3, 50, 6)}, [3]
    )
    mod.eval()
    out = mod(td)[K.CMS_PREDICTION]
    assert out.shape == (3, 10)
    fast = inference_model(mod.module, channels_last=True)
    with torch.inference_mode():
        assert torch.allclose(fast(td[K.FRAMES], td[K.IMU_HISTORY]), out, atol=1e-4)
    pred = mod.module
    pred.set_target_stats(torch.arange(10.0), torch.full((10,), 2.0))
    assert torch.allclose(pred.denormalize(torch.ones(1, 10)), 2.0 + torch.arange(10.0))


def test_bad_inputs_are_named():
    m = make_vision_predictor("0.5", 32, 32, 50, ["gamma_ahead"])
    with pytest.raises(ValueError, match=r"frames have shape \(1, 3, 32, 48\), expected \[B, 3, 32, 32\]"):
        m(torch.zeros(1, 3, 32, 48, dtype=torch.uint8), torch.zeros(1, 50, 6))
    with pytest.raises(ValueError, match=r"imu_history has shape \(1, 40, 6\), expected \[B, 50, 6\]"):
        m(torch.zeros(1, 3, 32, 32, dtype=torch.uint8), torch.zeros(1, 40, 6))
    with pytest.raises(ValueError, match="'0.7'"):
        make_vision_predictor("0.7", 32, 32, 50, ["gamma_ahead"])
    with pytest.raises(ValueError, match=r"in \[1, \d+\], got 0"):
        m.train_last_layers(0)
