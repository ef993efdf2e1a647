"""The lookahead stage started from a blind policy: the actor copied with its gamma_{t+dt} weights at
zero acts exactly as the blind one; checkpoints, exports and pretrained:NAME as sources; clear errors
for a source that is not a blind policy and for an actor of other hidden sizes."""

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from helpers import point_env
from helpers.checkpoints import save_small_checkpoint
from torchloco import keys
from torchloco.modules import is_frozen, make_models
from torchloco.modules.policy import init_lookahead_actor_from_blind
from torchloco.checkpoint import CheckpointError, load_checkpoint
from torchloco.trainers.ppo import EnvFns, PPOTrainer

FNS = EnvFns(
    point_env.make_env, point_env.curriculum_update, point_env.curriculum_state, point_env.load_curriculum_state
)
SMALL_MODEL = {
    "mu_hidden": [16],
    "delta_hidden": [8],
    "actor_hidden": [32, 16],
    "lookahead_actor_hidden": [32, 16],
    "critic_hidden": [32],
}
STAIRS_SCALE = [0.45, 0.8, 0.8]  # pretrained:blind_stairs was trained with it


def make_cfg(run_dir, stage="blind", iterations=1, model=None, env=None, **train):
    n, t = 8, 8
    return {
        "stage": stage,
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": {"num_envs": n, "max_steps": 6, **(env or {})},
        "model": dict(SMALL_MODEL if model is None else model),
        "algo": {"num_envs": n, "steps_per_env": t, "epochs": 1, "minibatches": 2, "lr": 1e-3},
        "train": {"max_frames": n * t * iterations, "checkpoint_every": 0, "num_workers": 1, "loggers": [], **train},
    }


def random_obs(n=64, seed=7):
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            keys.PROPRIO: 3 * torch.randn(n, 42, generator=g),
            keys.EXTRINSICS: torch.randn(n, 23, generator=g),
            keys.TERRAIN_NOW: 0.2 * torch.randn(n, 2, generator=g),
            keys.TERRAIN_AHEAD: 0.3 * torch.randn(n, 2, generator=g),
        },
        [n],
    )


def act(policy, obs):
    with torch.no_grad():  # outside a collector the policy takes the mean action
        out = policy(obs.clone())
    return out[keys.ACTION], out[keys.SCALE]


@pytest.fixture(scope="module")
def blind(tmp_path_factory):
    """A blind policy trained for two iterations (so its normalisers have statistics), with its export."""
    out = tmp_path_factory.mktemp("blind")
    trainer = PPOTrainer(make_cfg(out, iterations=2, export=True), env_fns=FNS, log_fn=lambda s: None)
    summary = trainer.train()
    trainer.close()
    return trainer, summary


def lookahead(run_dir, init_from, **kw):
    return PPOTrainer(
        make_cfg(run_dir, stage="lookahead", init_from=str(init_from), **kw), env_fns=FNS, log_fn=lambda s: None
    )


def test_lookahead_actor_from_a_blind_checkpoint_acts_as_the_blind_policy(blind, tmp_path):
    trainer, summary = blind
    la = lookahead(tmp_path / "la", summary["checkpoint"])
    try:
        obs = random_obs()
        a_blind, s_blind = act(trainer.models.policy, obs)
        a_la, s_la = act(la.models.policy, obs)
        torch.testing.assert_close(a_la, a_blind, rtol=0, atol=0)
        torch.testing.assert_close(s_la, s_blind, rtol=0, atol=0)
        # gamma_{t+dt} enters with zero weights: changing it changes nothing, for now
        other = obs.clone().set(keys.TERRAIN_AHEAD, -obs[keys.TERRAIN_AHEAD] + 1.0)
        torch.testing.assert_close(act(la.models.policy, other)[0], a_blind, rtol=0, atol=0)
        body = la.models.head.module.body
        assert torch.all(body.mlp[0].weight[:, -1] == 0) and body.mlp[0].weight.shape[1] == 42 + 8 + 1 + 1
        torch.testing.assert_close(body.norm.mean, trainer.models.head.module.body.norm.mean)
        assert float(body.norm.count) > 0
        # the critic fits (the same privileged inputs) and was trained: copied too
        with torch.no_grad():
            torch.testing.assert_close(
                la.models.value(obs.clone())[keys.STATE_VALUE], trainer.models.value(obs.clone())[keys.STATE_VALUE]
            )
        assert is_frozen(la.models.mu) and is_frozen(la.models.delta)
        result = la.train()
    finally:
        la.close()
    assert result["init_from"] == {"source": summary["checkpoint"], "actor": True, "critic": True}
    assert load_checkpoint(result["checkpoint"])["init_from"]["actor"] is True
    # the actor trains on from there: the gamma_ahead column is a parameter like the others
    assert la.models.head.module.body.mlp[0].weight[:, -1].abs().sum() > 0


