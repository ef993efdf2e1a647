"""Small helpers to read Hydra/OmegaConf nodes, dicts and dataclasses alike."""

from __future__ import annotations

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
