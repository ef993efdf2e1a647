"""The student stage on the real env (small sizes): PPO trains the head of a deployable policy behind its
frozen g_0, starting exactly where the start stands; the loss reads the latents the collector logged, which
are g_0's; checkpoints resume and rebuild; the export is deployable; bad starts and settings are named."""

import json

import pytest
import torch

from torchloco import keys
from torchloco.checkpoint import CheckpointError, load_checkpoint
from torchloco.deploy.export import load_exported
from torchloco.eval.system import load_policy, tensordict_policy
from torchloco.modules.adaptation import adaptation_net
from torchloco.modules.factory import policy_from_checkpoint
from torchloco.modules.policy import find_actor_head
from torchloco.trainers.ppo import PPOTrainer

START = "pretrained:blind_stairs_g0"
ENV = {
    "num_envs": 16,
    "episode_length": 200,
    "proprio_history": 50,
    "terrain": {"mix": {"flat": 1.0}},
    "action_scale": [0.45, 0.8, 0.8],
}


def make_cfg(run_dir, iterations=2, **train):
    return {
        "stage": "student",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": dict(ENV),
        "algo": {"num_envs": 16, "steps_per_env": 8, "epochs": 1, "minibatches": 2, "lr_schedule": "constant"},
        "train": {
            "init_from": START,
            "max_frames": 16 * 8 * iterations,
            "checkpoint_every": 1,
            "keep_last": 2,
            "num_workers": 1,
            "loggers": ["csv"],
            **train,
        },
    }


def quiet(_):
    """Progress lines are not what these tests check."""


def _obs(env):
    with torch.no_grad():
        return env.reset()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A student run of three iterations (no critic warm-up) and its start's weights."""
    trainer = PPOTrainer(make_cfg(tmp_path_factory.mktemp("student"), iterations=3), log_fn=quiet)
    try:
        start = {
            "g0": {k: v.clone() for k, v in adaptation_net(trainer.models.policy).state_dict().items()},
            "head": {k: v.clone() for k, v in find_actor_head(trainer.models.policy).state_dict().items()},
        }
        obs = _obs(trainer.env)
        reference = tensordict_policy(START).module
        with torch.no_grad():  # the run starts as the deployable policy it names, action for action
            torch.testing.assert_close(
                trainer.models.policy(obs.clone())[keys.ACTION], reference(obs.clone())[keys.ACTION], rtol=0, atol=0
            )
        summary = trainer.train()
        batch = next(iter(trainer.collector))
    finally:
        trainer.close()
    return trainer, summary, start, batch


def test_the_head_trains_behind_a_frozen_g0(trained):
    trainer, summary, start, _ = trained
    g0 = adaptation_net(trainer.models.policy).state_dict()
    head = find_actor_head(trainer.models.policy).state_dict()
    assert all(torch.equal(v, start["g0"][k]) for k, v in g0.items())  # weights and normaliser statistics
    assert any(not torch.equal(v, start["head"][k]) for k, v in head.items() if "mlp" in k)
    assert summary["init_from"] == {"source": START, "student": True}
    assert summary["frames"] == 16 * 8 * 3


def test_the_loss_reads_g0s_latents_from_the_batch(trained):
    trainer, _, _, batch = trained
    loss_actor = trainer._update.policy
    assert keys.PROPRIO_HISTORY not in loss_actor.in_keys  # the head alone: g_0 is not run again
    assert keys.LATENT_Z in loss_actor.in_keys
    g0 = adaptation_net(trainer.models.policy)
    flat = batch.reshape(-1)
    with torch.no_grad():
        z, gamma = g0(flat.get(keys.PROPRIO_HISTORY))
    # the collector logged what g_0 wrote (g_0 is frozen, so it is what it writes now)
    torch.testing.assert_close(flat.get(keys.LATENT_Z), z)
    torch.testing.assert_close(flat.get(keys.LATENT_GAMMA_NOW), gamma)


def test_checkpoint_rebuilds_resumes_and_exports_deployable(trained, tmp_path):
    trainer, summary, _, _ = trained
    state = load_checkpoint(summary["checkpoint"], stage="student")
    rebuilt = policy_from_checkpoint(state)
    obs = _obs(trainer.env)
    with torch.no_grad():
        torch.testing.assert_close(
            rebuilt(obs.clone())[keys.ACTION], trainer.models.policy.cpu()(obs.clone())[keys.ACTION]
        )
    assert load_policy(summary["checkpoint"]).privileged_inputs is False
    layout = json.loads(open(summary["export"].replace(".pt", ".json")).read())
    assert layout["privileged_inputs"] is False
    assert [s["key"] for s in layout["inputs"]] == ["proprio", "proprio_history"]
    exported = load_exported(summary["export"])
    flat = torch.cat([obs.get(keys.PROPRIO), obs.get(keys.PROPRIO_HISTORY).flatten(1)], dim=-1)
    with torch.no_grad():
        torch.testing.assert_close(exported(flat), rebuilt(obs.clone())[keys.ACTION], atol=1e-5, rtol=1e-5)
    # resume: one more iteration from the checkpoint, from its weights and counters
    cfg = make_cfg(tmp_path / "resumed", iterations=4, resume=summary["checkpoint"], init_from=None)
    resumed = PPOTrainer(cfg, log_fn=quiet)
    try:
        head = find_actor_head(resumed.models.policy).module.state_dict()
        saved = find_actor_head(rebuilt).module.state_dict()
        assert all(torch.equal(head[k], saved[k]) for k in saved)
        out = resumed.train()
    finally:
        resumed.close()
    assert out["frames"] == 16 * 8 * 4 and out["iterations"] == 4


