"""PPO loss, GAE bootstrapping on truncation, the imitation term, KL, configs."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type

from helpers.point_env import make_env
from torchloco import keys
from torchloco.modules import make_models
from torchloco.objectives import (
    PPOImitationLoss,
    annotate_reference,
    compute_advantages,
    gaussian_kl,
    make_gae,
    make_ppo_loss,
    policy_kl,
    ppo_config,
    total_loss,
)

SMALL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}


def rollout(models, n=16, t=20, seed=0, imitation_fraction=0.0):
    torch.manual_seed(seed)
    env = make_env({"num_envs": n, "max_steps": 15, "imitation_fraction": imitation_fraction}, seed=seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        return env.rollout(t, models.policy, break_when_any_done=False)


def test_update_on_fixed_batch_lowers_the_loss():
    torch.manual_seed(0)
    m = make_models(SMALL)
    batch = rollout(m)
    compute_advantages(make_gae(m.value, {"gamma": 0.95}), batch)
    flat = batch.reshape(-1)
    loss_fn = make_ppo_loss(m.policy, m.value)
    opt = torch.optim.Adam([*m.policy.parameters(), *m.value.parameters()], lr=3e-3)
    with torch.no_grad():
        before = total_loss(loss_fn(flat)).item()
    for _ in range(30):
        loss = total_loss(loss_fn(flat))
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        out = loss_fn(flat)
    assert total_loss(out).item() < before
    assert out["clip_fraction"] >= 0 and "value_clip_fraction" in out.keys()


class ConstValue(torch.nn.Module):
    def forward(self, x):
        return torch.ones_like(x[..., :1])


def test_gae_bootstraps_on_truncation_not_on_termination():
    gamma = 0.9
    value = TensorDictModule(ConstValue(), in_keys=["obs"], out_keys=[keys.STATE_VALUE])
    gae = make_gae(value, {"gamma": gamma, "lmbda": 1.0})
    f = torch.zeros(1, 3, 1, dtype=torch.bool)
    done, term = f.clone(), f.clone()
    done[0, 0] = True  # step 0: truncated
    done[0, 2] = term[0, 2] = True  # step 2: terminated
    td = TensorDict(
        {
            "obs": torch.zeros(1, 3, 1),
            "next": {"obs": torch.zeros(1, 3, 1), "reward": torch.zeros(1, 3, 1), "done": done, "terminated": term},
        },
        [1, 3],
    )
    compute_advantages(gae, td, normalize=False)
    adv = td[keys.ADVANTAGE][0, :, 0]
    assert adv[0].item() == pytest.approx(gamma - 1.0)  # truncated: r + gamma V(s') - V(s)
    assert adv[2].item() == pytest.approx(-1.0)  # terminated: r - V(s)
    assert adv[1].item() == pytest.approx(gamma - 1.0 + gamma * (-1.0))  # trace continues to step 2


def test_imitation_term():
    torch.manual_seed(0)
    m = make_models(SMALL)
    ref = make_models(SMALL).policy
    batch = rollout(m, imitation_fraction=0.5)
    compute_advantages(make_gae(m.value), batch)
    flat = batch.reshape(-1)
    annotate_reference(ref, flat)
    assert flat[keys.IMITATION_LOC].shape == (flat.shape[0], 12)
    loss_fn = make_ppo_loss(m.policy, m.value, {"imitation": {"enabled": True}})
    assert isinstance(loss_fn, PPOImitationLoss)
    plain = make_ppo_loss(m.policy, m.value)
    out, base = loss_fn(flat), plain(flat)
    mask = flat[keys.IMITATION_MASK].reshape(-1)
    assert 0 < mask.float().mean() < 1
    assert out["loss_imitation"] > 0
    torch.testing.assert_close(out["loss_critic"], base["loss_critic"])
    # no masked sample: identical to plain PPO, zero imitation
    flat0 = flat.clone()
    flat0[keys.IMITATION_MASK] = torch.zeros_like(flat0[keys.IMITATION_MASK])
    out0 = loss_fn(flat0)
    torch.testing.assert_close(out0["loss_objective"], base["loss_objective"])
    assert out0["loss_imitation"].item() == 0.0
    # the imitation gradient pulls the action means towards the reference's
    opt = torch.optim.Adam([p for p in m.policy.parameters()], lr=1e-2)
    first = loss_fn(flat)["imitation_mse"].item()
    for _ in range(20):
        o = loss_fn(flat)
        opt.zero_grad()
        o["loss_imitation"].backward()
        opt.step()
    assert loss_fn(flat)["imitation_mse"].item() < first
    with pytest.raises(KeyError, match="reference"):
        loss_fn(flat.exclude(keys.IMITATION_LOC))


def test_release_key_frees_the_samples_where_that_input_shows_something():
    torch.manual_seed(0)
    m = make_models(SMALL)
    flat = rollout(m, imitation_fraction=1.0).reshape(-1)
    compute_advantages(make_gae(m.value), flat)
    annotate_reference(make_models(SMALL).policy, flat)
    shown = torch.zeros(flat.shape[0], 2)
    shown[::2, 1] = 0.1  # every other sample sees something
    flat.set("shown", shown)
    anchored = make_ppo_loss(m.policy, m.value, {"imitation": {"enabled": True}})
    released = make_ppo_loss(m.policy, m.value, {"imitation": {"enabled": True, "release_key": "shown"}})
    assert "shown" in released.in_keys
    assert anchored(flat)["imitation_fraction"].item() == 1.0
    assert released(flat)["imitation_fraction"].item() == 0.5
    # the term is the anchored one on the samples that show nothing only
    quiet = flat[1::2]
    torch.testing.assert_close(released(flat)["imitation_mse"], anchored(quiet)["imitation_mse"])
    with pytest.raises(KeyError, match="release_key 'shown'"):
        released(flat.exclude("shown"))


def test_gaussian_kl_matches_torch():
    a = torch.distributions.Independent(torch.distributions.Normal(torch.randn(7, 3), torch.rand(7, 3) + 0.1), 1)
    b = torch.distributions.Independent(torch.distributions.Normal(torch.randn(7, 3), torch.rand(7, 3) + 0.1), 1)
    ref = torch.distributions.kl_divergence(a, b)
    mine = gaussian_kl(a.base_dist.loc, a.base_dist.scale, b.base_dist.loc, b.base_dist.scale)
    torch.testing.assert_close(mine, ref)


def test_policy_kl_is_zero_before_an_update():
    m = make_models(SMALL)
    flat = rollout(m).reshape(-1)
    assert policy_kl(m.policy, flat).item() == pytest.approx(0.0, abs=1e-6)


def test_ppo_config_errors():
    with pytest.raises(ValueError, match="lr_shedule"):
        ppo_config({"lr_shedule": "linear"})
    with pytest.raises(ValueError, match="adaptive"):
        ppo_config({"lr_schedule": "cosine"})
    with pytest.raises(ValueError, match="minibatches"):
        ppo_config({"minibatches": 0})
    assert ppo_config(None).gamma == 0.997
