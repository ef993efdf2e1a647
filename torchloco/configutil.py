"""Small helpers to read Hydra/OmegaConf nodes, dicts and dataclasses alike: the one dataclass-from-node
loader (:func:`dataclass_from`), :func:`resolve_device` and :func:`resolve_workers`."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def to_container(cfg: Any) -> Any:
    """A resolved plain dict/list for OmegaConf nodes; anything else unchanged."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def cfg_get(cfg: Any, name: str, default: Any = None) -> Any:
    """``cfg.name`` for mappings, OmegaConf nodes and plain objects, ``default`` when absent."""
    if cfg is None:
        return default
    if hasattr(cfg, "get"):
        return cfg.get(name, default)
    return getattr(cfg, name, default)


def strict_json(value: Any) -> Any:
    """``value`` with NaN / inf floats as ``None``, so that ``json.dumps`` writes strict JSON."""
    import math

    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def write_json(path: Any, obj: Any, *, indent: int = 2, strict: bool = True) -> Any:
    """``obj`` as JSON at ``path`` (folders made): a temp file beside it, fsync, then a rename, so that a crash
    leaves the previous file whole or none, never half of one. ``strict``: NaN / inf written as ``null``
    (:func:`strict_json`); values JSON cannot hold are written as their ``str``. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w") as f:
        json.dump(strict_json(obj) if strict else obj, f, indent=indent, default=str)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def differences(old: Any, new: Any, where: str = "") -> list[str]:
    """``key: old -> new`` for every dotted key whose value differs between two nested dicts (a recorded
    config and the one asked for now)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            out += differences(old.get(k), new.get(k), f"{where}.{k}" if where else str(k))
        return out
    return [] if old == new else [f"{where}: {old!r} -> {new!r}"]


def dataclass_from(
    cls: type, values: Any, where: str | None = None, *, ignore: tuple[str, ...] = (), sequences: type | None = None
) -> Any:
    """Build dataclass ``cls`` from a mapping or a Hydra/OmegaConf node; the one loader every config uses.

    An instance of ``cls`` comes back as it is and ``None`` gives the defaults. Unknown keys raise,
    naming them and ``where`` (a typo would otherwise silently keep a default). Keys in ``ignore``
    (such as a Hydra group's ``name``) are dropped. ``sequences`` (``tuple`` or ``list``): the type that
    list and tuple values become (Hydra gives lists; frozen fields want tuples).
    """
    from collections.abc import Mapping
    from dataclasses import fields

    if isinstance(values, cls):
        return values
    if values is None:
        return cls()
    values = to_container(values)
    where = where or cls.__name__
    if not isinstance(values, Mapping):
        raise TypeError(f"{where}: expected a mapping or {cls.__name__}, got {type(values).__name__}")
    names = {f.name for f in fields(cls)}
    values = {k: v for k, v in values.items() if k not in ignore}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; expected some of {sorted(names)}")
    if sequences is not None:
        values = {k: sequences(v) if isinstance(v, (list, tuple)) else v for k, v in values.items()}
    return cls(**values)


def resolve_device(device: Any = None):
    """``None`` / ``"auto"`` -> ``cuda:0`` when torch sees CUDA, else ``cpu``; anything else through
    ``torch.device``. Callers that keep devices as strings (env configs) take ``str(...)`` of it."""
    import torch

    if device is None or str(device) == "auto":
        return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device = {device!r}; expected 'cpu', 'cuda', 'cuda:N' or 'auto'") from err
    have = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if dev.type == "cuda" and (dev.index or 0) >= have:
        raise ValueError(
            f"device = {device!r}, but torch sees {have} CUDA device(s) here; expected 'cpu', 'auto'"
            + (f" or cuda:0..cuda:{have - 1}" if have else "")
        )
    return dev


def resolve_workers(num_workers: int | str | None, device: Any, where: str = "num_workers") -> int:
    """``None`` / ``"auto"`` -> one process on CUDA (the GPU simulator runs every env in one), else one
    per core (Warp's CPU kernels are single-threaded); otherwise an integer >= 1."""
    import torch

    if num_workers is None or str(num_workers) == "auto":
        return 1 if torch.device(device).type == "cuda" else max(1, os.cpu_count() or 1)
    try:
        n = int(num_workers)
    except (TypeError, ValueError):
        n = 0
    if n < 1:
        raise ValueError(f"{where} = {num_workers!r}; expected an integer >= 1 or 'auto'")
    return n
