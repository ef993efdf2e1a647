"""Checkpoint files: the PPO checkpoint format, atomic saves (temp file + ``os.replace``), validated
loads, keep-last pruning, RNG state capture, and the actuation a policy file records.

A checkpoint is a plain dict saved with ``torch.save`` and readable with ``weights_only=True``
(tensors, numbers, strings, lists and dicts only). Trainers, evaluation and deployment all read and
write through this module; it imports nothing else of torchloco but the pretrained-name table, so
a deployed policy can check its files without the simulator or the trainers.
"""

from __future__ import annotations

import os
import random
import warnings
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

FORMAT = "torchloco.ppo"
OTHER_FORMATS = {
    "torchloco.cms": "a CMS checkpoint of the vision module g_i, which acts only inside a vision system "
    "(a JSON file naming it and a lookahead policy behind g_0: torchloco.eval.system; e.g. pretrained:vision_sim)",
}
"""What a file of another torchloco format holds, named in the error that refuses it."""
VERSION = 1
REQUIRED = (
    "format",
    "version",
    "stage",
    "policy",
    "value",
    "optimizer",
    "lr_schedule",
    "curriculum",
    "frames",
    "iteration",
    "rng",
)


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or not a torchloco PPO checkpoint."""


def rng_state() -> dict[str, Any]:
    """RNG states of torch (CPU and every CUDA device), numpy and python, as checkpoint-safe values."""
    np_state = np.random.get_state()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "name": np_state[0],
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": _to_lists(random.getstate()),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        (n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    random.setstate(_to_tuples(state["python"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _to_lists(x: Any) -> Any:
    return [_to_lists(v) for v in x] if isinstance(x, (tuple, list)) else x


def _to_tuples(x: Any) -> Any:
    return tuple(_to_tuples(v) for v in x) if isinstance(x, (tuple, list)) else x


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``path`` atomically: a temp file in the same folder, fsync, ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_checkpoint(
    path: str | os.PathLike, map_location: str | torch.device = "cpu", stage: str | None = None
) -> dict[str, Any]:
    """Read and validate a checkpoint written by the PPO trainer (``path`` may be ``pretrained:NAME``);
    with ``stage``, it must be that stage's (a run resuming itself).

    Raises:
        CheckpointError: if ``path`` does not exist, is not a file, cannot be unpickled, lacks
            the expected entries or is another stage's; the message names the path and the problem.
    """
    from torchloco.pretrained import resolve

    p = Path(resolve(path))
    if not p.exists():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    if not p.is_file():
        raise CheckpointError(f"checkpoint {str(p)!r} is not a file")
    if is_torchscript(p):
        raise CheckpointError(
            f"checkpoint {str(p)!r} is an exported (TorchScript) policy, not a checkpoint; "
            "expected a ckpt_*.pt of a training run"
        )
    try:
        state = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types for corrupt files
        raise CheckpointError(
            f"checkpoint {str(p)!r} is corrupted or not a torch file ({type(err).__name__}: {err})"
        ) from err
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        found = state.get("format") if isinstance(state, dict) else None
        what = f"; it is {OTHER_FORMATS.get(found, f'of format {found!r}')}" if isinstance(found, str) else ""
        raise CheckpointError(
            f"checkpoint {str(p)!r} is not a torchloco PPO checkpoint (expected format {FORMAT!r}){what}"
        )
    if state.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {str(p)!r} has version {state.get('version')!r}; this code reads version {VERSION}"
        )
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {str(p)!r} lacks entries {missing}")
    if stage is not None and state["stage"] != stage:
        raise CheckpointError(f"checkpoint {str(path)!r} is from stage {state['stage']!r}, this run is {stage!r}")
    return state


def checkpoint_name(frames: int) -> str:
    """File name of the checkpoint taken after ``frames`` frames."""
    return f"ckpt_{int(frames):012d}.pt"


def run_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    """A run's checkpoints (``run_dir/checkpoints/ckpt_<frames>.pt``), fewest frames first (the names
    are zero-padded, so their order is the frames' order); empty when there are none."""
    return sorted(Path(run_dir, "checkpoints").glob("ckpt_*.pt"))


