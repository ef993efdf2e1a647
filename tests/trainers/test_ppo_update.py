"""PPOUpdate: the update the trainer runs, on a batch from the point env (no simulator)."""

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from helpers.point_env import make_env
from torchloco import keys
from torchloco.modules import make_models
from torchloco.objectives import compute_advantages, ppo_config, total_loss
from torchloco.trainers.ppo_update import PPOUpdate

SMALL = {"mu_hidden": [16], "delta_hidden": [8], "actor_hidden": [32], "critic_hidden": [32]}


def setup(algo=None, seed=0):
    torch.manual_seed(seed)
    m = make_models(SMALL)
    env = make_env({"num_envs": 16, "max_steps": 15}, seed=seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        batch = env.rollout(20, m.policy, break_when_any_done=False)
    cfg = ppo_config({"epochs": 2, "minibatches": 4, "lr": 3e-3, **(algo or {})})
    return m, batch, PPOUpdate.build(cfg, m.policy, m.value)


def test_minibatches_carry_only_what_the_loss_reads_and_the_loss_drops():
    m, batch, u = setup({"lr_schedule": "adaptive"})
    chosen = set(u.batch_keys())
    assert {keys.ACTION, keys.ADVANTAGE, keys.VALUE_TARGET, keys.LOC, keys.SCALE} <= chosen
    assert not any(isinstance(k, tuple) and k[0] == "next" for k in chosen)
    fixed = compute_advantages(u.gae, batch.clone()).reshape(-1)  # targets of the untrained critic
    with torch.no_grad():
        before = total_loss(u.loss(fixed)).item()
    for _ in range(10):
        stats = u(batch.clone())
    assert all(isinstance(v, float) for v in stats.values())
    assert {"train/loss", "train/grad_norm", "train/kl", "train/lr", "train/loss_critic"} <= set(stats)
    with torch.no_grad():
        after = total_loss(u.loss(fixed)).item()
    assert after < before


def test_the_update_matches_a_step_by_step_reference():
    """Same seed, same steps: the sync-free statistics equal the per-minibatch means."""
    m, batch, u = setup()
    torch.manual_seed(1)
    stats = u(batch.clone())
    m2, batch2, u2 = setup()
    torch.manual_seed(1)
    # the reference: the same loop, reading every number on the host
    compute_advantages(u2.gae, batch2, normalize=u2.algo.normalize_advantage == "batch")
    flat = batch2.reshape(-1)
    n, mb = flat.shape[0], flat.shape[0] // 4
    losses = []
    for _ in range(2):
        perm = torch.randperm(n)
        for i in range(4):
            out = u2.loss(flat[perm[i * mb : (i + 1) * mb]])
            loss = total_loss(out)
            u2.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(u2.params, u2.algo.max_grad_norm)
            u2.optimizer.step()
            for h in u2.std_heads:
                h.project_()
            losses.append(loss.item())
    assert stats["train/loss"] == pytest.approx(sum(losses) / len(losses), rel=1e-5)


def test_too_many_minibatches_is_a_clear_error():
    _, batch, u = setup({"minibatches": 10_000})
    with pytest.raises(ValueError, match="cannot be split into 10000 minibatches"):
        u(batch)


def test_the_kl_from_the_loss_forward_equals_a_separate_forward():
    from torchloco.objectives import policy_kl

    m, batch, u = setup({"lr_schedule": "adaptive"})
    u(batch.clone())  # move the policy away from the behaviour policy: a KL > 0
    compute_advantages(u.gae, batch)
    mb = batch.reshape(-1)[:64].select(*u.batch_keys(), strict=False)
    out, kl = u.loss_and_kl(mb)
    assert float(kl) > 0
    torch.testing.assert_close(kl, policy_kl(u.policy, mb))
    assert not u.std_heads[0]._forward_hooks  # the hook is gone afterwards


def test_start_imitation_adds_the_term_and_keeps_the_optimiser():
    # The flat-phase anchor switches the imitation term on mid-run; the trainer used to patch the
    # update's loss and reference by hand and left its algo without the imitation settings.
    import dataclasses

    from torchloco.modules import freeze
    from torchloco.objectives import PPOImitationLoss

    m, batch, u = setup()
    optimizer = u.optimizer
    with pytest.raises(ValueError, match="imitation.enabled is false"):
        u.start_imitation(m.policy, u.algo)
    algo = dataclasses.replace(u.algo, imitation=dataclasses.replace(u.algo.imitation, enabled=True))
    reference = freeze(make_models(SMALL).policy)
    u.start_imitation(reference, algo)
    assert isinstance(u.loss, PPOImitationLoss) and u.reference is reference and u.algo.imitation.enabled
    assert u.optimizer is optimizer
    assert algo.imitation.reference_key in u.batch_keys()
    before = [p.detach().clone() for p in m.policy.parameters()]
    stats = u(batch.clone())
    assert "train/loss_imitation" in stats
    assert any(not torch.equal(a, b) for a, b in zip(before, m.policy.parameters()))


def test_minibatches_carry_the_release_key_of_the_anchor():
    # The blind policy does not read h_ahead: without it in the minibatch the loss would fail on it.
    import dataclasses

    from torchloco.modules import freeze

    m, batch, u = setup()
    im = dataclasses.replace(u.algo.imitation, enabled=True, release_key=keys.TERRAIN_AHEAD)
    assert keys.TERRAIN_AHEAD not in m.policy.in_keys
    u.start_imitation(freeze(make_models(SMALL).policy), dataclasses.replace(u.algo, imitation=im))
    assert keys.TERRAIN_AHEAD in u.batch_keys()
    assert "train/loss_imitation" in u(batch.clone())
