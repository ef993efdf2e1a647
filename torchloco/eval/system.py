"""Deployed systems as TensorDict modules: a policy behind ``g_0``, and the vision system (lookahead
policy + ``g_0`` + ``g_i``), loadable wherever a policy is (:func:`load_policy`, which reads every kind of policy file).

A **vision system file** composes two trained parts by reference (JSON, relative paths read from the
file's folder, ``pretrained:NAME`` allowed)::

    {"format": "torchloco.vision_system", "version": 1,
     "policy": "runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt",
     "vision": "runs/cms/<date>/vision_best.pt"}

``policy`` is a lookahead policy behind its adaptation module ``g_0`` (an adaptation checkpoint or
its export); ``vision`` is a CMS checkpoint of ``g_i``. Loaded, the privileged ``delta(h_{t+dt})``
that the adaptation stage put in front of a lookahead head is replaced by a
:class:`~torchloco.modules.vision_producer.VisionProducer`:
``with_latent_producer(head, TensorDictSequential(g_0, g_i online))``, the paper's deployed system.
Write one with :func:`write_system` (or by hand); ``recipes/evaluate.py --checkpoint system.json``
evaluates it with the camera on, sized as ``g_i`` was trained.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential

from torchloco import keys
from torchloco.checkpoint import CheckpointError
from torchloco.configutil import write_json
from torchloco.eval.policy import LoadedPolicy, inputs_of, load_policy_file

SYSTEM_FORMAT = "torchloco.vision_system"
SYSTEM_VERSION = 1


def is_system_file(path: str | os.PathLike) -> bool:
    """True when ``path`` (or ``pretrained:NAME``) is a vision system file (JSON with :data:`SYSTEM_FORMAT`)."""
    from torchloco.pretrained import resolve

    try:
        p = Path(resolve(path))
    except KeyError:  # an unknown pretrained name is no system file; loading it names the shipped ones
        return False
    if p.suffix != ".json" or not p.is_file():
        return False
    try:
        return json.loads(p.read_text()).get("format") == SYSTEM_FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def load_policy(path: str | os.PathLike, device: str | torch.device = "cpu", model_cfg: Any = None) -> LoadedPolicy:
    """Load any policy file as a TensorDict module: a PPO or adaptation checkpoint, an exported
    TorchScript policy (:func:`~torchloco.eval.policy.load_policy_file`) or a vision system file.

    Raises:
        CheckpointError: the file is missing, corrupted, or no kind of policy; the message names
            the path and the problem.
    """
    from torchloco.pretrained import resolve

    p = Path(resolve(path))
    if not p.is_file():
        raise CheckpointError(f"policy {str(p)!r} does not exist (or is not a file)")
    if is_system_file(p):  # lookahead policy + g_0 + g_i, composed by reference
        return load_system(p, device)
    return load_policy_file(p, device, model_cfg)


def write_system(path: str | os.PathLike, policy: str | os.PathLike, vision: str | os.PathLike) -> Path:
    """Write a vision system file at ``path`` composing ``policy`` and ``vision`` (paths as given:
    relative ones are read from ``path``'s folder)."""
    p = Path(path)
    if p.suffix != ".json":
        raise ValueError(f"a vision system file is JSON: {str(p)!r} should end in .json")
    return write_json(
        p, {"format": SYSTEM_FORMAT, "version": SYSTEM_VERSION, "policy": str(policy), "vision": str(vision)}
    )


def _name(key: Any) -> str:
    return key if isinstance(key, str) else "/".join(key)


def tensordict_policy(source: str | os.PathLike, device: str | torch.device = "cpu"):
    """:func:`load_policy`, with an exported policy rebuilt as TensorDict modules.

    An export only gives the action; rebuilt, its latent producers (``g_0``, or ``mu`` and ``delta`` of
    a privileged policy) write their latents into the TensorDict, where a collection logs them. The
    rebuilt policy must act as the export does.
    """
    from torchloco.checkpoint import is_torchscript
    from torchloco.deploy.export import check_same_actions
    from torchloco.modules.exported import deployable_from_exported, models_from_exported
    from torchloco.pretrained import resolve

    path = Path(resolve(source))
    if not (path.is_file() and is_torchscript(path)):  # a checkpoint or a system: TensorDict modules already
        return load_policy(source, device)
    # Rebuilt on the CPU, checked there against the export, then moved: the rebuild mixes the export's
    # tensors with new ones, which on another device would meet CPU tensors.
    loaded = load_policy(source, "cpu")
    scripted = loaded.module.module
    layout = json.loads(path.with_suffix(".json").read_text())
    names = [s["key"] for s in layout.get("inputs", [])]
    try:
        if "proprio_history" in names:
            policy = deployable_from_exported(scripted.state_dict(), layout)[0]
        else:
            policy = models_from_exported(scripted.state_dict(), lookahead="priv/h_ahead" in names)[0].policy
    except (ValueError, RuntimeError, KeyError) as err:
        raise CheckpointError(f"cannot rebuild the networks of {str(source)!r} as TensorDict modules: {err}") from err
    check_same_actions(policy, scripted, int(layout["obs_dim"]), str(source))
    policy = policy.to(device).eval()
    return dataclasses.replace(loaded, module=policy, inputs=inputs_of(policy))


def adaptation_module(policy: torch.nn.Module) -> TensorDictModule | None:
    """The TensorDictModule of ``g_0`` inside ``policy`` (None: it has none)."""
    from torchloco.modules.adaptation import AdaptationNet

    found = [m for m in policy.modules() if isinstance(m, TensorDictModule) and isinstance(m.module, AdaptationNet)]
    return found[0] if len(found) == 1 else None


def vision_producer(policy: torch.nn.Module):
    """The :class:`~torchloco.modules.vision_producer.VisionProducer` inside ``policy`` (None: it has none)."""
    from torchloco.modules.vision_producer import VisionProducer

    return next((m for m in policy.modules() if isinstance(m, VisionProducer)), None)


def lookahead_behind_g0(policy_source: str | os.PathLike, device: str | torch.device = "cpu"):
    """The policy of ``policy_source`` (:func:`tensordict_policy`), checked to be a lookahead policy behind
    ``g_0``: what a vision system is built on.

    Raises:
        ValueError: its head reads no ``gamma_ahead``, or it has no ``g_0``.
    """
    from torchloco.modules import find_actor_head

    base = tensordict_policy(policy_source, device)
    head = find_actor_head(base.module)
    if keys.LATENT_GAMMA_AHEAD not in head.in_keys:
        raise ValueError(
            f"policy {str(policy_source)!r} has no lookahead input: its head reads "
            f"{[_name(k) for k in head.in_keys]}, not {_name(keys.LATENT_GAMMA_AHEAD)!r}, which the vision "
            "module writes; expected a lookahead policy (stage lookahead) behind g_0"
        )
    if adaptation_module(base.module) is None:
        raise ValueError(
            f"policy {str(policy_source)!r} has no adaptation module g_0 (it is of stage {base.stage!r}); "
            "the vision system reads z_t and gamma_t from g_0: expected an adaptation checkpoint or its "
            "export of a lookahead policy"
        )
    return base


def compose(policy_source: str | os.PathLike, vision_source: str | os.PathLike, device: str | torch.device = "cpu"):
    """The vision system: the lookahead policy of ``policy_source`` behind its ``g_0`` and the ``g_i`` of
    ``vision_source`` (a :class:`~torchloco.eval.policy.LoadedPolicy` of kind ``vision_system``).

    Raises:
        ValueError: the policy has no lookahead input or no ``g_0``, or ``g_i`` does not predict ``gamma_ahead``.
        CheckpointError: a file is missing or not what it should be.
    """
    from torchloco.modules import find_actor_head, with_latent_producer
    from torchloco.modules.vision import load_vision_checkpoint
    from torchloco.modules.vision_producer import VisionProducer
    from torchloco.pretrained import resolve

    base = lookahead_behind_g0(policy_source, device)
    g0 = adaptation_module(base.module)
    try:
        predictor, sample_cfg, state = load_vision_checkpoint(resolve(vision_source))
    except (FileNotFoundError, ValueError) as err:
        raise CheckpointError(f"vision module {str(vision_source)!r}: {err}") from err
    producer = VisionProducer(
        predictor,
        int(sample_cfg.frame_spacing),
        state.get("camera_rate"),
        source=f"vision checkpoint {str(vision_source)!r}",
    )
    if producer.camera_rate is None:
        warnings.warn(
            f"vision checkpoint {str(vision_source)!r} records no camera rate (its logs did not say): its "
            f"frame spacing {producer.frame_spacing} is taken at the released 15 Hz",
            stacklevel=2,
        )
    system = with_latent_producer(base.module, TensorDictSequential(g0, producer)).to(device).eval()
    net = g0.module
    proprio_dim = find_actor_head(system).module.body.norm.dim
    inputs = [
        (keys.PROPRIO, proprio_dim),
        (keys.PROPRIO_HISTORY, net.cfg.history * net.cfg.obs_dim),
        (keys.CAMERA_GRAY, producer.height * producer.width),
        (keys.CAMERA_IS_NEW, 1),
        (keys.ROLL_PITCH, 2),
        (keys.COMMAND, 4),
        (keys.EPISODE_ID, 1),
    ]
    camera = {
        "width": producer.width,
        "height": producer.height,
        "rate": producer.camera_rate,
        "frame_spacing": producer.frame_spacing,
        "vision": str(vision_source),
    }
    return LoadedPolicy(
        system,
        inputs,
        "vision_system",
        base.stage,
        base.frames,
        base.actuation,
        base.commands,
        base.averaged_from,
        camera=camera,
    )


def load_system(path: str | os.PathLike, device: str | torch.device = "cpu"):
    """Read a vision system file (see the module's docstring) and :func:`compose` its parts."""
    return compose(*system_parts(path), device)


def system_parts(path: str | os.PathLike) -> tuple[str, str]:
    """``(policy, vision)`` of a vision system file (or ``pretrained:NAME``), relative paths made relative
    to the file's folder."""
    from torchloco.pretrained import PREFIX, resolve

    p = Path(resolve(path))
    try:
        spec = json.loads(p.read_text())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"vision system {str(p)!r} is unreadable ({type(err).__name__}: {err})") from err
    if spec.get("version") != SYSTEM_VERSION:
        raise CheckpointError(
            f"vision system {str(p)!r} has version {spec.get('version')!r}; this code reads {SYSTEM_VERSION}"
        )
    missing = [k for k in ("policy", "vision") if not spec.get(k)]
    if missing:
        raise CheckpointError(
            f"vision system {str(p)!r} lacks {missing}; expected 'policy' (a lookahead policy behind "
            "g_0) and 'vision' (a CMS checkpoint)"
        )

    def ref(value: str) -> str:
        value = str(value)
        return value if value.startswith(PREFIX) or os.path.isabs(value) else str(p.parent / value)

    return ref(spec["policy"]), ref(spec["vision"])


def with_policy_camera(env_node: dict | None, policy) -> dict:
    """``env_node`` with the camera that ``policy`` (a vision system) sees: the size ``g_i`` was trained on
    when the node has no camera; a camera of another size or rate is an error naming both."""
    node = dict(env_node or {})
    need = policy.camera
    if not need:
        return node
    cam = dict(node.get("camera") or {})
    cam.setdefault("width", need["width"])
    cam.setdefault("height", need["height"])
    node["camera"] = cam
    producer = vision_producer(policy.module)
    from torchloco.envs.config import EnvConfig

    rate = node.get("camera_rate", EnvConfig.camera_rate)
    if producer is not None:
        producer.check_camera(int(cam["width"]), int(cam["height"]), float(rate))
    return node
