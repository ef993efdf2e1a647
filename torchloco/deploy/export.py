"""Export a trained policy as TorchScript taking one flat observation tensor.

The exported module maps ``obs [B, D] -> action mean [B, 12]`` (the tanh mean of the Gaussian,
i.e. the deterministic action). ``obs`` concatenates the policy's external inputs in a fixed order:
``keys.PROPRIO`` first, then the other inputs in the order the policy first reads them. For the
privileged policies trained in simulation that is

* blind:     ``[proprio (42), extrinsics (23), h_t (2)]``                 -> D = 67
* lookahead: ``[proprio (42), extrinsics (23), h_t (2), h_ahead (2)]``    -> D = 69

for a head put behind another latent producer (e.g. ``with_latent_producer(policy, None)``, the
head alone) ``[proprio (42), z (8), gamma_t (1)(, gamma_ahead (1))]``, and for the deployable blind
policy behind the adaptation module ``g_0`` ``[proprio (42), proprio_history (50 x 42, flattened)]``:
an input with more than one dimension per sample is flattened into the vector (row-major) and its
``shape`` is recorded in the layout. The layout is also written
next to the file as JSON (``<name>.json``: key, start, stop of each slice) and returned.
Normaliser statistics are baked into the traced graph.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import ProbabilisticTensorDictModule, TensorDictModule, TensorDictSequential
from torch import nn

from torchloco import keys
from torchloco.configutil import write_json
from torchloco.deploy.export_record import tmp_beside


@dataclass
class Slice:
    """One input of the flat observation: ``obs[:, start:stop]`` is ``key``."""

    key: str
    start: int
    stop: int
    shape: list[int] | None = None
    """Per-sample shape of an input that is not a vector (flattened into ``start:stop``, row-major)."""


def _key_name(key: Any) -> str:
    return key if isinstance(key, str) else "/".join(key)


def deterministic_steps(module: nn.Module) -> list[TensorDictModule]:
    """The TensorDictModules a policy runs, in order, without its distribution module."""
    if isinstance(module, ProbabilisticTensorDictModule):
        return []
    if isinstance(module, TensorDictSequential):
        steps: list[TensorDictModule] = []
        for sub in module.module:
            steps += deterministic_steps(sub)
        return steps
    if isinstance(module, TensorDictModule):
        return [module]
    raise TypeError(f"cannot export a {type(module).__name__}: expected TensorDictModule / TensorDictSequential parts")


def _input_shape(step: TensorDictModule, i: int) -> list[int] | None:
    shapes = getattr(step.module, "in_shapes", None)
    return None if shapes is None or shapes[i] is None else [int(v) for v in shapes[i]]


def _input_dim(step: TensorDictModule, i: int) -> int:
    dims = getattr(step.module, "in_dims", None)
    if dims is None and hasattr(step.module, "body"):
        dims = getattr(step.module.body, "in_dims", None)
    if dims is None:
        raise TypeError(f"cannot infer the input size of {type(step.module).__name__} for key {step.in_keys[i]!r}")
    return int(dims[i])


class FlatPolicy(nn.Module):
    """Plain ``nn.Module`` running a policy's deterministic part on a flat observation tensor."""

    def __init__(self, policy: nn.Module, output_key: Any = keys.LOC) -> None:
        super().__init__()
        steps = deterministic_steps(policy)
        produced: set = set()
        external: list = []
        dims: dict = {}
        shapes: dict = {}
        for step in steps:
            for i, k in enumerate(step.in_keys):
                if k not in produced and k not in external:
                    external.append(k)
                    dims[k] = _input_dim(step, i)
                    shapes[k] = _input_shape(step, i)
            produced.update(step.out_keys)
        if output_key not in produced:
            raise ValueError(f"FlatPolicy: no step writes {output_key!r}")
        if keys.PROPRIO in external:
            external.remove(keys.PROPRIO)
            external.insert(0, keys.PROPRIO)
        self.nets = nn.ModuleList([s.module for s in steps])
        self._io = [(list(s.in_keys), list(s.out_keys)) for s in steps]
        self.output_key = output_key
        self.layout: list[Slice] = []
        start = 0
        for k in external:
            self.layout.append(Slice(_key_name(k), start, start + dims[k], shapes[k]))
            start += dims[k]
        self._external = external
        self.obs_dim = start

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        values: dict = {}
        for k, s in zip(self._external, self.layout):
            x = obs[..., s.start : s.stop]
            values[k] = x if s.shape is None else x.reshape(*obs.shape[:-1], *s.shape)
        for net, (ins, outs) in zip(self.nets, self._io):
            res = net(*[values[k] for k in ins])
            if not isinstance(res, tuple):
                res = (res,)
            for k, v in zip(outs, res):
                values[k] = v
        return values[self.output_key]


