"""Load the exported networks of a deployed system: the policy, ``g_0`` and ``g_i``, each from
TorchScript (``.pt``) or ONNX (``.onnx``), checked to be of the kind asked for.

:func:`load_deployment` takes a deployment manifest (``deployment.json``, written by
:func:`torchloco.deploy.system_export.export_deployment`) or a policy export alone::

    {"format": "torchloco.deployment", "version": 1,
     "policy": "policy.onnx", "adaptation": "adaptation.onnx",
     "vision": {"path": "vision.onnx", "frame_spacing": 4, "camera_rate": 15.0}}

Relative paths are read from the manifest's folder; ``pretrained:NAME`` is allowed. A policy that
reads ``proprio_history`` holds ``g_0`` itself (the shipped ``pretrained:blind_stairs_g0``): it runs,
but its latents are not visible, so they are logged as NaN. Only torch, numpy and onnxruntime
(for ``.onnx``) are imported here.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchloco.deploy.export_record import ExportError
from torchloco.deploy.torchscript_export import load_torchscript
from torchloco.deploy.onnx_runtime import OnnxModule

MANIFEST_FORMAT = "torchloco.deployment"
MANIFEST_VERSION = 1
PROPRIO, HISTORY = "proprio", "proprio_history"
Z, GAMMA_NOW, GAMMA_AHEAD = "latent/z", "latent/gamma_t", "latent/gamma_ahead"
ROBOT_INPUTS = (PROPRIO, HISTORY, Z, GAMMA_NOW, GAMMA_AHEAD)
"""Policy inputs a robot can give: what it measures, and the latents ``g_0`` and ``g_i`` estimate."""


def _resolve(value: str | os.PathLike) -> Path:
    from torchloco.pretrained import resolve  # no heavy imports: a name -> path table

    return Path(resolve(value))


class Network:
    """One exported network; ``net(*arrays) -> np.ndarray`` (float32), batch first.

    Attributes:
        path: the file. record: its export record (the JSON beside it). format: ``torchscript`` / ``onnx``.
    """

    def __init__(self, path: str | os.PathLike, expect: str) -> None:
        self.path = _resolve(path)
        if self.path.suffix == ".json":
            raise ExportError(
                f"{str(self.path)!r} is a JSON file; expected a {expect!r} export (.pt or .onnx); "
                "a deployment manifest is given as the system, not as one of its networks"
            )
        if self.path.suffix == ".onnx":
            self._onnx = OnnxModule(self.path, expect=expect, threads=1)
            self.record, self.format, self._ts = self._onnx.record, "onnx", None
        else:
            self._ts, self.record = load_torchscript(self.path, expect=expect)
            self.format, self._onnx = "torchscript", None

    def __call__(self, *inputs: np.ndarray) -> np.ndarray:
        if self._onnx is not None:
            return self._onnx.run(*inputs)
        with torch.inference_mode():
            out = self._ts(*[torch.from_numpy(np.ascontiguousarray(a)) for a in inputs])
        return out.numpy()

    def __repr__(self) -> str:
        return f"Network({str(self.path)!r}, {self.format}, kind {self.record.get('kind', 'policy')!r})"


@dataclass
class VisionSpec:
    """``g_i`` and how it sees: its frame size, stacked-frame spacing, IMU history and outputs."""

    net: Network
    frame_spacing: int
    camera_rate: float
    height: int
    width: int
    history: int
    names: list[str]
    mean: np.ndarray
    std: np.ndarray

    @property
    def gamma_column(self) -> int:
        return self.names.index("gamma_ahead")


@dataclass
class DeployedSystem:
    """The policy with its latent producers, as :func:`load_deployment` finds them."""

    policy: Network
    inputs: list[tuple[str, int, int, tuple[int, ...] | None]]
    """``(key, start, stop, per-sample shape)`` of the policy's flat observation."""
    obs_dim: int
    actuation: dict[str, Any]
    adaptation: Network | None = None
    z_dim: int = 8
    gamma_dim: int = 1
    vision: VisionSpec | None = None
    history: int = 0
    """Observations of proprio history kept (what the policy or ``g_0`` reads)."""
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def input_keys(self) -> list[str]:
        return [k for k, *_ in self.inputs]

    def describe(self) -> dict[str, Any]:
        return {
            "policy": str(self.policy.path),
            "format": self.policy.format,
            "inputs": self.input_keys,
            "adaptation": None if self.adaptation is None else str(self.adaptation.path),
            "vision": None if self.vision is None else str(self.vision.net.path),
            "history": self.history,
            "actuation": self.actuation,
        }


def _policy_inputs(net: Network) -> list[tuple[str, int, int, tuple[int, ...] | None]]:
    try:
        inputs = [
            (str(s["key"]), int(s["start"]), int(s["stop"]), tuple(s["shape"]) if s.get("shape") else None)
            for s in net.record["inputs"]
        ]
    except (KeyError, TypeError, ValueError) as err:
        raise ExportError(
            f"{str(net.path)!r}: its record has no usable 'inputs' layout ({type(err).__name__}: {err}); "
            "expected a policy exported by torchloco.deploy"
        ) from err
    foreign = [k for k, *_ in inputs if k not in ROBOT_INPUTS]
    if foreign:
        raise ExportError(
            f"{str(net.path)!r} reads {foreign}, which a robot does not have (privileged simulator "
            f"inputs); expected a deployable policy reading only {list(ROBOT_INPUTS)} "
            "(a policy behind g_0: stage adaptation)"
        )
    return inputs


