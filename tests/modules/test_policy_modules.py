"""mu, delta, actors, critic: shapes, keys, shared weights, std floor, freezing, swapping producers."""

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchloco import keys
from torchloco.modules import (
    GaussianHead,
    freeze,
    is_frozen,
    make_blind_models,
    make_lookahead_models,
    make_models,
    model_config,
    with_latent_producer,
)

SMALL = {
    "mu_hidden": [16],
    "delta_hidden": [8],
    "actor_hidden": [16],
    "lookahead_actor_hidden": [16],
    "critic_hidden": [16],
}


def obs(b=5):
    return TensorDict(
        {
            keys.PROPRIO: torch.randn(b, 42),
            keys.EXTRINSICS: torch.randn(b, 23),
            keys.TERRAIN_NOW: torch.randn(b, 2),
            keys.TERRAIN_AHEAD: torch.randn(b, 2),
        },
        [b],
    )


def test_released_sizes_and_keys():
    m = make_models(None)
    mu_linears = [lin for lin in m.mu.module.mlp if isinstance(lin, torch.nn.Linear)]
    assert [(lin.in_features, lin.out_features) for lin in mu_linears] == [(23, 256), (256, 128), (128, 8)]
    d_linears = [lin for lin in m.delta.mlp if isinstance(lin, torch.nn.Linear)]
    assert [(lin.in_features, lin.out_features) for lin in d_linears] == [(2, 64), (64, 16), (16, 1)]
    head_linears = [lin for lin in m.head.module.body.mlp if isinstance(lin, torch.nn.Linear)]
    assert [(lin.in_features, lin.out_features) for lin in head_linears] == [(42 + 8 + 1, 128), (128, 128), (128, 12)]
    assert isinstance(m.head.module.body.mlp[1], torch.nn.LeakyReLU)
    out = m.policy(obs())
    assert out[keys.LATENT_Z].shape == (5, 8)
    assert out[keys.LATENT_GAMMA_NOW].shape == (5, 1)
    assert keys.LATENT_GAMMA_AHEAD not in out.keys(True)
    assert out[keys.ACTION].shape == (5, 12)
    assert out[keys.SAMPLE_LOG_PROB].shape == (5,)
    assert out[keys.ACTION].abs().max() <= 1.0  # deterministic = tanh mean
    assert m.value(obs())[keys.STATE_VALUE].shape == (5, 1)
    assert set(m.head.in_keys) == {keys.PROPRIO, keys.LATENT_Z, keys.LATENT_GAMMA_NOW}


def test_lookahead_layout():
    m = make_models(SMALL, lookahead=True)
    out = m.policy(obs())
    assert m.head.in_keys == [keys.PROPRIO, keys.LATENT_Z, keys.LATENT_GAMMA_NOW, keys.LATENT_GAMMA_AHEAD]
    assert out[keys.LATENT_ALL].shape == (5, 10)
    torch.testing.assert_close(out[keys.LATENT_ALL][:, 9:], out[keys.LATENT_GAMMA_AHEAD])
    assert is_frozen(m.mu) and is_frozen(m.delta)  # lookahead freezes the encoders by default
    p, v = make_lookahead_models(SMALL)
    assert keys.TERRAIN_AHEAD in p.in_keys


def test_delta_is_one_set_of_weights():
    m = make_models(SMALL, lookahead=True)
    deltas = [t for t in m.encoder.module if isinstance(t, TensorDictModule) and t.module is m.delta]
    assert len(deltas) == 2 and {tuple(d.out_keys) for d in deltas} == {
        (keys.LATENT_GAMMA_NOW,),
        (keys.LATENT_GAMMA_AHEAD,),
    }
    td = obs()
    td[keys.TERRAIN_AHEAD] = td[keys.TERRAIN_NOW].clone()
    out = m.policy(td)
    torch.testing.assert_close(out[keys.LATENT_GAMMA_NOW], out[keys.LATENT_GAMMA_AHEAD])
    n_delta = sum(p.numel() for p in m.delta.parameters())
    n_enc = sum(p.numel() for p in m.encoder.parameters())
    assert n_enc == n_delta + sum(p.numel() for p in m.mu.parameters())


def test_std_floor_and_initial_std():
    head = GaussianHead(12, init_std=0.3, min_std=0.2)
    _, scale = head(torch.zeros(3, 12))
    torch.testing.assert_close(scale, torch.full((3, 12), 0.3))
    opt = torch.optim.SGD(head.parameters(), lr=10.0)
    for _ in range(20):  # push the std down hard
        _, scale = head(torch.zeros(3, 12))
        scale.sum().backward()
        opt.step()
        opt.zero_grad()
        assert head(torch.zeros(1, 12))[1].min() >= 0.2 - 1e-7
    assert head.log_std.min() < math.log(0.2)  # the straight-through floor let the parameter go below
    head.project_()
    assert head.log_std.min() >= math.log(0.2) - 1e-6
    with pytest.raises(ValueError, match="min_std"):
        GaussianHead(12, init_std=0.1, min_std=0.2)


