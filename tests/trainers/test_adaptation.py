"""The adaptation stage on the real env (small sizes): DAgger lowers g_0's error, checkpoints resume,
the deployable export has no privileged input and matches the modules, bad input is named."""

import json
from pathlib import Path

import pytest
import torch

from helpers.checkpoints import save_small_checkpoint
from torchloco import keys
from torchloco.deploy.export import load_exported
from torchloco.modules import make_models
from torchloco.modules.adaptation import AdaptationConfig, make_adaptation_module
from torchloco.trainers.adaptation import AdaptationTrainer, adaptation_train_config, teacher_share
from torchloco.trainers.adaptation_config import readout_columns
from torchloco.trainers.adaptation_update import fit_readout
from torchloco.checkpoint import CheckpointError, load_checkpoint

ENV = {"num_envs": 16, "episode_length": 200, "terrain": {"mix": {"flat": 1.0}}, "action_scale": [0.45, 0.8, 0.8]}


def make_cfg(run_dir, frames=16 * 8 * 3, **adaptation):
    return {
        "stage": "adaptation",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": dict(ENV),
        "adaptation": {"steps_per_env": 8, "minibatches": 2, "heldout_steps": 0, **adaptation},
        "train": {
            "init_from": "pretrained:blind_stairs",
            "max_frames": frames,
            "checkpoint_every": 1,
            "keep_last": 2,
            "num_workers": 1,
            "loggers": ["csv"],
        },
    }


def quiet(_):
    """Progress lines are not what these tests check."""


@torch.no_grad()
def _teacher_batch(trainer):
    """One batch with the teacher driving every robot: the held-out states the error is measured on."""
    trainer.mix.use_teacher = torch.ones(tuple(trainer.env.batch_size), dtype=torch.bool)
    batch = next(iter(trainer.collector)).reshape(-1)
    targets = trainer.dagger.targets(batch)
    return batch.get(keys.PROPRIO_HISTORY), targets.get(keys.LATENT_Z), targets.get(keys.LATENT_GAMMA_NOW)


def test_dagger_lowers_the_latent_error(tmp_path):
    cfg = make_cfg(tmp_path, frames=16 * 8 * 40, teacher_share=[1.0, 1.0], lr_step=1000, epochs=4)
    cfg["train"]["checkpoint_every"] = 0
    trainer = AdaptationTrainer(cfg, log_fn=quiet)
    try:
        hist, z, g = _teacher_batch(trainer)
        before = trainer.dagger.errors(hist, z, g)
        summary = trainer.train()
        after = trainer.dagger.errors(hist, z, g)
    finally:
        trainer.close()
    assert summary["iterations"] == 40
    assert after[0] < 0.7 * before[0], f"mse z {before[0]:.4f} -> {after[0]:.4f}"
    assert after[1] < 0.7 * before[1], f"mse gamma {before[1]:.4f} -> {after[1]:.4f}"


def test_a_pending_ctrl_c_stops_the_loop_before_a_batch_trains(tmp_path, monkeypatch):
    from torchloco.trainers import interrupt

    trainer = AdaptationTrainer(make_cfg(tmp_path), log_fn=quiet)
    try:
        monkeypatch.setattr(interrupt, "_pending", True)  # a SIGINT whose exception Python dropped
        with pytest.raises(KeyboardInterrupt):
            trainer.train()
        assert trainer.iteration == 0
    finally:
        trainer.close()


def one_term_cfg(run_dir, **term):
    """30 iterations with the teacher driving every robot and the latent term off: what ``term`` alone trains."""
    cfg = make_cfg(
        run_dir, frames=16 * 8 * 30, teacher_share=[1.0, 1.0], lr_step=1000, epochs=4, latent_loss=0.0, **term
    )
    cfg["train"]["checkpoint_every"] = 0
    return cfg


