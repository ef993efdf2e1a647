"""The policy under evaluation: a PPO or adaptation checkpoint or an exported TorchScript policy as a
TensorDict module (:class:`LoadedPolicy`), and the check that an env gives what it reads.

Vision system files (a policy and a vision module composed by reference) load through
:func:`torchloco.eval.system.load_policy`, which reads every kind.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchloco import keys
from torchloco.checkpoint import CheckpointError, is_torchscript, load_checkpoint
from torchloco.deploy.export import FlatPolicy, load_exported_with_layout
from torchloco.modules.factory import policy_from_checkpoint


def key_of(name: str) -> Any:
    """A TensorDict key from its name in a layout (``"priv/h_ahead"`` -> ``("priv", "h_ahead")``)."""
    parts = tuple(name.split("/"))
    return parts[0] if len(parts) == 1 else parts


def key_text(key: Any) -> str:
    """The name of a TensorDict key as layouts write it (the inverse of :func:`key_of`)."""
    return key if isinstance(key, str) else "/".join(key)


class ExportedPolicy(TensorDictModuleBase):
    """An exported TorchScript or ONNX policy (flat observation -> action mean) behind TensorDict keys.

    ``layout`` is the ``policy.json`` written next to it by :func:`torchloco.deploy.export.export_policy`
    (for ONNX, the ``policy.onnx.json`` record, which holds the same layout).
    """

    def __init__(self, module: torch.nn.Module, layout: dict) -> None:
        super().__init__()
        self.module = module
        self.inputs = [(key_of(s["key"]), int(s["start"]), int(s["stop"])) for s in layout["inputs"]]
        self.in_keys = [k for k, _, _ in self.inputs]
        self.out_keys = [keys.ACTION]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        nb = td.batch_dims  # inputs with more than one dimension per sample (the history) travel flattened
        obs = torch.cat([td.get(k).float().reshape(*td.batch_size, -1) for k, _, _ in self.inputs], -1)
        action = self.module(obs.reshape(-1, obs.shape[-1])).to(obs.device)  # onnxruntime answers on the CPU
        td.set(keys.ACTION, action.reshape(*obs.shape[:nb], -1))
        return td


@dataclass
class LoadedPolicy:
    """What :func:`load_policy` returns."""

    module: torch.nn.Module
    """Reads the observation keys, writes ``keys.ACTION``."""
    inputs: list[tuple[Any, int]]
    """``(key, size)`` of every observation the policy reads."""
    kind: str
    """``checkpoint`` or ``exported``."""
    stage: str | None
    """Stage that trained it (checkpoints only)."""
    frames: int | None
    """Training frames (checkpoints only)."""
    actuation: dict[str, Any] | None = None
    """``action_scale``, ``action_clip``, ``action_delay`` it was trained under (None: not recorded)."""
    commands: dict[str, Any] | None = None
    """The command rule (``CommandConfig`` fields) it was trained under (None: not recorded)."""
    averaged_from: list[dict[str, Any]] | None = None
    """The checkpoints whose weights it averages (``recipes/average.py``; None: not an average)."""
    camera: dict[str, Any] | None = None
    """The camera it sees (a vision system, :mod:`torchloco.eval.system`): ``width``, ``height`` [px], ``rate``
    [Hz] and ``frame_spacing`` its ``g_i`` was trained on; None: it reads no frames."""

    @property
    def privileged_inputs(self) -> bool:
        """Whether it reads a simulator-only input (``keys.PRIV``): False for a policy that runs on a robot."""
        return any(isinstance(k, tuple) and k[0] == keys.PRIV for k, _ in self.inputs)

    @property
    def history_length(self) -> int:
        """Observations of ``keys.PROPRIO_HISTORY`` it reads (0: none)."""
        from torchloco.envs.observations import PROPRIO_DIM

        return next((size // PROPRIO_DIM for k, size in self.inputs if k == keys.PROPRIO_HISTORY), 0)


def load_policy_file(
    path: str | os.PathLike, device: str | torch.device = "cpu", model_cfg: Any = None
) -> LoadedPolicy:
    """Load a PPO or adaptation checkpoint or an exported TorchScript policy as a TensorDict module
    (:func:`torchloco.eval.system.load_policy` reads vision system files too).

    Raises:
        CheckpointError: the file is missing, corrupted, or neither kind of policy; the message names
            the path and the problem.
    """
    from torchloco.pretrained import resolve

    p = Path(resolve(path))
    if not p.is_file():
        raise CheckpointError(f"policy {str(p)!r} does not exist (or is not a file)")
    if p.suffix == ".onnx":  # deploy.onnx_export's policy, run by onnxruntime on the CPU
        from torchloco.deploy.export_record import ExportError
        from torchloco.deploy.onnx_runtime import OnnxPolicy

        try:
            onnx = OnnxPolicy(p)
        except ExportError as err:
            raise CheckpointError(str(err)) from err
        ins = [(key_of(s["key"]), int(s["stop"]) - int(s["start"])) for s in onnx.layout["inputs"]]
        return LoadedPolicy(
            ExportedPolicy(onnx, onnx.layout), ins, "exported", None, None, onnx.actuation, onnx.layout.get("commands")
        )
    if is_torchscript(p):
        module, layout = load_exported_with_layout(p, repr(str(p)), map_location=device)  # the layout checked
        ins = [(key_of(s["key"]), s["stop"] - s["start"]) for s in layout["inputs"]]
        return LoadedPolicy(
            ExportedPolicy(module, layout), ins, "exported", None, None, layout.get("actuation"), layout.get("commands")
        )

    state = load_checkpoint(p, map_location=device)
    policy = policy_from_checkpoint(state, model_cfg, where=repr(str(p))).to(device).eval()
    return LoadedPolicy(
        policy,
        inputs_of(policy),
        "checkpoint",
        str(state["stage"]),
        int(state["frames"]),
        state.get("actuation"),
        state.get("commands"),
        state.get("averaged_from"),
    )


def inputs_of(policy: torch.nn.Module) -> list[tuple[Any, int]]:
    """``(key, size)`` of every observation a TensorDict policy reads, in its flat layout's order."""
    return [(key_of(s.key), s.stop - s.start) for s in FlatPolicy(policy).layout]


def check_inputs(env: Any, inputs: list[tuple[Any, int]]) -> None:
    """Raise a ValueError naming the key if the env lacks an observation the policy reads, or its size differs."""
    spec = env.observation_spec
    present = set(spec.keys(include_nested=True, leaves_only=True))
    nb = len(env.batch_size)
    for k, d in inputs:
        if k not in present:
            hint = " (set env.proprio_history)" if k == keys.PROPRIO_HISTORY else ""
            raise ValueError(f"the env has no observation {k!r}, which the policy reads{hint}")
        size = spec[k].shape[nb:].numel()  # per robot, flattened (the history is [L, 42])
        if size != d:
            raise ValueError(
                f"env observation {k!r} has {size} values per robot ({tuple(spec[k].shape[nb:])}), the policy reads {d}"
            )
