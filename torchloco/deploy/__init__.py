"""Deployment: exports (TorchScript, ONNX) and the runtime that runs them on a robot.

The runtime's names load on first use (``from torchloco.deploy import Runtime``) and bring in
torch, numpy and OpenCV only; the simulator backend (:mod:`torchloco.deploy.sim_backend`) is the
one module here that imports the simulator, and only when imported by name.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Frame": "interface",
    "RobotInterface": "interface",
    "RobotState": "interface",
    "RobotStopped": "interface",
    "DeployedSystem": "networks",
    "load_deployment": "networks",
    "Runtime": "runtime",
    "RuntimeConfig": "runtime",
    "RunReport": "runtime",
    "RunRecorder": "recorder",
    "ReplayRobot": "replay",
    "compare_latents": "replay",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'torchloco.deploy' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"torchloco.deploy.{module}"), name)
    globals()[name] = value
    return value