def test_the_imitation_term_holds_a_student_to_its_start(tmp_path):
    cfg = make_cfg(tmp_path / "held", iterations=2)
    cfg["algo"]["imitation"] = {"enabled": True, "reference": "start", "rl_weight": 1.0, "imitation_weight": 20.0}
    cfg["env"]["imitation_kinds"] = ["flat"]
    run = PPOTrainer(cfg, log_fn=quiet)
    try:
        start = {k: v.clone() for k, v in find_actor_head(run.models.policy).module.state_dict().items()}
        ref = run.reference  # a frozen copy of the head as the loss runs it: reads g_0's latents from the batch
        assert keys.PROPRIO_HISTORY not in ref.in_keys and not any(p.requires_grad for p in ref.parameters())
        assert all(torch.equal(v, start[k]) for k, v in find_actor_head(ref).module.state_dict().items())
        summary = run.train()
    finally:
        run.close()
    assert any("imitation" in k for k in run.history[-1]), sorted(run.history[-1])
    # the anchor is kept and comes back on resume
    cfg = make_cfg(tmp_path / "held2", iterations=3, resume=summary["checkpoint"], init_from=None)
    cfg["algo"]["imitation"] = dict(run.cfg["algo"]["imitation"])
    cfg["env"]["imitation_kinds"] = ["flat"]
    resumed = PPOTrainer(cfg, log_fn=quiet)
    try:
        assert all(torch.equal(v, start[k]) for k, v in find_actor_head(resumed.reference).module.state_dict().items())
    finally:
        resumed.close()


def test_a_student_can_start_from_a_student_checkpoint(trained, tmp_path):
    _, summary, _, _ = trained
    run = PPOTrainer(make_cfg(tmp_path / "again", iterations=1, init_from=summary["checkpoint"]), log_fn=quiet)
    try:
        saved = policy_from_checkpoint(load_checkpoint(summary["checkpoint"]))
        obs = _obs(run.env)
        with torch.no_grad():
            torch.testing.assert_close(
                run.models.policy(obs.clone())[keys.ACTION], saved(obs.clone())[keys.ACTION], rtol=0, atol=0
            )
    finally:
        run.close()


def test_an_export_without_its_layout_is_named(tmp_path):
    import shutil

    from torchloco.pretrained import resolve

    lone = tmp_path / "policy.pt"
    shutil.copy(resolve(START), lone)
    cfg = make_cfg(tmp_path / "bad")
    cfg["train"]["init_from"] = str(lone)
    with pytest.raises(
        CheckpointError, match=r"is a TorchScript policy but its input layout .*policy.json' is missing"
    ):
        PPOTrainer(cfg, log_fn=quiet).close()
    assert not (tmp_path / "bad").exists()
    # a layout that is there but cut short is named too
    lone.with_suffix(".json").write_text('{"inputs": [')
    with pytest.raises(CheckpointError, match=r"input layout .*policy.json' is unreadable"):
        PPOTrainer(cfg, log_fn=quiet).close()
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        (
            {"train": {"init_from": "pretrained:blind_stairs"}},
            CheckpointError,
            "expected a deployable policy behind g_0",
        ),
        ({"train": {"init_from": None}}, ValueError, "the student stage needs train.init_from"),
        ({"train": {"init_from": "no/such/file.pt"}}, CheckpointError, "'no/such/file.pt' does not exist"),
        (
            {"algo": {"imitation": {"enabled": True, "reference": "init_from"}}},
            ValueError,
            r"algo.imitation.reference='init_from': a student run is held to a copy of its own policy",
        ),
        ({"env": {"proprio_history": 40}}, ValueError, r"histories of shape \(40, 42\); g_0 is built for \(50, 42\)"),
        ({"env": {"action_scale": [0.45, 0.45, 0.45]}}, CheckpointError, "action_scale"),
    ],
)
def test_bad_input_is_named(tmp_path, change, error, match):
    cfg = make_cfg(tmp_path / "bad")
    for node, values in change.items():
        cfg[node].update(values)
    with pytest.raises(error, match=match):
        PPOTrainer(cfg, log_fn=quiet).close()
    assert not (tmp_path / "bad").exists()  # nothing written