def test_lookahead_actor_from_a_blind_export_and_a_fresh_actor(blind, tmp_path):
    trainer, summary = blind
    la = lookahead(tmp_path / "la", summary["export"])
    try:
        obs = random_obs()
        torch.testing.assert_close(act(la.models.policy, obs)[0], act(trainer.models.policy, obs)[0], rtol=0, atol=1e-6)
        assert la._init_record == {
            "source": summary["export"],
            "actor": True,
            "critic": False,
        }  # an export has no critic
    finally:
        la.close()
    fresh = lookahead(
        tmp_path / "fresh",
        summary["checkpoint"],
        init_actor_from_blind=False,
        model={**SMALL_MODEL, "lookahead_actor_hidden": [64]},
    )
    try:
        assert fresh._init_record == {"source": summary["checkpoint"], "actor": False, "critic": False}
        assert fresh.models.head.module.body.mlp[0].weight.shape == (64, 52)
        for k, v in trainer.models.mu.state_dict().items():  # the encoders come all the same
            torch.testing.assert_close(fresh.models.mu.state_dict()[k], v)
    finally:
        fresh.close()


def test_lookahead_actor_from_pretrained_blind_stairs(tmp_path):
    from torchloco.deploy.export import FlatPolicy
    from torchloco.eval.system import load_policy

    la = lookahead(tmp_path / "la", "pretrained:blind_stairs", model={}, env={"action_scale": STAIRS_SCALE})
    try:
        shipped = load_policy("pretrained:blind_stairs").module
        obs = random_obs()
        flat = torch.cat([obs[keys.PROPRIO], obs[keys.EXTRINSICS], obs[keys.TERRAIN_NOW]], -1)
        with torch.no_grad():
            want = shipped.module(flat)
        torch.testing.assert_close(act(la.models.policy, obs)[0], want, rtol=0, atol=1e-5)
        assert FlatPolicy(la.models.policy).layout[-1].key == "priv/h_ahead"
    finally:
        la.close()
    # trained under another action scale, its actions would mean other joint targets here
    with pytest.raises(CheckpointError, match=r"train.init_from='pretrained:blind_stairs'.*env.action_scale"):
        lookahead(tmp_path / "la2", "pretrained:blind_stairs", model={}, env={"action_scale": 0.45})


def test_blind_actor_of_other_hidden_sizes_is_a_clear_error(blind, tmp_path):
    _, summary = blind
    for sizes in ([64, 32, 16], [16, 16]):  # another depth; a narrower layer
        with pytest.raises(
            ValueError, match=rf"hidden sizes \[32, 16\] but model.lookahead_actor_hidden is \{sizes}.*at least as wide"
        ):
            lookahead(tmp_path / "la", summary["checkpoint"], model={**SMALL_MODEL, "lookahead_actor_hidden": sizes})
    assert not (tmp_path / "la").exists()  # refused before anything was built or written


def test_wider_lookahead_actor_is_widened_around_the_blind_one_and_acts_as_it(blind, tmp_path):
    """The paper's [256, 128] from the released [128, 128], here [64, 24] from [32, 16]: the same actions and
    std at the start, gamma_{t+dt} read by the new units only, and a gradient on every new weight."""
    trainer, summary = blind
    la = lookahead(tmp_path / "la", summary["checkpoint"], model={**SMALL_MODEL, "lookahead_actor_hidden": [64, 24]})
    try:
        obs = random_obs()
        a_blind, s_blind = act(trainer.models.policy, obs)
        a_la, s_la = act(la.models.policy, obs)
        torch.testing.assert_close(a_la, a_blind, rtol=0, atol=1e-6)
        torch.testing.assert_close(s_la, s_blind, rtol=0, atol=0)
        other = obs.clone().set(keys.TERRAIN_AHEAD, -obs[keys.TERRAIN_AHEAD] + 1.0)
        torch.testing.assert_close(act(la.models.policy, other)[0], a_blind, rtol=0, atol=1e-6)
        first, second, out = [m for m in la.models.head.module.body.mlp if isinstance(m, torch.nn.Linear)]
        assert (
            first.weight.shape == (64, 42 + 8 + 1 + 1) and second.weight.shape == (24, 64) and out.weight.shape[1] == 24
        )
        assert torch.all(first.weight[:32, -1] == 0) and torch.all(first.weight[32:, -1] != 0)  # new units see ahead
        assert torch.all(second.weight[:16, 32:] == 0) and torch.all(out.weight[:, 16:] == 0)  # read through zeros
        la.models.head(
            obs.clone()
            .set(keys.LATENT_Z, torch.randn(64, 8))
            .set(keys.LATENT_GAMMA_NOW, torch.randn(64, 1))
            .set(keys.LATENT_GAMMA_AHEAD, torch.randn(64, 1))
        )[keys.LOC].square().sum().backward()
        assert out.weight.grad[:, 16:].abs().sum() > 0 and second.weight.grad[:16, 32:].abs().sum() > 0
        assert la._init_record["actor_widened_from"] == [32, 16]
    finally:
        la.close()


