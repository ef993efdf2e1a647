"""A blind run started from a blind policy (``train.init_from``) goes on from exactly where it stood; a mu
blind to parts of e_t (``model.mu_ignores``) never sees them, carries its mask through checkpoints and
exports, and reads them as held at their running mean; the imitation term can hold the run to the policy
``train.init_from`` names, as it was trained; clear errors for a mask that does not match and a reference
without a start."""

from pathlib import Path

import pytest
import torch

from test_lookahead_init import FNS, SMALL_MODEL, act, blind, make_cfg, random_obs  # noqa: F401 (blind: a fixture)
from torchloco import keys
from torchloco.checkpoint import CheckpointError, load_checkpoint
from torchloco.modules import make_models
from torchloco.trainers.ppo import PPOTrainer
from torchloco.trainers.teacher import load_teacher

VELOCITY = slice(*keys.EXTRINSICS_PARTS["base_velocity"])
MASKED = {**SMALL_MODEL, "mu_ignores": ["base_velocity"]}


def finetune(run_dir, init_from, model=None, iterations=1, algo=None, **train):
    cfg = make_cfg(run_dir, iterations=iterations, model=model, init_from=str(init_from), **train)
    cfg["algo"].update(algo or {})
    return PPOTrainer(cfg, env_fns=FNS, log_fn=lambda s: None)


def at_mean(obs, mu):
    """``obs`` with the base velocity of e_t set to mu's running mean of it."""
    out = obs.clone()
    out[keys.EXTRINSICS][:, VELOCITY] = mu.module.norm.mean[VELOCITY]
    return out


def test_masked_mu_never_sees_the_ignored_part_and_reads_it_at_its_mean():
    plain, masked = make_models(SMALL_MODEL).mu, make_models(MASKED).mu
    state = plain.state_dict()
    state["module.norm.mean"] = torch.randn(23)
    plain.load_state_dict(state)
    masked.load_state_dict({**state, "module.input_keep": masked.state_dict()["module.input_keep"]})
    obs = random_obs()
    z = masked(obs.clone())[keys.LATENT_Z]
    other = obs.clone()
    other[keys.EXTRINSICS][:, VELOCITY] += 100.0
    torch.testing.assert_close(masked(other)[keys.LATENT_Z], z, rtol=0, atol=0)
    torch.testing.assert_close(plain(at_mean(obs, plain))[keys.LATENT_Z], z)
    # every other part still reaches z
    other = obs.clone()
    other[keys.EXTRINSICS][:, 0] += 1.0
    assert not torch.equal(masked(other)[keys.LATENT_Z], z)


def test_unknown_part_is_a_clear_error():
    with pytest.raises(ValueError, match=r"model.mu_ignores: unknown parts \['velocity'\].*'base_velocity'"):
        make_models({**SMALL_MODEL, "mu_ignores": ["velocity"]})
    with pytest.raises(ValueError, match="needs the released 23-value e_t, got extrinsics_dim 5"):
        make_models({**SMALL_MODEL, "extrinsics_dim": 5, "mu_ignores": ["friction"]})


def test_finetune_starts_as_its_blind_policy_and_trains_on(blind, tmp_path):
    trainer, summary = blind
    run = finetune(tmp_path / "ft", summary["checkpoint"])
    try:
        obs = random_obs()
        for a, b in zip(act(run.models.policy, obs), act(trainer.models.policy, obs)):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
        with torch.no_grad():  # the trained critic comes too
            torch.testing.assert_close(
                run.models.value(obs.clone())[keys.STATE_VALUE], trainer.models.value(obs.clone())[keys.STATE_VALUE]
            )
        before = {k: v.clone() for k, v in run.models.mu.state_dict().items()}
        result = run.train()
    finally:
        run.close()
    assert result["init_from"] == {"source": summary["checkpoint"], "actor": True, "critic": True}
    # a blind fine-tune trains its encoders: mu is not frozen
    assert any(not torch.equal(before[k], v) for k, v in run.models.mu.state_dict().items() if "mlp" in k)


