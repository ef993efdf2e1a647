"""RunningNorm: statistics, clipping at +-10, frozen in eval, saved in state_dict, driven by update_normalizers."""

import torch

from torchloco import keys
from torchloco.modules import RunningNorm, freeze, make_models, normalizers, update_normalizers


def test_running_stats_match_the_data():
    norm = RunningNorm(3)
    data = torch.randn(1000, 3) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 0.0])
    for chunk in data.split(100):
        assert norm.update(chunk)
    torch.testing.assert_close(norm.mean, data.mean(0), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(norm.var, data.var(0, unbiased=False), atol=1e-4, rtol=1e-4)
    assert int(norm.count) == 1000
    y = norm(data)
    torch.testing.assert_close(y.mean(0), torch.zeros(3), atol=1e-4, rtol=0)


def test_clip_at_ten():
    norm = RunningNorm(2)
    norm.update(torch.randn(100, 2))
    y = norm(torch.tensor([[1e6, -1e6]]))
    assert y.tolist() == [[10.0, -10.0]]


def test_forward_never_updates_and_eval_or_frozen_freezes():
    norm = RunningNorm(2)
    norm(torch.randn(50, 2) + 3)
    assert int(norm.count) == 0
    norm.eval()
    assert not norm.update(torch.randn(50, 2))
    assert int(norm.count) == 0
    norm.train()
    norm.frozen = True
    assert not norm.update(torch.randn(50, 2))
    norm.frozen = False
    assert norm.update(torch.randn(50, 2))


def test_state_dict_round_trip():
    a = RunningNorm(4)
    a.update(torch.randn(64, 4) * 3 + 1)
    b = RunningNorm(4)
    b.load_state_dict(a.state_dict())
    x = torch.randn(5, 4)
    torch.testing.assert_close(a(x), b(x))
    assert set(a.state_dict()) == {"mean", "var", "count"}


def test_update_normalizers_on_models():
    m = make_models(
        {"mu_hidden": [8], "delta_hidden": [4], "actor_hidden": [8], "critic_hidden": [8]},
        lookahead=True,
        freeze_encoders=False,
    )
    td_data = {
        keys.PROPRIO: torch.randn(200, 42) + 1.0,
        keys.EXTRINSICS: torch.randn(200, 23) - 2.0,
        keys.TERRAIN_NOW: torch.randn(200, 2),
        keys.TERRAIN_AHEAD: torch.randn(200, 2) + 4.0,
    }
    from tensordict import TensorDict

    td = TensorDict(td_data, [200])
    assert update_normalizers(m.policy, td) == 4  # mu, delta on h_t, delta on h_ahead, head (proprio)
    torch.testing.assert_close(m.head.module.body.norm.mean, td[keys.PROPRIO].mean(0))
    assert int(m.delta.norm.count) == 400  # one shared normaliser fed by both terrain inputs
    assert update_normalizers(m.value, td) == 1
    assert len(list(normalizers(m.policy))) == 3
    freeze(m.policy)
    assert update_normalizers(m.policy, td) == 0
