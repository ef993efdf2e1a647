"""The one dataclass-from-node loader, resolve_device, resolve_workers and the one atomic JSON writer."""

from dataclasses import dataclass, field

import pytest
import torch
from omegaconf import OmegaConf

from torchloco.configutil import dataclass_from, resolve_device, resolve_workers


@dataclass
class Small:
    a: int = 1
    b: tuple = (0.1, 0.2)
    c: list = field(default_factory=list)


def test_dataclass_from_nodes_dicts_instances_and_none():
    node = OmegaConf.create({"a": 3, "b": [0.5, 0.6], "name": "preset"})
    got = dataclass_from(Small, node, "small", ignore=("name",), sequences=tuple)
    assert got == Small(a=3, b=(0.5, 0.6))
    same = Small(a=7)
    assert dataclass_from(Small, same) is same
    assert dataclass_from(Small, None) == Small()
    assert dataclass_from(Small, {"c": (1, 2)}, sequences=list).c == [1, 2]


def test_dataclass_from_names_unknown_keys_and_where():
    with pytest.raises(ValueError, match=r"small config: unknown keys \['bb', 'name'\]"):
        dataclass_from(Small, {"bb": 1, "name": "x"}, "small config")
    with pytest.raises(TypeError, match="expected a mapping"):
        dataclass_from(Small, [1, 2])


def test_resolve_device_and_workers():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_workers("auto", "cuda:0") == 1
    assert resolve_workers(None, torch.device("cpu")) >= 1
    assert resolve_workers("3", "cpu") == 3
    with pytest.raises(ValueError, match=r"train.num_workers = 0; expected an integer >= 1 or 'auto'"):
        resolve_workers(0, "cpu", "train.num_workers")


def test_write_json_is_atomic_and_strict(tmp_path, monkeypatch):
    import json
    import math
    import os

    from torchloco.configutil import write_json

    path = tmp_path / "a" / "b.json"
    assert write_json(path, {"x": math.nan, "p": tmp_path}) == path
    assert json.loads(path.read_text()) == {"x": None, "p": str(tmp_path)}  # strict JSON, paths as text
    write_json(path, {"x": math.nan}, strict=False)
    assert math.isnan(json.loads(path.read_text())["x"])

    def crash(*_):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError):
        write_json(path, {"x": 2})
    assert math.isnan(json.loads(path.read_text())["x"])  # the previous file is whole