def test_action_loss_fits_the_heads_actions(tmp_path):
    """With only the action term, g_0 learns latents on which the frozen head acts as on the teacher's."""
    cfg = one_term_cfg(tmp_path, action_loss=1.0, heldout_steps=4)
    trainer = AdaptationTrainer(cfg, log_fn=quiet)
    try:
        trainer.mix.use_teacher = torch.ones(tuple(trainer.env.batch_size), dtype=torch.bool)
        batch = next(iter(trainer.collector)).reshape(-1)
        targets = trainer.dagger.targets(batch)
        hist = batch.get(keys.PROPRIO_HISTORY)

        def action_error():
            with torch.no_grad():
                pz, pg = trainer.net(hist)
                return float(((trainer.dagger.head_loc(targets, pz, pg) - targets.get(keys.LOC)) ** 2).mean())

        before = action_error()
        summary = trainer.train()
        after = action_error()
    finally:
        trainer.close()
    assert "train_mse_action" in trainer.history[-1]
    assert summary["iterations"] == 30
    assert summary["heldout_steps"] == 4 * 16 and summary["heldout_mse_z"] >= 0  # the held-out rollout ran
    assert after < 0.5 * before, f"action mse {before:.4f} -> {after:.4f}"


def test_fit_readout_recovers_a_linear_map_of_z():
    gen = torch.Generator().manual_seed(0)
    z = torch.randn(4000, 8, generator=gen)
    w = torch.randn(8, 2, generator=gen)
    parts = 3.0 + z @ w * torch.tensor([2.0, 0.5]) + 0.01 * torch.randn(4000, 2, generator=gen)
    readout, r2 = fit_readout(z, parts)
    assert r2 > 0.999
    standardised = (parts - parts.mean(0)) / parts.std(0)
    assert ((z - z.mean(0)) @ readout - standardised).abs().mean() < 0.01
    _, r2_noise = fit_readout(z, torch.randn(4000, 1, generator=gen))
    assert r2_noise < 0.01


def test_readout_loss_fits_g0_along_what_z_says_of_the_yaw_rate(tmp_path):
    """With only the readout term, g_0's z comes to tell the yaw rate as the teacher's z does: the error
    along the readout falls; its R^2 and error are in each iteration's record and progress line."""
    cfg = one_term_cfg(tmp_path, readout_loss=1.0)
    lines = []
    trainer = AdaptationTrainer(cfg, log_fn=lines.append)
    try:
        trainer.mix.use_teacher = torch.ones(tuple(trainer.env.batch_size), dtype=torch.bool)
        batch = next(iter(trainer.collector)).reshape(-1)
        z = trainer.dagger.targets(batch).get(keys.LATENT_Z)
        readout, _ = fit_readout(z, batch.get(keys.EXTRINSICS)[:, trainer.dagger.readout_columns])
        hist = batch.get(keys.PROPRIO_HISTORY)

        def readout_error():
            with torch.no_grad():
                return float(((trainer.net(hist)[0] - z) @ readout).pow(2).mean())

        before = readout_error()
        trainer.train()
        after = readout_error()
    finally:
        trainer.close()
    last = trainer.history[-1]
    assert last["train_mse_readout"] >= 0 and 0 < last["readout_r2"] <= 1
    assert "readout" in lines[-1] and "R^2" in lines[-1]
    assert after < 0.7 * before, f"readout mse {before:.4f} -> {after:.4f}"


def test_readout_parts_are_checked():
    assert readout_columns(adaptation_train_config({"readout_parts": ["vx", "yaw_rate", "friction"]})) == [20, 22, 19]
    with pytest.raises(ValueError, match=r"readout_parts = \['yaw'\]; expected one or more of .*yaw_rate"):
        adaptation_train_config({"readout_parts": ["yaw"]})