def test_finetune_with_a_mask_reads_the_velocity_at_its_mean_and_keeps_the_mask(blind, tmp_path):
    trainer, summary = blind
    run = finetune(tmp_path / "ft", summary["export"], model=MASKED, export=True, critic_warmup_iterations=1)
    try:
        obs = random_obs()
        want = act(trainer.models.policy, at_mean(obs, trainer.models.mu))[0]
        torch.testing.assert_close(act(run.models.policy, obs)[0], want, rtol=0, atol=1e-6)
        assert run._init_record == {"source": summary["export"], "actor": True, "critic": False}  # an export
        result = run.train()
    finally:
        run.close()
    ckpt = load_checkpoint(result["checkpoint"])
    assert ckpt["model"]["mu_ignores"] == ["base_velocity"]
    for source in (result["checkpoint"], result["export"]):  # the mask travels with the policy
        teacher = load_teacher(source)
        assert teacher.models.mu.module.input_keep[VELOCITY].eq(0).all()
        obs = random_obs(seed=3)
        moved = obs.clone()
        moved[keys.EXTRINSICS][:, VELOCITY] -= 50.0
        torch.testing.assert_close(act(teacher.models.policy, moved)[0], act(teacher.models.policy, obs)[0])
        torch.testing.assert_close(
            act(teacher.models.policy, obs)[0], act(run.models.policy, obs)[0], atol=1e-6, rtol=0
        )


def test_imitation_reference_init_from_is_the_start_as_it_was_trained(blind, tmp_path):
    trainer, summary = blind
    algo = {"imitation": {"enabled": True, "reference": "init_from", "rl_weight": 1.0, "imitation_weight": 5.0}}
    run = finetune(tmp_path / "ft", summary["checkpoint"], model=MASKED, algo=algo, iterations=2, checkpoint_every=1)
    try:
        obs = random_obs()
        assert run.reference is not None
        with torch.no_grad():  # it reads the velocity, which the run's own mu does not
            torch.testing.assert_close(act(run.reference, obs)[0], act(trainer.models.policy, obs)[0])
        result = run.train()
    finally:
        run.close()
    # a resumed run reads its reference again from train.init_from
    again = finetune(
        tmp_path / "ft", summary["checkpoint"], model=MASKED, algo=algo, iterations=3, resume=result["checkpoints"][0]
    )
    try:
        torch.testing.assert_close(act(again.reference, obs)[0], act(trainer.models.policy, obs)[0])
    finally:
        again.close()


def test_bad_starts_are_clear_errors(blind, tmp_path):
    _, summary = blind
    algo = {"imitation": {"enabled": True, "reference": "init_from"}}
    with pytest.raises(ValueError, match=r"reference='init_from' needs train.init_from"):
        PPOTrainer({**make_cfg(tmp_path / "x0"), "algo": {**make_cfg(tmp_path)["algo"], **algo}}, env_fns=FNS)
    with pytest.raises(ValueError, match=r"hidden sizes \[32, 16\] but model.actor_hidden is \[64\]"):
        finetune(tmp_path / "x1", summary["checkpoint"], model={**SMALL_MODEL, "actor_hidden": [64]})
    masked = finetune(tmp_path / "m", summary["checkpoint"], model=MASKED)
    masked.train()
    masked.close()
    other = {**SMALL_MODEL, "mu_ignores": ["friction"]}
    with pytest.raises(CheckpointError, match="its mu reads another part of e_t than this run's model.mu_ignores"):
        finetune(tmp_path / "x2", masked.checkpoints[-1], model=other)
    with pytest.raises(CheckpointError, match="do not match this model config"):
        finetune(tmp_path / "x3", masked.checkpoints[-1])  # a masked mu into an unmasked one
    assert not any((tmp_path / d).exists() for d in ("x0", "x1"))


def test_proprio_presets_compose_and_fit_their_start():
    from hydra import compose, initialize_config_dir

    from torchloco.checkpoint import check_actuation
    from torchloco.configutil import to_container
    from torchloco.envs.config import EnvConfig, actuation_of
    from torchloco.trainers.ppo import check_blind_actor_fits, load_blind_policy, train_config

    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(conf, version_base="1.3"):
        gpu = compose("config", overrides=["+experiment=blind_stairs_proprio_gpu"])
        cpu = compose("config", overrides=["+experiment=blind_stairs_proprio_cpu"])
    for cfg in (gpu, cpu):
        assert cfg.stage == "blind" and list(cfg.model.mu_ignores) == ["base_velocity"]
        assert cfg.algo.imitation.reference == "init_from" and cfg.select.last > 0
        assert cfg.train.reward_schedule == [] and cfg.env.curriculum.flat_steps == 0
        tc = train_config(cfg.train)
        blind = load_blind_policy(tc.init_from)
        check_blind_actor_fits(blind, to_container(cfg.model), tc.init_from, lookahead=False)
        check_actuation({"actuation": blind.actuation}, actuation_of(EnvConfig.from_mapping(to_container(cfg.env))), "")
    assert cpu.device == "cpu" and cpu.env.num_envs == 512 and gpu.env.num_envs == 8192
