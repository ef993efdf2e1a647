"""recipes/export.py: where each checkpoint's policy goes (one file, or a folder for several)."""

import importlib.util
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location("export_recipe", Path(__file__).parents[2] / "recipes" / "export.py")
export_recipe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(export_recipe)


def test_one_checkpoint_goes_to_the_file_several_to_the_folder(tmp_path):
    assert export_recipe.targets(["run/ckpt_000000004096.pt"], "policy.pt") == [
        (Path("run/ckpt_000000004096.pt"), Path("policy.pt"))
    ]
    pairs = export_recipe.targets(["a/ckpt_000000004096.pt", "a/ckpt_000000008192.pt"], str(tmp_path / "out"))
    assert [p for _, p in pairs] == [
        tmp_path / "out" / "policy_000000004096.pt",
        tmp_path / "out" / "policy_000000008192.pt",
    ]
    (tmp_path / "file.pt").write_bytes(b"x")
    with pytest.raises(SystemExit, match="is a file; with several checkpoints it must be a folder"):
        export_recipe.targets(["a/ckpt_1.pt", "b/ckpt_2.pt"], str(tmp_path / "file.pt"))
    with pytest.raises(SystemExit, match="same file"):
        export_recipe.targets(["a/ckpt_1.pt", "b/ckpt_1.pt"], str(tmp_path / "out"))
    assert (tmp_path / "file.pt").read_bytes() == b"x"