def test_train_head_clones_the_teachers_actions_and_keeps_its_copy(tmp_path):
    """With train_head a copy of the teacher's head learns on the action term beside g_0; it acts in the
    rollouts, goes into the checkpoint and the export, and comes back on resume; the teacher's head, which
    makes the labels, stays as it was."""
    cfg = make_cfg(tmp_path / "a", frames=16 * 8 * 4, action_loss=1.0, train_head=True, head_lr=1e-3)
    trainer = AdaptationTrainer(cfg, log_fn=quiet)
    try:
        teacher_head = {k: v.clone() for k, v in trainer.teacher.models.head.state_dict().items()}
        assert trainer.head is not trainer.teacher.models.head
        summary = trainer.train()
        head = {k: v.clone() for k, v in trainer.head.state_dict().items()}
    finally:
        trainer.close()
    assert all(torch.equal(v, trainer.teacher.models.head.state_dict()[k]) for k, v in teacher_head.items())
    moved = [k for k in head if not torch.equal(head[k], teacher_head[k])]
    assert moved and all("norm" not in k for k in moved)  # weights learn, the observation statistics stay
    from tensordict import TensorDict

    from torchloco.eval.system import load_policy

    gen = torch.Generator().manual_seed(0)
    td = TensorDict(
        {keys.PROPRIO: torch.randn(5, 42, generator=gen), keys.PROPRIO_HISTORY: torch.randn(5, 50, 42, generator=gen)},
        [5],
    )
    obs = torch.cat([td[keys.PROPRIO], td[keys.PROPRIO_HISTORY].reshape(5, -1)], -1)
    want = load_policy(summary["checkpoint"]).module(td.clone()).get(keys.ACTION)
    assert torch.allclose(load_exported(summary["export"])(obs), want, atol=1e-5)
    with torch.no_grad():  # the student's head, not the teacher's
        latents = trainer.g0(td.clone())
        assert torch.allclose(trainer.head(latents).get(keys.LOC), want, atol=1e-5)
    resumed = make_cfg(tmp_path / "b", frames=16 * 8 * 5, action_loss=1.0, train_head=True)
    resumed["train"].update(resume=summary["checkpoint"], init_from=None)
    trainer = AdaptationTrainer(resumed, log_fn=quiet)
    try:
        assert all(torch.equal(v, trainer.head.state_dict()[k]) for k, v in head.items())
    finally:
        trainer.close()
    resumed["adaptation"]["train_head"] = False
    with pytest.raises(CheckpointError, match="adaptation.train_head = False but the checkpoint was trained with it"):
        AdaptationTrainer(resumed, log_fn=quiet)


def test_train_head_needs_the_action_term():
    with pytest.raises(ValueError, match="train_head = true with action_loss = 0.0"):
        adaptation_train_config({"train_head": True})
    with pytest.raises(ValueError, match="head_lr = 0"):
        adaptation_train_config({"action_loss": 1.0, "train_head": True, "head_lr": 0})


@pytest.mark.parametrize(
    "weights", [{"latent_loss": 0.0, "action_loss": 0.0}, {"action_loss": -1.0}, {"readout_loss": -1.0}]
)
def test_loss_weights_are_checked(weights):
    with pytest.raises(ValueError, match="latent_loss"):
        adaptation_train_config({**weights})