def test_init_from_that_is_not_a_blind_policy_is_a_clear_error(blind, tmp_path):
    trainer, summary = blind
    la = lookahead(tmp_path / "la", summary["checkpoint"])
    la.train()
    la.close()
    with pytest.raises(
        CheckpointError, match=r"train.init_from='.*ckpt_\d+.pt' is a lookahead policy; expected a blind"
    ):
        lookahead(tmp_path / "x1", la.checkpoints[-1])
    models = make_models(SMALL_MODEL)
    adapt = save_small_checkpoint(tmp_path / "adaptation.pt", models, SMALL_MODEL, stage="adaptation")
    with pytest.raises(
        CheckpointError, match=r"train.init_from='.*adaptation.pt': expected a blind policy.*stage 'adaptation'"
    ):
        lookahead(tmp_path / "x2", adapt)
    vision = tmp_path / "vision_best.pt"
    torch.save({"format": "torchloco.cms", "model": {}}, vision)
    with pytest.raises(
        CheckpointError, match=r"train.init_from='.*vision_best.pt': expected a blind policy.*not a torchloco PPO"
    ):
        lookahead(tmp_path / "x3", vision)
    with pytest.raises(CheckpointError, match=r"train.init_from='.*nope.pt'.*does not exist"):
        lookahead(tmp_path / "x4", tmp_path / "nope.pt")
    with pytest.raises(KeyError, match="no pretrained model 'nothing'"):
        lookahead(tmp_path / "x5", "pretrained:nothing")


def test_copy_refuses_actors_that_differ_beyond_the_new_input():
    blind = make_models(SMALL_MODEL).head.module
    other = make_models({**SMALL_MODEL, "lookahead_actor_hidden": [32, 8]}, lookahead=True).head.module
    with pytest.raises(ValueError, match=r"hidden sizes are \[32, 16\].*lookahead actor's \[32, 8\].*at least as wide"):
        init_lookahead_actor_from_blind(other, blind)
    with pytest.raises(ValueError, match="plus gamma_ahead"):
        init_lookahead_actor_from_blind(make_models(SMALL_MODEL).head.module, blind)


def test_lookahead_15cm_preset_composes_and_fits_its_blind_start():
    from hydra import compose, initialize_config_dir

    from torchloco.configutil import to_container
    from torchloco.envs.config import EnvConfig, actuation_of
    from torchloco.checkpoint import check_actuation
    from torchloco.trainers.ppo import check_blind_actor_fits, load_blind_policy, train_config

    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(conf, version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=lookahead_15cm"])
        mixed = compose("config", overrides=["+stage=lookahead", "terrain@env.terrain=mixed"]).env.terrain
    assert cfg.stage == "lookahead" and cfg.algo.name == "ppo_gpu" and cfg.algo.num_envs == cfg.env.num_envs == 8192
    assert cfg.env.lookahead == 0.15 and list(cfg.env.action_scale) == STAIRS_SCALE
    assert cfg.env.terrain == mixed and {"rough", "incline_up", "stairs_up", "flat"} <= set(cfg.env.terrain.mix)
    tc = train_config(cfg.train)
    assert tc.init_from == "pretrained:blind_mixed_ckpt" and tc.init_actor_from_blind
    env = EnvConfig.from_mapping(to_container(cfg.env))
    blind = load_blind_policy(tc.init_from)
    check_blind_actor_fits(blind, to_container(cfg.model), tc.init_from)  # the released [128, 128]
    check_actuation({"actuation": blind.actuation}, actuation_of(env), "preset")
