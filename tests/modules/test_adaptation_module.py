"""g_0 as a TensorDictModule: the released shapes, its place in front of blind and lookahead heads."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys
from torchloco.deploy.export import FlatPolicy
from torchloco.modules import make_models, with_latent_producer
from torchloco.modules.adaptation import (
    AdaptationConfig,
    AdaptationNet,
    conv_length,
    copy_proprio_stats,
    deployable_policy,
    make_adaptation_module,
    used_length,
)


def test_released_shapes():
    g0 = make_adaptation_module()
    assert conv_length(50) == 3 and g0.module.out.in_features == 96 and g0.module.out.out_features == 9
    td = TensorDict({keys.PROPRIO_HISTORY: torch.randn(3, 2, 50, 42)}, [3, 2])
    g0(td)
    assert td[keys.LATENT_Z].shape == (3, 2, 8) and td[keys.LATENT_GAMMA_NOW].shape == (3, 2, 1)


def test_blind_policy_behind_g0_reads_only_what_a_robot_has():
    models = make_models({})
    g0 = make_adaptation_module()
    policy = with_latent_producer(models.policy, g0)
    assert sorted(policy.in_keys) == [keys.PROPRIO, keys.PROPRIO_HISTORY]
    assert [s.key for s in FlatPolicy(policy).layout] == ["proprio", "proprio_history"]


def test_the_same_module_serves_the_lookahead_head():
    models = make_models({}, lookahead=True)
    g0 = make_adaptation_module()
    with pytest.raises(ValueError, match="gamma_ahead"):  # g_0 alone does not write gamma_{t+dt}
        with_latent_producer(models.policy, g0)
    policy = deployable_policy(models.policy, g0, models.delta)
    assert sorted(map(str, policy.in_keys)) == sorted(
        map(str, [keys.PROPRIO, keys.PROPRIO_HISTORY, keys.TERRAIN_AHEAD])
    )


def test_normaliser_is_the_teachers_and_frozen():
    models = make_models({})
    norm = models.head.module.body.norm
    norm.update(torch.randn(100, 42) * 3 + 1)
    g0 = make_adaptation_module()
    copy_proprio_stats(g0, models.head)
    assert torch.equal(g0.module.norm.mean, norm.mean) and g0.module.norm.frozen
    assert not g0.module.norm.update(torch.randn(10, 42))


def test_bad_sizes_are_named():
    with pytest.raises(ValueError, match="history = 30.*at least 40"):
        AdaptationConfig(history=30)
    with pytest.raises(ValueError, match="unknown keys"):
        AdaptationConfig.from_mapping({"hist": 50})
    with pytest.raises(ValueError, match="embed_dim"):
        AdaptationConfig(embed_dim=0)
    with pytest.raises(ValueError, match="align_newest = 'yes'; expected true or false"):
        AdaptationConfig.from_mapping({"align_newest": "yes"})


def test_aligned_windows_read_the_newest_observation():
    """The released layout's strided windows (k=8, s=4 over 50 steps) skip the two newest observations, the
    current one included; aligned to the newest, they skip the two oldest instead (same weights' shapes)."""
    torch.manual_seed(0)
    history = torch.randn(4, 50, 42)
    newest, oldest = history.clone(), history.clone()
    newest[:, -1] += 1.0
    oldest[:, 0] += 1.0
    assert used_length(50) == 48
    for align in (False, True):
        net = AdaptationNet(AdaptationConfig(align_newest=align))
        assert net.out.in_features == 96
        with torch.no_grad():
            z = net(history)[0]
            reads_newest = not torch.equal(z, net(newest)[0])
            reads_oldest = not torch.equal(z, net(oldest)[0])
        assert (reads_newest, reads_oldest) == ((True, False) if align else (False, True))