def test_checkpoint_resume_and_deployable_export(tmp_path):
    trainer = AdaptationTrainer(make_cfg(tmp_path / "a"), log_fn=quiet)
    try:
        summary = trainer.train()
        g0_state = {k: v.clone() for k, v in trainer.g0.state_dict().items()}
    finally:
        trainer.close()
    ckpt = load_checkpoint(summary["checkpoint"])
    assert ckpt["stage"] == "adaptation" and ckpt["frames"] == 16 * 8 * 3
    # the export reads no privileged key and acts as the modules do
    layout = json.loads(Path(summary["export"]).with_suffix(".json").read_text())
    assert layout["privileged_inputs"] is False
    assert [s["key"] for s in layout["inputs"]] == ["proprio", "proprio_history"]
    assert layout["inputs"][1]["shape"] == [50, 42]
    exported = load_exported(summary["export"])
    from torchloco.eval.system import load_policy

    loaded = load_policy(summary["checkpoint"])
    assert not loaded.privileged_inputs and loaded.history_length == 50
    from tensordict import TensorDict

    gen = torch.Generator().manual_seed(0)
    td = TensorDict(
        {keys.PROPRIO: torch.randn(5, 42, generator=gen), keys.PROPRIO_HISTORY: torch.randn(5, 50, 42, generator=gen)},
        [5],
    )
    want = loaded.module(td.clone()).get(keys.ACTION)
    obs = torch.cat([td[keys.PROPRIO], td[keys.PROPRIO_HISTORY].reshape(5, -1)], -1)
    assert torch.allclose(exported(obs), want, atol=1e-5)
    # resume: continues from the checkpoint's frames with its g_0, without the teacher's file
    cfg = make_cfg(tmp_path / "b", frames=16 * 8 * 4)
    cfg["train"].update(resume=summary["checkpoint"], init_from=None)
    trainer = AdaptationTrainer(cfg, log_fn=quiet)
    try:
        assert trainer.frames == 16 * 8 * 3
        assert all(torch.equal(v, trainer.g0.state_dict()[k]) for k, v in g0_state.items())
        assert trainer.train()["iterations"] == 4
    finally:
        trainer.close()


def test_teacher_share_schedule():
    ac = adaptation_train_config({"teacher_share": [1.0, 0.0], "teacher_share_frames": 0.5})
    assert [teacher_share(ac, f, 100) for f in (0, 25, 50, 90)] == [1.0, 0.5, 0.0, 0.0]
    with pytest.raises(ValueError, match="teacher_share"):
        adaptation_train_config({"teacher_share": [1.5, 0]})
    with pytest.raises(ValueError, match="unknown keys"):
        adaptation_train_config({"lr_steps": 3})


def test_bad_teachers_and_histories_are_named(tmp_path):
    with pytest.raises(ValueError, match="needs a teacher"):
        AdaptationTrainer({**make_cfg(tmp_path), "train": {**make_cfg(tmp_path)["train"], "init_from": None}})
    with pytest.raises(CheckpointError, match="does not exist"):
        AdaptationTrainer(
            {**make_cfg(tmp_path), "train": {**make_cfg(tmp_path)["train"], "init_from": str(tmp_path / "no.pt")}}
        )
    with pytest.raises(KeyError, match="available: .*blind_stairs"):
        AdaptationTrainer(
            {**make_cfg(tmp_path), "train": {**make_cfg(tmp_path)["train"], "init_from": "pretrained:nope"}}
        )
    # a checkpoint of the wrong stage
    models = make_models({})
    wrong = save_small_checkpoint(tmp_path / "other.pt", models, {})
    state = torch.load(wrong, weights_only=True)
    state["stage"] = "adaptation"
    torch.save(state, wrong)
    with pytest.raises(CheckpointError, match="stage 'adaptation'; expected a policy of stage blind or lookahead"):
        AdaptationTrainer({**make_cfg(tmp_path), "train": {**make_cfg(tmp_path)["train"], "init_from": str(wrong)}})
    # g_0 sizes that do not fit the teacher's latents
    with pytest.raises(ValueError, match="z_dim=4"):
        AdaptationTrainer(make_cfg(tmp_path, model={"z_dim": 4}), log_fn=quiet)
    # a history too short for the convolutions, and a history other than the module's
    with pytest.raises(ValueError, match="at least 40"):
        AdaptationConfig(history=20)
    g0 = make_adaptation_module({"history": 50})
    with pytest.raises(ValueError, match=r"history of shape \(50, 42\).*env.proprio_history=50"):
        g0.module(torch.zeros(2, 45, 42))


