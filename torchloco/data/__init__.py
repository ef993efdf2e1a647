"""Rollout logs (native memmap and the authors' CSV + JPEG format) and the CMS buffer.

Nothing here imports the simulator: logs written on a real robot are read the same way. The names
below load on first use, so that a deployment importing one reader or writer does not pull in
TorchRL (which only the CMS buffer needs).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "read_authors": "authors",
    "write_authors": "authors",
    "CMSBuffer": "buffer",
    "detect_format": "io",
    "find_runs": "io",
    "read_run": "io",
    "LabelConfig": "labels",
    "label_indices": "labels",
    "travelled_distance": "labels",
    "LogFormatError": "log",
    "RolloutLog": "log",
    "validate_log": "log",
    "RolloutWriter": "native",
    "read_native": "native",
    "write_native": "native",
    "TARGETS": "samples",
    "SampleConfig": "samples",
    "make_samples": "samples",
    "target_names": "samples",
    "savgol_filter": "savgol",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'torchloco.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"torchloco.data.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