def test_std_floor_per_joint_keeps_the_noise_in_radians():
    from torchloco.modules.factory import resolve_action_std

    cfg = resolve_action_std(SMALL, [0.45, 0.8, 0.8] * 4)  # thigh and calf move 0.8 rad per unit action
    assert cfg["std_reference_scale"] is None  # resolved: resolving again changes nothing
    assert resolve_action_std(cfg, [0.45, 0.8, 0.8] * 4) == cfg
    scale = torch.tensor([0.45, 0.8, 0.8] * 4)
    torch.testing.assert_close(torch.tensor(cfg["init_std"]) * scale, torch.full((12,), 0.3 * 0.45))
    torch.testing.assert_close(torch.tensor(cfg["min_std"]) * scale, torch.full((12,), 0.2 * 0.45))
    head = next(m for m in make_models(cfg).policy.modules() if isinstance(m, GaussianHead))
    with torch.no_grad():
        head.log_std.fill_(-10.0)
    torch.testing.assert_close(head.std * scale, torch.full((12,), 0.2 * 0.45))  # each joint at its own floor
    head.project_()
    torch.testing.assert_close(head.log_std.exp(), torch.tensor(cfg["min_std"]))
    assert resolve_action_std({**SMALL, "std_reference_scale": None}, [0.8] * 12)["min_std"] == 0.2  # action units
    with pytest.raises(ValueError, match="12 joint scales for action_dim 8"):
        resolve_action_std({**SMALL, "action_dim": 8}, [0.8] * 12)


def test_sampled_actions_use_the_std():
    m = make_models(SMALL)
    td = obs(2000)
    with set_exploration_type(ExplorationType.RANDOM):
        out = m.policy(td)
    assert (out[keys.ACTION] - out[keys.LOC]).std().item() == pytest.approx(0.3, rel=0.05)


def test_frozen_weights_do_not_change():
    m = make_models(SMALL)
    freeze(m.mu)
    before_mu = {k: v.clone() for k, v in m.mu.state_dict().items()}
    before_head = {k: v.clone() for k, v in m.head.state_dict().items()}
    params = [p for p in m.policy.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=1e-2)
    out = m.policy(obs())
    out[keys.LOC].pow(2).sum().backward()
    opt.step()
    for k, v in m.mu.state_dict().items():
        torch.testing.assert_close(v, before_mu[k])
    assert any(not torch.equal(v, before_head[k]) for k, v in m.head.state_dict().items())
    assert m.mu.module.norm.frozen and not m.mu.training


def test_swap_latent_producer():
    m = make_models(SMALL)

    class FakeAdaptation(torch.nn.Module):  # stands for g_0: proprio -> z, gamma
        def forward(self, proprio):
            return proprio[..., :8] * 0.0 + 1.0, proprio[..., :1] * 0.0 - 1.0

    producer = TensorDictModule(
        FakeAdaptation(), in_keys=[keys.PROPRIO], out_keys=[keys.LATENT_Z, keys.LATENT_GAMMA_NOW]
    )
    deployed = with_latent_producer(m.policy, producer)
    td = TensorDict({keys.PROPRIO: torch.randn(4, 42)}, [4])
    out = deployed(td)
    assert keys.EXTRINSICS not in deployed.in_keys
    ref = m.head(
        TensorDict(
            {keys.PROPRIO: td[keys.PROPRIO], keys.LATENT_Z: torch.ones(4, 8), keys.LATENT_GAMMA_NOW: -torch.ones(4, 1)},
            [4],
        )
    )
    torch.testing.assert_close(out[keys.ACTION], ref[keys.LOC])
    head_params = {id(p) for p in m.head.parameters()}
    assert head_params <= {id(p) for p in deployed.parameters()}  # same weights, not a copy
    bad = TensorDictModule(lambda x: x[..., :8], in_keys=[keys.PROPRIO], out_keys=[keys.LATENT_Z])
    with pytest.raises(ValueError, match="gamma_t"):
        with_latent_producer(m.policy, bad)


def test_factory_from_hydra_conf_and_errors():
    from hydra import compose, initialize_config_dir
    from pathlib import Path

    conf = Path(__file__).resolve().parents[2] / "conf" / "model"
    with initialize_config_dir(str(conf), version_base="1.3"):
        paper = compose("paper")
    c = model_config(paper)
    assert c.lookahead_actor_hidden == [256, 128] and c.actor_hidden == [128, 128]
    p, v = make_blind_models(paper)
    assert p(obs())[keys.ACTION].shape == (5, 12)
    with pytest.raises(ValueError, match="actor_hiden"):
        model_config({"actor_hiden": [1]})
    with pytest.raises(ValueError, match="unknown activation"):
        make_models({"activation": "swish2"})
    with pytest.raises(ValueError, match="critic inputs"):
        make_models({"critic_inputs": ["proprio", "lidar"]})