def prune(paths: list[Path], keep_last: int) -> list[Path]:
    """Delete all but the last ``keep_last`` of ``paths`` (oldest first); return the kept ones.
    ``keep_last <= 0`` keeps everything."""
    if keep_last <= 0 or len(paths) <= keep_last:
        return list(paths)
    for p in paths[:-keep_last]:
        if p.exists():
            p.unlink()
    return list(paths[-keep_last:])


def is_torchscript(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a TorchScript archive (an exported policy), not a pickled checkpoint."""
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as z:
        return any("/code/" in n for n in z.namelist())


# ----------------------------------------------------------------------------------------------
# actuation: what an action means, recorded in checkpoints and exported policies
# ----------------------------------------------------------------------------------------------
ACTUATION_KEYS = ("action_scale", "action_clip", "action_delay")
"""The env settings that give an action its meaning: a policy trained under one value acts wrongly under
another, so checkpoints and exported policies record them and evaluation adopts them."""


def canonical_action_scale(value: Any) -> float | tuple[float, float, float]:
    """One positive number, or a (hip, thigh, calf) triple of them (a list or a one-element list is accepted)."""
    values = [value] if isinstance(value, (int, float)) else list(value) if isinstance(value, (list, tuple)) else None
    if not (
        values is not None and len(values) in (1, 3) and all(isinstance(v, (int, float)) and v > 0 for v in values)
    ):
        raise ValueError(f"action_scale = {value!r}; expected a number > 0 [rad] or three of them (hip, thigh, calf)")
    return float(values[0]) if len(values) == 1 else tuple(float(v) for v in values)


def canonical_actuation(actuation: Mapping[str, Any]) -> dict[str, Any]:
    """Actuation settings in one comparable, JSON-friendly form: a scale triple as a list, the clip a float,
    the delay an int (a checkpoint's tuple and an exported policy's JSON list then compare equal)."""
    out = dict(actuation)
    if "action_scale" in out:
        scale = canonical_action_scale(out["action_scale"])
        out["action_scale"] = list(scale) if isinstance(scale, tuple) else scale
    if "action_clip" in out:
        out["action_clip"] = float(out["action_clip"])
    if "action_delay" in out:
        out["action_delay"] = int(out["action_delay"])
    return out


LEGACY_ACTUATION = {"action_scale": 0.3, "action_clip": 1.0, "action_delay": 2}
"""What checkpoints and exported policies written before torchloco recorded the actuation were trained
under (unless the run overrode it): the old default ``env.action_scale`` was 0.3 rad."""


def warn_unrecorded_actuation(what: str, actuation: dict[str, Any]) -> None:
    """Warn that ``what`` (a checkpoint or exported policy) predates the recorded actuation."""
    warnings.warn(
        f"{what} records no actuation (written before it was recorded; the default then was "
        f"{LEGACY_ACTUATION}): running it with {actuation}",
        stacklevel=3,
    )


def check_actuation(state: dict[str, Any] | None, actuation: dict[str, Any], what: str) -> None:
    """Raise a :class:`CheckpointError` if ``state`` (a checkpoint) was trained under other action
    settings than ``actuation`` (the env's): its actions would mean other joint targets here."""
    if state is None:
        return
    saved = state.get("actuation")
    if saved is None:
        warn_unrecorded_actuation(f"{what}: the checkpoint", actuation)
        return
    saved, actuation = canonical_actuation(saved), canonical_actuation(actuation)
    diff = {k: (saved.get(k), v) for k, v in actuation.items() if k in saved and saved[k] != v}
    if diff:
        raise CheckpointError(
            f"{what}: the checkpoint was trained with "
            + ", ".join(f"env.{k}={a}" for k, (a, _) in diff.items())
            + " but this run has "
            + ", ".join(f"env.{k}={b}" for k, (_, b) in diff.items())
            + ": set them to the checkpoint's values"
        )