def _adaptation_config(policy: nn.Module) -> dict[str, Any] | None:
    """The settings of the ``g_0`` inside ``policy`` (None: it has none): the weights alone do not say which
    observations its strided windows read, which a rebuild of the export needs."""
    from torchloco.modules.adaptation import AdaptationNet, adaptation_net

    if not any(isinstance(m, AdaptationNet) for m in policy.modules()):
        return None
    return adaptation_net(policy).cfg.to_dict()


def export_policy(
    policy: nn.Module,
    path: str | os.PathLike,
    batch: int = 1,
    actuation: dict[str, Any] | None = None,
    commands: dict[str, Any] | None = None,
    source: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Trace ``policy`` into TorchScript at ``path`` (atomically) and write ``path``'s ``.json`` layout.

    Returns the layout dict: ``{"format", "obs_dim", "inputs": [{key, start, stop}], "output"}``, plus
    ``"actuation"`` when given (``action_scale``, ``action_clip``, ``action_delay`` of the env that
    trained it: a deployment maps the output to joint targets as ``q_default + action_scale * action``),
    ``"commands"`` when given (the command rule it was trained under, for evaluations to compare),
    ``"source"`` when given (where the weights came from, for the record), and ``"g0"`` for a policy
    behind ``g_0`` (its :class:`~torchloco.modules.adaptation.AdaptationConfig`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    was_training = policy.training
    policy.eval()
    try:
        flat = FlatPolicy(policy).eval()
        param = next(policy.parameters(), None)
        device = param.device if param is not None else torch.device("cpu")
        example = torch.zeros(batch, flat.obs_dim, device=device)
        with torch.no_grad(), warnings.catch_warnings():
            # shape checks inside the networks are constant for a given layout; torch.jit is deprecated
            # in favour of torch.export but remains the loadable-from-C++ format the brief asks for
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            traced = torch.jit.trace(flat, example, check_trace=False)
    finally:
        policy.train(was_training)
    layout = {
        "format": "torchscript",
        "obs_dim": flat.obs_dim,
        "inputs": [{k: v for k, v in asdict(s).items() if v is not None} for s in flat.layout],
        "privileged_inputs": any(s.key.split("/")[0] == keys.PRIV for s in flat.layout),
        "output": {"key": _key_name(keys.ACTION), "meaning": "deterministic action: tanh mean of the Gaussian policy"},
    }
    g0 = _adaptation_config(policy)
    if g0 is not None:
        layout["g0"] = g0
    if actuation is not None:
        layout["actuation"] = dict(actuation)
    if commands is not None:
        layout["commands"] = dict(commands)
    if source is not None:
        layout["source"] = dict(source)
    with torch.no_grad():
        layout["output"]["dim"] = int(traced(example).shape[-1])
    # the policy written aside, then the layout put in place, then the policy: a policy file that exists
    # has its layout beside it, whenever a crash comes
    tmp = tmp_beside(path)
    try:
        traced.save(str(tmp))
        write_json(path.with_suffix(".json"), layout)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return layout


def load_exported(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> torch.jit.ScriptModule:
    """Load a policy written by :func:`export_policy`."""
    return torch.jit.load(str(path), map_location=map_location)


def _check_layout(layout: Any) -> None:
    """What every reader of a layout relies on: ``obs_dim`` and ``inputs`` entries of a string ``key`` and integer
    ``start`` < ``stop``. Raises ValueError naming the first entry that is not so."""
    if not isinstance(layout, dict) or not isinstance(layout.get("inputs"), list):
        raise ValueError("expected a JSON object with an 'inputs' list")
    if not isinstance(layout.get("obs_dim"), int):
        raise ValueError(f"obs_dim = {layout.get('obs_dim')!r}; expected an integer")
    for entry in layout["inputs"]:
        ok = isinstance(entry, dict) and isinstance(entry.get("key"), str)
        ok = ok and all(isinstance(entry.get(k), int) for k in ("start", "stop")) and entry["start"] < entry["stop"]
        if not ok:
            raise ValueError(f"input entry {entry!r}; expected {{'key': str, 'start': int, 'stop': int > start}}")


def load_exported_with_layout(
    path: Path, what: str, map_location: str | torch.device = "cpu"
) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """The exported policy ``path`` (in eval mode, on ``map_location``) and its input layout (``<name>.json``).

    Raises:
        CheckpointError: the layout file is missing or unreadable, or the policy file is corrupted; the message
            names the file (``what``: how the caller names the policy).
    """
    from torchloco.checkpoint import CheckpointError

    layout_path = path.with_suffix(".json")
    if not layout_path.is_file():
        raise CheckpointError(f"{what} is a TorchScript policy but its input layout {str(layout_path)!r} is missing")
    try:
        layout = json.loads(layout_path.read_text())
        _check_layout(layout)
    except ValueError as err:
        raise CheckpointError(f"input layout {str(layout_path)!r} is unreadable ({type(err).__name__}: {err})") from err
    try:
        with warnings.catch_warnings():  # torch.jit is deprecated in favour of torch.export; export_policy writes it
            warnings.simplefilter("ignore", DeprecationWarning)
            scripted = load_exported(path, map_location).eval()
    except Exception as err:  # torch raises several types for corrupt archives
        raise CheckpointError(f"exported policy {str(path)!r} is corrupted ({type(err).__name__}: {err})") from err
    return scripted, layout


@torch.no_grad()
def check_same_actions(policy: nn.Module, scripted: nn.Module, obs_dim: int, source: str) -> None:
    """Raise a CheckpointError unless ``policy`` (networks rebuilt from the export ``scripted`` of
    ``source``) acts as the export does on random observations: the weights cannot show every setting
    (an activation, say), so a rebuild is only trusted once it gives the same actions."""
    from torchloco.checkpoint import CheckpointError

    obs = torch.randn(64, obs_dim, generator=torch.Generator().manual_seed(0))
    diff = float((FlatPolicy(policy.eval())(obs) - scripted(obs)).abs().max())
    if diff > 1e-4:
        raise CheckpointError(
            f"the networks rebuilt from {source!r} act differently from the export (max difference "
            f"{diff:.2e}); it was not trained with the released model layout"
        )


def export_checkpoint(
    checkpoint: str | os.PathLike, path: str | os.PathLike, overwrite: bool = False
) -> dict[str, Any]:
    """Export the policy of a PPO checkpoint (any ``ckpt_*.pt``, not only a run's last) to ``path``.

    The layout gets the actuation the checkpoint was trained under and, for the record, the
    checkpoint's path, stage and frames (and, for an average of checkpoints, ``averaged_from``).
    Returns the layout.

    Raises:
        CheckpointError: the checkpoint is missing, corrupted or already an exported policy.
        FileExistsError: ``path`` exists and ``overwrite`` is off (nothing is written).
    """
    from torchloco.checkpoint import CheckpointError, is_torchscript, load_checkpoint
    from torchloco.modules.factory import policy_from_checkpoint
    from torchloco.pretrained import resolve

    src, path = Path(checkpoint), Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{str(path)!r} exists; pass overwrite=True (--force) to replace it")
    if path.exists() and path.resolve() == src.resolve():
        raise CheckpointError(f"the export {str(path)!r} would replace its own checkpoint")
    file = Path(resolve(src))
    if file.is_file() and is_torchscript(file):
        raise CheckpointError(f"{str(src)!r} is already an exported policy; export a PPO checkpoint (ckpt_*.pt)")
    state = load_checkpoint(file)
    policy = policy_from_checkpoint(state, where=repr(str(file))).eval()
    source = {"checkpoint": str(src), "stage": str(state["stage"]), "frames": int(state["frames"])}
    if state.get("averaged_from"):
        source["averaged_from"] = state["averaged_from"]
    return export_policy(policy, path, actuation=state.get("actuation"), commands=state.get("commands"), source=source)