def _actuation(net: Network) -> dict[str, Any]:
    act = net.record.get("actuation")
    if not act:
        raise ExportError(
            f"{str(net.path)!r} records no actuation (action_scale, action_clip, action_delay): the "
            "runtime cannot turn its actions into joint targets; re-export it from its checkpoint"
        )
    scale = act["action_scale"]
    scale = [float(scale)] * 12 if isinstance(scale, (int, float)) else [float(v) for v in scale] * (12 // len(scale))
    return {"action_scale": scale, "action_clip": float(act["action_clip"]), "action_delay": int(act["action_delay"])}


def _vision(spec: Any, base: Path | None) -> VisionSpec:
    if isinstance(spec, (str, os.PathLike)):
        spec = {"path": spec}
    path = str(spec["path"])
    if base is not None and not path.startswith("pretrained:") and not os.path.isabs(path):
        path = str(base / path)
    net = Network(path, "vision")
    cfg, den = net.record.get("config", {}), net.record.get("denormalize", {})
    names = list(net.record.get("output", {}).get("names") or [])
    if "gamma_ahead" not in names:
        raise ExportError(f"{str(net.path)!r} predicts {names}; the lookahead policy needs 'gamma_ahead' among them")
    return VisionSpec(
        net,
        int(spec.get("frame_spacing", 4)),
        float(spec.get("camera_rate", 15.0)),
        int(cfg["height"]),
        int(cfg["width"]),
        int(cfg["history"]),
        names,
        np.asarray(den["mean"], np.float32),
        np.asarray(den["std"], np.float32),
    )


def _read_manifest(path: Path) -> dict[str, Any]:
    try:
        spec = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ExportError(f"deployment manifest {str(path)!r} is unreadable ({type(err).__name__}: {err})") from err
    if not isinstance(spec, dict) or spec.get("format") != MANIFEST_FORMAT:
        got = spec.get("format") if isinstance(spec, dict) else type(spec).__name__
        raise ExportError(
            f"{str(path)!r} has format {got!r}; expected a deployment manifest ({MANIFEST_FORMAT!r}) "
            "or a policy export (.pt / .onnx)"
        )
    if spec.get("version") != MANIFEST_VERSION:
        raise ExportError(f"{str(path)!r} has version {spec.get('version')!r}; this code reads {MANIFEST_VERSION}")
    if not spec.get("policy"):
        raise ExportError(f"{str(path)!r} names no 'policy'")
    return spec


def load_deployment(
    source: str | os.PathLike, adaptation: str | os.PathLike | None = None, vision: Any = None
) -> DeployedSystem:
    """A :class:`DeployedSystem` from a manifest or a policy export (plus optional ``g_0`` / ``g_i`` exports).

    Raises:
        ExportError: a file is missing, of another kind (a vision model given as policy, a checkpoint
            instead of an export), or the parts do not fit together; the message names the file.
    """
    path, base = _resolve(source), None
    if path.suffix == ".json":
        spec = _read_manifest(path)
        base = path.parent

        def ref(v: str) -> str:
            return v if v.startswith("pretrained:") or os.path.isabs(v) else str(base / v)

        path = Path(ref(spec["policy"]))
        adaptation = adaptation or (ref(spec["adaptation"]) if spec.get("adaptation") else None)
        vision = vision or spec.get("vision")
    policy = Network(path, "policy")
    inputs = _policy_inputs(policy)
    keys = [k for k, *_ in inputs]
    system = DeployedSystem(
        policy, inputs, int(policy.record["obs_dim"]), _actuation(policy), source={"policy": str(policy.path)}
    )
    if HISTORY in keys:
        system.history = int(next(s for k, *_, s in inputs if k == HISTORY)[0])
    if adaptation is not None:
        system.adaptation = g0 = Network(adaptation, "adaptation")
        shape = g0.record["graph"]["inputs"][0]["shape"]
        system.history = max(system.history, int(shape[1]))
        system.z_dim, system.gamma_dim = int(g0.record.get("z_dim", 8)), int(g0.record.get("gamma_dim", 1))
    if Z in keys and system.adaptation is None:
        raise ExportError(
            f"policy {str(policy.path)!r} reads {Z!r} and {GAMMA_NOW!r}, which g_0 estimates: give its "
            "adaptation export (manifest 'adaptation' or --adaptation)"
        )
    if GAMMA_AHEAD in keys:
        if vision is None:
            raise ExportError(
                f"policy {str(policy.path)!r} is a lookahead policy (reads {GAMMA_AHEAD!r}): give the "
                "vision module g_i that estimates it (manifest 'vision' or --vision)"
            )
        system.vision = _vision(vision, base)
    elif vision is not None:
        raise ExportError(
            f"policy {str(policy.path)!r} does not read {GAMMA_AHEAD!r}: a vision module has nothing to "
            "feed; expected a lookahead policy with a vision module"
        )
    return system