def test_resume_refuses_other_sizes(tmp_path):
    trainer = AdaptationTrainer(make_cfg(tmp_path / "a", frames=16 * 8), log_fn=quiet)
    try:
        ckpt = trainer.train()["checkpoint"]
    finally:
        trainer.close()
    cfg = make_cfg(tmp_path / "b", model={"embed_dim": 16})
    cfg["train"]["resume"] = ckpt
    with pytest.raises(CheckpointError, match="embed_dim"):
        AdaptationTrainer(cfg, log_fn=quiet)


SCREEN = {
    "last": 3,
    "seed": 7,
    "episodes": 2,
    "tests": {"flat": {"terrain": "flat", "command": [0.35, 0.0]}},
    "terrains": {"flat": {"mix": {"flat": 1.0}}},
    "floor": ["flat"],
    "line": 0.9,
}


def test_a_select_node_exports_the_screened_checkpoint(tmp_path, monkeypatch):
    """As in the PPO stages: the newest kept checkpoints are screened on the select node's seed and the
    chosen one (here the oldest of three, the only one over the line) is the export."""
    calls = []

    def fake_eval(cfg):
        ckpt = cfg["eval"]["checkpoint"]
        calls.append((Path(ckpt).name, cfg["seed"]))
        return {"success_rate": 1.0 if load_checkpoint(ckpt)["frames"] == 16 * 8 * 2 else 0.5, "vx_error": 0.05}

    monkeypatch.setattr("torchloco.eval.run.run", fake_eval)
    cfg = make_cfg(tmp_path, frames=16 * 8 * 4)
    cfg["train"]["keep_last"] = 3
    cfg["select"] = dict(SCREEN)
    trainer = AdaptationTrainer(cfg, log_fn=quiet)
    try:
        summary = trainer.train()
        measured = {k: v.clone() for k, v in trainer.g0.state_dict().items()}  # what the held-out errors ran
    finally:
        trainer.close()
    kept = sorted((tmp_path / "checkpoints").glob("ckpt_*.pt"))
    assert len(calls) == 3 and {c[0] for c in calls} == {p.name for p in kept} and {c[1] for c in calls} == {7}
    assert summary["export_selected"] == str(kept[0]) and Path(summary["select_screen"]).is_file()
    layout = json.loads(Path(summary["export"]).with_suffix(".json").read_text())
    assert layout["source"]["frames"] == 16 * 8 * 2
    assert all(torch.equal(v, load_checkpoint(kept[0])["g0"][k]) for k, v in measured.items())
    from tensordict import TensorDict

    from torchloco.eval.system import load_policy

    chosen = load_policy(kept[0]).module
    gen = torch.Generator().manual_seed(0)
    td = TensorDict(
        {keys.PROPRIO: torch.randn(5, 42, generator=gen), keys.PROPRIO_HISTORY: torch.randn(5, 50, 42, generator=gen)},
        [5],
    )
    obs = torch.cat([td[keys.PROPRIO], td[keys.PROPRIO_HISTORY].reshape(5, -1)], -1)
    with torch.no_grad():
        torch.testing.assert_close(load_exported(summary["export"])(obs), chosen(td.clone()).get(keys.ACTION))


def test_an_adaptation_checkpoint_goes_through_the_real_screen(tmp_path):
    from torchloco.eval.select import screen, select_config

    trainer = AdaptationTrainer(make_cfg(tmp_path, frames=16 * 8), log_fn=quiet)
    try:
        ckpt = trainer.train()["checkpoint"]
    finally:
        trainer.close()
    sc = select_config({**SCREEN, "last": 1, "episodes": 1, "num_envs": 1})
    env = {**ENV, "episode_length": 20}
    (row,) = screen([Path(ckpt)], env, None, "cpu", sc, quiet)
    assert row["checkpoint"] == ckpt and 0.0 <= row["success"]["flat"] <= 1.0 and "flat" in row["vx_error"]
