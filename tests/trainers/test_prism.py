"""The prism stage on the real env (one trial each way, tiny sizes): the camera turns for the rotated phase and
back for the restored one, each fine-tune changes only the last 3 layers of g_i (every other weight and
BatchNorm statistic bit-identical), success per trial is written; a camera g_i cannot read is named first."""

import json
from pathlib import Path

import pytest
import torch

from torchloco.data import LabelConfig, SampleConfig, find_runs, read_run, target_names
from torchloco.eval.system import write_system
from torchloco.trainers.prism import run

CONF = Path(__file__).resolve().parents[2] / "conf"
H, W = 24, 32
TINY = [
    "device=cpu",
    "env.num_envs=4",
    "env.episode_length=100",
    "env.randomization.enabled=false",
    "+env.terrain.first_step=0.4",
    "prism.trials=1",
    "prism.collect.seconds=1.5",
    "prism.collect.num_workers=1",
    "prism.heldout.episodes=2",
    "prism.heldout.num_envs=2",
    "prism.heldout.num_workers=1",
    "prism.finetune.epochs=2",
    "cms.optim.batch_size=8",
]


def compose(run_dir, *overrides):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hydra_compose("config", overrides=["+stage=prism", f"run_dir={run_dir}", *TINY, *overrides])


@pytest.fixture(scope="module")
def system(lookahead_g0, tmp_path_factory):
    """The lookahead policy + g_0 + an untrained g_i whose labels (0.3 s ahead) fit second-long episodes."""
    from torchloco.modules.vision import make_vision_predictor
    from torchloco.trainers.cms import checkpoint_state

    d = tmp_path_factory.mktemp("prism_system")
    torch.manual_seed(0)
    cfg = SampleConfig(
        height=H, width=W, targets=("gamma_ahead",), smooth_window=1, labels=LabelConfig(mode="time", shift=0.3)
    )
    model = make_vision_predictor("0.5", H, W, 50, target_names=target_names(cfg.targets))
    model.set_target_stats(torch.zeros(1), torch.full((1,), 0.1))
    torch.save(checkpoint_state(model, cfg, camera_rate=15.0), d / "vision_best.pt")
    return write_system(d / "system.json", lookahead_g0, "vision_best.pt")


def _state(path):
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


def test_the_turned_camera_is_adapted_to_by_the_last_3_layers_only(system, tmp_path, capsys, monkeypatch):
    # run_dir relative to the working directory, as the presets give it: every system file it writes must
    # still name files that exist
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    summary = run(compose("run", f"prism.system={system}"))
    assert summary["camera_yaw"] == {"reference": 0.0, "rotated": 0.52, "restored": 0.0}
    assert [len(v) for v in summary["success"].values()] == [2, 2] and summary["trained_layers"] == [
        "fc1",
        "fc2",
        "fc3",
    ]
    # the collections saw the camera turned, then turned back
    for phase, yaw in (("rotated", 0.52), ("restored", 0.0)):
        log = read_run(find_runs(out / phase / "trial_01" / "logs")[0])
        assert log.meta["camera"]["yaw"] == pytest.approx(yaw)
    # each fine-tune starts from the g_i before it and changes only the head's three Linears
    chain = [
        system.parent / "vision_best.pt",
        out / "rotated" / "trial_01" / "vision_best.pt",
        out / "restored" / "trial_01" / "vision_best.pt",
    ]
    for before, after in zip(chain, chain[1:]):
        a, b = _state(before), _state(after)
        changed = {k for k in a if not torch.equal(a[k], b[k])}
        assert changed and {k.split(".")[0] for k in changed} == {"fc1", "fc2", "fc3"}, changed
        assert all(torch.equal(a[k], b[k]) for k in a if "running" in k or "num_batches" in k)
    done = json.loads((out / "restored" / "trial_01" / "DONE.json").read_text())
    assert done["finetuned_from"] == str(chain[1])
    report = json.loads((out / "prism.json").read_text())
    assert report["success"] == summary["success"] and report["reference_success"] is not None
    assert (out / "prism_success.png").stat().st_size > 1000
    assert "[prism] rotated (camera yaw 0.52 rad) trial 1/1:" in capsys.readouterr().out
    # started again: every trial is done, nothing is fine-tuned again
    stamp = chain[2].stat().st_mtime_ns
    assert run(compose("run", f"prism.system={system}"))["success"] == summary["success"]
    assert chain[2].stat().st_mtime_ns == stamp


def test_bad_input_is_named_before_anything_runs(system, lookahead_g0, tmp_path):
    def fails(match, *overrides):
        with pytest.raises(ValueError, match=match):
            run(compose(tmp_path / "r", *overrides))
        assert not (tmp_path / "r").exists()

    fails("prism.system is not set")
    fails(r"prism.system = .*ckpt_.*is not a vision system file", f"prism.system={lookahead_g0}")
    # a camera of another size, or of another rate than g_i's frame spacing was trained at
    fails(
        r"reads 24 x 32 frames \(height x width\); the camera renders 36 x 48",
        f"prism.system={system}",
        "env.camera={width: 48, height: 36}",
    )
    fails(
        r"stacks frames 4 apart at 15 Hz \(0.267 s\); the camera runs at 30 Hz",
        f"prism.system={system}",
        "env.camera_rate=30",
    )
    fails(
        r"prism.finetune = \{'last_k': 0, 'epochs': 2\}; expected", f"prism.system={system}", "prism.finetune.last_k=0"
    )
    fails(r"heldout.seed = 101 shares \[101\] with the collections", f"prism.system={system}", "prism.heldout.seed=101")
