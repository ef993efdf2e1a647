"""LR schedules: constant, linear, adaptive KL; state round trip."""

import pytest
import torch

from torchloco.objectives import ppo_config
from torchloco.trainers.schedules import AdaptiveKLLR, LinearLR, make_lr_schedule


def opt(lr=1e-3):
    return torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=lr)


def test_adaptive_kl():
    o = opt()
    s = make_lr_schedule(o, ppo_config({"lr_schedule": "adaptive", "lr": 1e-3, "desired_kl": 0.01}))
    assert isinstance(s, AdaptiveKLLR) and s.needs_kl
    s.step_minibatch(0.05)
    assert o.param_groups[0]["lr"] == pytest.approx(1e-3 / 1.5)
    s.step_minibatch(0.001)
    s.step_minibatch(0.001)
    assert o.param_groups[0]["lr"] == pytest.approx(1e-3 * 1.5)
    s.step_minibatch(0.01)
    assert o.param_groups[0]["lr"] == pytest.approx(1e-3 * 1.5)
    for _ in range(100):
        s.step_minibatch(1.0)
    assert s.lr == pytest.approx(1e-5)
    o2 = opt(0.5)
    s2 = AdaptiveKLLR(o2, 1.0)
    s2.load_state_dict(s.state_dict())
    assert o2.param_groups[0]["lr"] == pytest.approx(1e-5)


def test_linear_and_constant():
    o = opt()
    s = make_lr_schedule(o, ppo_config({"lr_schedule": "linear", "lr": 1e-3, "min_lr": 1e-4}))
    assert isinstance(s, LinearLR)
    s.step_iteration(0.5)
    assert o.param_groups[0]["lr"] == pytest.approx(5e-4)
    s.step_iteration(1.0)
    assert o.param_groups[0]["lr"] == pytest.approx(1e-4)
    c = make_lr_schedule(opt(), ppo_config({"lr": 2e-4}))
    c.step_iteration(0.9)
    assert c.lr == pytest.approx(2e-4) and not c.needs_kl
