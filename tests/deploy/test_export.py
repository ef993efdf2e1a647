"""Exporting a chosen checkpoint: same actions as the checkpoint, its actuation and origin recorded,
nothing overwritten by a bad call."""

import json
from pathlib import Path

import pytest
import torch
from helpers.checkpoints import save_small_checkpoint
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchloco import keys
from torchloco.deploy.export import export_checkpoint
from torchloco.eval.system import load_policy
from torchloco.modules import make_models
from torchloco.checkpoint import CheckpointError

SMALL = {"mu_hidden": [16], "actor_hidden": [32], "critic_hidden": [32]}
TRAINED = {"action_scale": [0.45, 0.8, 0.8], "action_clip": 1.0, "action_delay": 2}


def _checkpoint(tmp_path):
    torch.manual_seed(0)
    return save_small_checkpoint(
        tmp_path / "ckpt_000000004096.pt",
        make_models(SMALL),
        SMALL,
        frames=4096,
        iteration=2,
        actuation=TRAINED,
        commands={"stairs_wz": [-0.4, 0.4]},
    )


def _obs(n=4):
    g = torch.Generator().manual_seed(1)
    return TensorDict(
        {
            keys.PROPRIO: torch.randn(n, 42, generator=g),
            keys.EXTRINSICS: torch.randn(n, 23, generator=g),
            keys.TERRAIN_NOW: torch.randn(n, 2, generator=g),
        },
        batch_size=[n],
    )


def test_exported_checkpoint_acts_as_the_checkpoint(tmp_path):
    ckpt = _checkpoint(tmp_path)
    layout = export_checkpoint(ckpt, tmp_path / "out" / "policy.pt")
    written = json.loads((tmp_path / "out" / "policy.json").read_text())
    assert written == layout
    assert layout["actuation"] == TRAINED and layout["obs_dim"] == 67
    assert layout["commands"] == {"stairs_wz": [-0.4, 0.4]}  # the command rule, for evaluations to compare
    assert layout["source"] == {"checkpoint": str(ckpt), "stage": "blind", "frames": 4096}
    a, b = load_policy(ckpt), load_policy(tmp_path / "out" / "policy.pt")
    assert b.kind == "exported" and b.actuation == TRAINED and b.commands == {"stairs_wz": [-0.4, 0.4]}
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        torch.testing.assert_close(a.module(_obs())[keys.ACTION], b.module(_obs())[keys.ACTION])


def test_export_keeps_what_exists_and_refuses_an_export(tmp_path):
    ckpt = _checkpoint(tmp_path)
    out = tmp_path / "policy.pt"
    out.write_bytes(b"an earlier export")
    with pytest.raises(FileExistsError, match="policy.pt' exists; pass overwrite=True"):
        export_checkpoint(ckpt, out)
    assert out.read_bytes() == b"an earlier export"
    export_checkpoint(ckpt, out, overwrite=True)
    with pytest.raises(CheckpointError, match="is already an exported policy"):
        export_checkpoint(out, tmp_path / "again.pt")
    with pytest.raises(CheckpointError, match="would replace its own checkpoint"):
        export_checkpoint(ckpt, ckpt, overwrite=True)
    assert load_policy(ckpt).kind == "checkpoint"
    with pytest.raises(CheckpointError, match="does not exist"):
        export_checkpoint(tmp_path / "nope.pt", tmp_path / "x.pt")
    assert not (tmp_path / "x.pt").exists()


def test_an_export_that_fails_to_write_leaves_the_earlier_one_and_no_temp_file(tmp_path, monkeypatch):
    import torchloco.deploy.export as export_module

    ckpt = _checkpoint(tmp_path)
    out = tmp_path / "out" / "policy.pt"
    export_checkpoint(ckpt, out)
    before = out.read_bytes(), out.with_suffix(".json").read_text()

    def disk_full(*args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(export_module, "write_json", disk_full)
    with pytest.raises(OSError, match="No space left"):
        export_checkpoint(ckpt, out, overwrite=True)
    assert (out.read_bytes(), out.with_suffix(".json").read_text()) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["policy.json", "policy.pt"]


@pytest.mark.parametrize(
    "edit, named",
    [
        (lambda lay: lay["inputs"][1].pop("stop"), r"input entry \{'key': '[a-z_/]+', 'start': 42"),
        (lambda lay: lay["inputs"][0].update(key=3), r"input entry \{'key': 3,"),
        (lambda lay: lay.pop("obs_dim"), r"obs_dim = None; expected an integer"),
    ],
)
def test_a_layout_with_a_bad_entry_is_named_by_every_reader(tmp_path, edit, named):
    """The evaluator, a teacher start and a student start read layouts through one loader, which checks them."""
    import shutil

    from torchloco.pretrained import resolve
    from torchloco.trainers.student_start import load_student
    from torchloco.trainers.teacher import load_teacher

    for name, read in (
        ("blind_stairs", load_teacher),
        ("blind_stairs_g0", load_student),
        ("blind_stairs", load_policy),
    ):
        pt, shipped = tmp_path / f"{name}.pt", Path(resolve(f"pretrained:{name}"))
        shutil.copy(shipped, pt)
        layout = json.loads(shipped.with_suffix(".json").read_text())
        edit(layout)
        pt.with_suffix(".json").write_text(json.dumps(layout))
        with pytest.raises(CheckpointError, match=rf"input layout .*{name}.json' is unreadable \(ValueError: {named}"):
            read(str(pt))
