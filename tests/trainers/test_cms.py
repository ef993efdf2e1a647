"""The CMS trainer: learning on synthetic logs, fine-tuning the last layers, the by-run split."""

import pytest
import torch

from torchloco.data import CMSBuffer, SampleConfig
from torchloco.data.synthetic import make_synthetic_log
from torchloco.modules.vision import make_vision_predictor
from torchloco.trainers.cms import checkpoint_state, cms_error, load_vision_checkpoint, split_runs, train
from torchloco.checkpoint import save_checkpoint

RES = 32


@pytest.fixture(scope="module")
def buffer(tmp_path_factory):
    """5 synthetic runs (SYNTHETIC TEST DATA): the label gamma_ahead is readable from the frames."""
    cfg = SampleConfig(height=RES, width=RES, targets=("gamma_ahead",))
    buf = CMSBuffer(4000, cfg, scratch_dir=tmp_path_factory.mktemp("cms_buf"))
    for r in range(5):
        buf.add_run(make_synthetic_log(f"r{r}", seed=10 + r, n_episodes=1, episode_s=12.0, height=RES, width=RES))
    return buf


def test_training_lowers_the_validation_cms_error_well_below_the_label_variance(buffer):
    torch.manual_seed(0)
    train_runs, val_runs = ["r0", "r1", "r2", "r3"], ["r4"]
    tr, va = buffer.indices(train_runs), buffer.indices(val_runs)
    model = make_vision_predictor("0.5", RES, RES, 50, buffer.target_names)
    model.set_target_stats(*buffer.label_stats(train_runs))
    before, _ = cms_error(model, buffer, va, 64, "cpu")
    best = train(model, buffer, tr, va, epochs=5, lr=5e-3, weight_decay=5e-4, batch_size=32, milestones=(0.6, 0.9))
    # z-scored MSE: predicting the training mean scores about 1.0 on the validation run
    print("cms error before", before, "best", best)
    assert best["val_cms_error"] < 0.3, (before, best)
    assert best["val_cms_error"] < 0.5 * before


def test_zero_epochs_score_the_untrained_model_and_keep_its_weights(buffer):
    """epochs=0: the model as it is, scored (epoch 0) and handed to on_best, its weights untouched; a
    negative count is named."""
    torch.manual_seed(2)
    tr, va = buffer.indices(["r0", "r1"]), buffer.indices(["r4"])
    model = make_vision_predictor("0.5", RES, RES, 50, buffer.target_names)
    model.set_target_stats(*buffer.label_stats(["r0", "r1"]))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    seen = []
    best = train(model, buffer, tr, va, epochs=0, lr=5e-3, weight_decay=0.0, batch_size=32,
                 on_best=lambda epoch, m: seen.append(epoch))  # fmt: skip
    assert seen == [0] and best["epoch"] == 0
    assert best["val_cms_error"] == pytest.approx(cms_error(model, buffer, va, 64, "cpu")[0])
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())
    with pytest.raises(ValueError, match="cms.epochs = -1; expected an integer >= 0"):
        train(model, buffer, tr, va, epochs=-1, lr=5e-3, weight_decay=0.0, batch_size=32)


def test_finetuning_the_last_3_layers_leaves_the_others_bit_identical(buffer, tmp_path):
    torch.manual_seed(1)
    model = make_vision_predictor("0.5", RES, RES, 50, buffer.target_names)
    model.set_target_stats(*buffer.label_stats(["r0"]))
    ckpt = save_checkpoint(tmp_path / "v.pt", checkpoint_state(model, buffer.sample_cfg))
    model, sample_cfg, _ = load_vision_checkpoint(ckpt)
    assert sample_cfg.to_dict() == buffer.sample_cfg.to_dict()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    trained = model.train_last_layers(3)
    assert trained == ["fc1", "fc2", "fc3"]
    idx = buffer.indices(["r1"])[:96]
    train(model, buffer, idx, idx[:0], epochs=2, lr=5e-3, weight_decay=5e-4, batch_size=32)
    after = model.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed and all(k.split(".")[0] in {"fc1", "fc2", "fc3"} for k in changed), changed
    # BatchNorm running stats of the frozen backbone did not move either
    assert all(torch.equal(before[k], after[k]) for k in before if "running" in k or "num_batches" in k)


def test_split_is_by_run_and_bad_splits_are_named():
    tr, va = split_runs(["a", "b", "c", "d", "e"], [], 0.2, seed=0)
    assert len(va) == 1 and set(tr) | set(va) == {"a", "b", "c", "d", "e"} and not set(tr) & set(va)
    assert split_runs(["a", "b"], ["b"], 0.2, 0) == (["a"], ["b"])
    with pytest.raises(ValueError, match=r"only 1 run \(\['a'\]\)"):
        split_runs(["a"], [], 0.2, 0)
    with pytest.raises(ValueError, match=r"data.val_runs \['x'\]"):
        split_runs(["a", "b"], ["x"], 0.2, 0)
    assert split_runs(["a"], [], 0.0, 0) == (["a"], [])


def test_bad_checkpoint_is_named(tmp_path):
    torch.save({"format": "other"}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a CMS vision checkpoint"):
        load_vision_checkpoint(tmp_path / "x.pt")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_vision_checkpoint(tmp_path / "y.pt")


def test_a_pending_ctrl_c_stops_the_loop_before_an_epoch(buffer, monkeypatch):
    from torchloco.trainers import interrupt

    model = make_vision_predictor("0.5", RES, RES, 50, buffer.target_names)
    before = [p.detach().clone() for p in model.parameters()]
    monkeypatch.setattr(interrupt, "_pending", True)  # a SIGINT whose exception Python dropped
    with pytest.raises(KeyboardInterrupt):
        train(
            model,
            buffer,
            buffer.indices(["r0"]),
            buffer.indices(["r4"]),
            epochs=2,
            lr=5e-3,
            weight_decay=0.0,
            batch_size=32,
        )
    assert all(torch.equal(a, b) for a, b in zip(before, model.parameters()))
