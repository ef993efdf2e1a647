"""Checkpoint averaging: the mean of the networks, the newest checkpoint's training state, and a
clear error (nothing written) for checkpoints that are not one run's."""

import importlib.util
from pathlib import Path

import pytest
import torch
from helpers.checkpoints import save_small_checkpoint

from torchloco.modules import make_models
from torchloco.trainers.averaging import average_checkpoints, save_average
from torchloco.checkpoint import CheckpointError, load_checkpoint

SMALL = {"mu_hidden": [16], "actor_hidden": [32], "critic_hidden": [32]}
ACTUATION = {"action_scale": [0.45, 0.8, 0.8], "action_clip": 1.0, "action_delay": 2}

spec = importlib.util.spec_from_file_location("average_recipe", Path(__file__).parents[2] / "recipes" / "average.py")
average_recipe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(average_recipe)


def _checkpoints(tmp_path, n=3, model_cfg=SMALL):
    paths = []
    for i in range(n):
        torch.manual_seed(i)
        frames = 4096 * (i + 1)
        paths.append(
            save_small_checkpoint(
                tmp_path / f"ckpt_{frames:012d}.pt",
                make_models(model_cfg),
                model_cfg,
                frames=frames,
                iteration=i + 1,
                actuation=ACTUATION,
                train_seconds=10.0 * (i + 1),
                curriculum={"level": i},
            )
        )
    return paths


def test_average_is_the_mean_of_the_networks_with_the_newest_training_state(tmp_path):
    paths = _checkpoints(tmp_path)
    states = [load_checkpoint(p) for p in paths]
    avg = average_checkpoints(list(reversed(paths)))  # order does not matter
    for entry in ("policy", "value"):
        for name, tensor in avg[entry].items():
            expected = torch.stack([s[entry][name].double() for s in states]).mean(0)
            assert torch.allclose(tensor.double(), expected.to(tensor.dtype).double()), (entry, name)
    mu = next(iter(avg["encoders"]["mu"]))
    assert torch.allclose(avg["encoders"]["mu"][mu], sum(s["encoders"]["mu"][mu] for s in states) / 3, atol=1e-6)
    # the training state is the newest checkpoint's, and the inputs are named
    assert avg["frames"] == 3 * 4096 and avg["train_seconds"] == 30.0 and avg["curriculum"] == {"level": 2}
    assert [a["frames"] for a in avg["averaged_from"]] == [3 * 4096, 2 * 4096, 4096]
    # weights: normalised; weight 3 on the first of two is 3/4 of it and 1/4 of the second
    weighted = average_checkpoints(paths[:2], [3.0, 1.0])
    name = next(iter(weighted["policy"]))
    expected = 0.75 * states[0]["policy"][name] + 0.25 * states[1]["policy"][name]
    assert torch.allclose(weighted["policy"][name], expected, atol=1e-6)
    assert [a["weight"] for a in weighted["averaged_from"]] == [0.75, 0.25]
    # the average of one network with itself is that network
    (tmp_path / "copy.pt").write_bytes(paths[0].read_bytes())
    same = average_checkpoints([paths[0], tmp_path / "copy.pt"])
    for name, tensor in same["policy"].items():
        assert torch.equal(tensor, states[0]["policy"][name]), name


def test_checkpoints_of_different_runs_or_too_few_are_refused(tmp_path):
    paths = _checkpoints(tmp_path / "a", n=2)
    with pytest.raises(CheckpointError, match="at least two checkpoints, got 1"):
        average_checkpoints(paths[:1])
    with pytest.raises(CheckpointError, match=r"weights \[1.0\]: expected 2 positive numbers"):
        average_checkpoints(paths, [1.0])
    with pytest.raises(CheckpointError, match="expected 2 positive numbers"):
        average_checkpoints(paths, [1.0, 0.0])
    with pytest.raises(CheckpointError, match="named twice"):
        average_checkpoints([paths[0], paths[0]])
    wider = _checkpoints(tmp_path / "b", n=1, model_cfg={**SMALL, "actor_hidden": [48]})
    with pytest.raises(CheckpointError, match="'model' differ"):
        average_checkpoints([paths[0], wider[0]])
    with pytest.raises(CheckpointError, match="does not exist"):
        average_checkpoints([paths[0], tmp_path / "missing.pt"])
    # the library call refuses what the recipe refuses, before reading anything
    kept = tmp_path / "kept.pt"
    kept.write_bytes(b"x")
    with pytest.raises(FileExistsError, match="exists"):
        save_average(paths, kept)
    with pytest.raises(CheckpointError, match="would replace one of its inputs"):
        save_average(paths, paths[1], overwrite=True)
    assert kept.read_bytes() == b"x"


def test_recipe_writes_an_evaluable_checkpoint_and_keeps_what_exists(tmp_path, capsys):
    paths = _checkpoints(tmp_path)
    out = tmp_path / "soup.pt"
    assert average_recipe.main(["--checkpoint", *map(str, paths), "--output", str(out)]) == 0
    assert load_checkpoint(out)["averaged_from"][0]["checkpoint"] == str(paths[0])
    before = out.read_bytes()
    # an existing output is kept without --force; an input is never the output; a bad set writes nothing
    assert average_recipe.main(["--checkpoint", *map(str, paths[:2]), "--output", str(out)]) == 2
    assert "exists; pass overwrite=True (--force)" in capsys.readouterr().err
    assert average_recipe.main(["--checkpoint", *map(str, paths[:2]), "--output", str(paths[0]), "--force"]) == 2
    assert "would replace one of its inputs" in capsys.readouterr().err
    assert average_recipe.main(["--checkpoint", str(paths[0]), "--output", str(out), "--force"]) == 2
    assert "at least two" in capsys.readouterr().err
    assert out.read_bytes() == before
    # the average loads as a policy and exports with its inputs on record
    from torchloco.deploy.export import export_checkpoint
    from torchloco.eval.system import load_policy

    assert [a["frames"] for a in load_policy(str(out)).averaged_from] == [4096, 8192, 12288]
    layout = export_checkpoint(out, tmp_path / "policy.pt")
    assert layout["source"]["averaged_from"][2] == {"checkpoint": str(paths[2]), "frames": 12288, "weight": 1 / 3}
    assert "averaged_from" not in export_checkpoint(paths[0], tmp_path / "plain.pt")["source"]


def test_an_adaptation_checkpoint_averages_its_g0_with_the_policy_that_holds_it(tmp_path):
    """An adaptation checkpoint keeps g_0 twice: inside the deployable ``policy`` and as ``g0`` (what
    ``adaptation.init_g0_from`` and resuming read). Both must be the mean, or the two copies disagree."""
    paths = _checkpoints(tmp_path)
    for i, path in enumerate(paths):
        state = load_checkpoint(path)
        torch.manual_seed(100 + i)
        state["g0"] = {"module.out.weight": torch.randn(9, 96), "module.norm.count": torch.tensor(7)}
        state["head"] = {"mlp.0.weight": torch.randn(4, 3)}
        torch.save(state, path)
    states = [load_checkpoint(p) for p in paths]
    avg = average_checkpoints(paths)
    for entry, name in (("g0", "module.out.weight"), ("head", "mlp.0.weight")):
        expected = torch.stack([s[entry][name] for s in states]).mean(0)
        assert torch.allclose(avg[entry][name], expected, atol=1e-6), entry
    assert int(avg["g0"]["module.norm.count"]) == 7
