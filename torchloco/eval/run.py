"""Evaluate a trained policy: ``run(cfg) -> dict`` (stage ``eval``) and the pieces it is made of.

    python recipes/train.py +stage=eval eval.checkpoint=runs/blind/<date>/checkpoints/ckpt_<frames>.pt
    python recipes/evaluate.py --checkpoint PATH --terrain stairs --stair-height 0.10 0.17 --episodes 100

The policy comes from a PPO checkpoint (``torchloco.trainers.checkpoint``: the networks are rebuilt
with ``make_models(ckpt["model"])``) or from an exported TorchScript policy (``export/policy.pt`` with
its ``policy.json`` input layout). It runs deterministically (the action mean) for exactly
``eval.episodes`` finished episodes: each of the ``M`` envs runs until it has finished its share
(``episodes // M``, one more for the first ``episodes % M``); episodes beyond an env's share, and
the one in progress when collection stops, are not counted. The curriculum is off: the terrain is
``env.terrain`` (optionally restricted to ``eval.kinds`` and to risers in ``eval.stair_height``).
Each env keeps its terrain (kind, riser, tread) for all its episodes, so by default every episode
gets its own env (``eval.num_envs = min(episodes, 128)``).

Metrics (:mod:`torchloco.eval.metrics`, averaged over episodes): ``success_rate`` (the episode lasted
at least ``success_fraction`` of ``env.episode_length`` steps without falling), ``time_to_fall``
(steps survived / episode length, 1 if it did not fall), ``distance`` [m] along the heading,
``vx_error`` [m/s] ``mean |vx - vx_cmd|``, ``smoothness`` [N m] mean change of torque per step
(summed over joints), ``energy`` [J] mechanical work ``sum |tau qd| dt``, ``episode_length``
[steps], ``fall_rate``; ``by_kind`` repeats the main ones per terrain kind, with ``height_change``
[m], the terrain height under the trunk at the episode's end minus its start (how far up or down a
staircase the robots got: a robot that stands in front of the stairs "succeeds" but scores 0 here).

A second, one-robot env with the egocentric camera (``eval.camera``) can record one episode as a
video (``eval.video``, mp4) and / or an image strip (``eval.strip``, PNG): see :mod:`torchloco.eval.render`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from torchloco import keys
from torchloco.eval import metrics
from torchloco.sim.config import TERRAIN_KINDS  # names of the ``log/terrain_kind`` values, in order
from torchloco.trainers.checkpoint import CheckpointError, load_checkpoint
from torchloco.configutil import cfg_get, to_container

VIEW_AHEAD = 3.0  # [m] shortest stretch of terrain the recording's views show
METRICS = ("success_rate", "time_to_fall", "distance", "vx_error", "smoothness", "energy", "episode_length", "fall_rate")
UP_KINDS = ("stairs_up", "incline_up")
CLIMB_MIN = 0.05
"""[m] terrain height an up-hill episode must gain to count as climbing (the first tread of a riser of
5 cm or more). A blind robot that walks to the first riser and stands there survives its episode, and
``success`` alone scores that as a success."""


@dataclass
class EvalConfig:
    """The ``eval:`` node of ``conf/stage/eval.yaml``."""

    checkpoint: str | None = None
    """PPO checkpoint (``.../checkpoints/ckpt_*.pt``), exported policy (``.../export/policy.pt``) or a vision
    system file (:mod:`torchloco.eval.system`)."""
    episodes: int = 100
    """Finished episodes to count."""
    num_envs: int | None = None
    """Robots simulated at once; ``None``: ``min(episodes, 128)``. Never more than ``episodes``."""
    num_workers: int = 1
    """Env worker processes (``make_env``); ``num_envs`` must split over them."""
    kinds: list[str] | None = None
    """Restrict ``env.terrain.mix`` to these kinds (equal weights), e.g. ``[stairs_up]``; ``None``: the mix as is."""
    stair_height: list[float] | None = None
    """Riser height range ``[low, high]`` [m] (overrides ``env.terrain.step_height``), e.g. ``[0.10, 0.17]``."""
    command: list[float] | None = None
    """Fixed command ``[vx [m/s], wz [rad/s]]`` for every episode; ``None``: the env's command distribution."""
    success_fraction: float = 0.99
    """An episode succeeds when it lasts at least this fraction of ``env.episode_length`` without falling."""
    deterministic: bool = True
    """Act with the mean action (True) or sample from the policy (False)."""
    terrain_name: str | None = None
    """Label of the terrain in the report (``recipes/evaluate.py`` sets it; Hydra's choice otherwise)."""
    episodes_csv: str | None = None
    """Write one row per episode here (CSV)."""
    output: str | None = None
    """Also write the summary JSON here."""
    video: str | None = None
    """Record one episode of one robot as an mp4 here."""
    strip: str | None = None
    """Record one episode of one robot as a PNG image strip here."""
    camera: dict | None = field(default_factory=lambda: {"width": 160, "height": 120})
    """Camera of the recording env (``CameraConfig`` fields); ``None``: side / top views only."""
    record_steps: int | None = None
    """Control steps of the recorded episode (it also stops when the robot falls); ``None``: ``env.episode_length``."""
    record_kind: str | None = None
    """Terrain kind of the recorded robot; ``None``: the first of ``kinds``, else the largest share of the mix."""
    record_seed: int | None = None
    """Seed of the recording env; ``None``: the run's seed."""

    def __post_init__(self) -> None:
        if not isinstance(self.episodes, int) or isinstance(self.episodes, bool) or self.episodes < 1:
            raise ValueError(f"eval.episodes = {self.episodes!r}; expected an integer >= 1")
        if self.num_envs is not None and (not isinstance(self.num_envs, int) or self.num_envs < 1):
            raise ValueError(f"eval.num_envs = {self.num_envs!r}; expected an integer >= 1 or null")
        if not isinstance(self.num_workers, int) or self.num_workers < 1:
            raise ValueError(f"eval.num_workers = {self.num_workers!r}; expected an integer >= 1")
        if self.kinds is not None:
            self.kinds = [str(k) for k in ([self.kinds] if isinstance(self.kinds, str) else self.kinds)]
            bad = [k for k in self.kinds if k not in TERRAIN_KINDS]
            if bad or not self.kinds:
                raise ValueError(f"eval.kinds = {self.kinds}; expected a non-empty list of {TERRAIN_KINDS}")
        if self.stair_height is not None:
            sh = [float(v) for v in self.stair_height]
            if len(sh) != 2 or not 0 < sh[0] <= sh[1] <= 0.5:
                raise ValueError(f"eval.stair_height = {self.stair_height}; expected [low, high] with 0 < low <= high <= 0.5 [m]")
            self.stair_height = sh
        if self.command is not None:
            c = [float(v) for v in self.command]
            if len(c) != 2 or not all(math.isfinite(v) for v in c):
                raise ValueError(f"eval.command = {self.command}; expected [vx [m/s], wz [rad/s]]")
            self.command = c
        if not 0 < float(self.success_fraction) <= 1:
            raise ValueError(f"eval.success_fraction = {self.success_fraction}; expected in (0, 1]")
        if self.record_steps is not None and (not isinstance(self.record_steps, int) or self.record_steps < 1):
            raise ValueError(f"eval.record_steps = {self.record_steps!r}; expected an integer >= 1 or null")
        if self.record_kind is not None and self.record_kind not in TERRAIN_KINDS:
            raise ValueError(f"eval.record_kind = {self.record_kind!r}; expected one of {TERRAIN_KINDS}")




def eval_config(cfg: Any) -> EvalConfig:
    """An :class:`EvalConfig` from a mapping / OmegaConf node; unknown keys raise, naming them."""
    if isinstance(cfg, EvalConfig):
        return cfg
    values = dict(to_container(cfg) or {})
    names = {f.name for f in dataclasses.fields(EvalConfig)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"eval config: unknown keys {unknown}; expected some of {sorted(names)}")
    return EvalConfig(**values)


# ----------------------------------------------------------------------------------------------
# the policy
# ----------------------------------------------------------------------------------------------
def _key(name: str) -> Any:
    parts = tuple(name.split("/"))
    return parts[0] if len(parts) == 1 else parts


class ExportedPolicy(TensorDictModuleBase):
    """An exported TorchScript policy (flat observation -> action mean) behind TensorDict keys.

    ``layout`` is the ``policy.json`` written next to it by :func:`torchloco.deploy.export.export_policy`.
    """

    def __init__(self, module: torch.nn.Module, layout: dict) -> None:
        super().__init__()
        self.module = module
        self.inputs = [(_key(s["key"]), int(s["start"]), int(s["stop"])) for s in layout["inputs"]]
        self.in_keys = [k for k, _, _ in self.inputs]
        self.out_keys = [keys.ACTION]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        nb = td.batch_dims  # inputs with more than one dimension per sample (the history) travel flattened
        obs = torch.cat([td.get(k).float().reshape(*td.batch_size, -1) for k, _, _ in self.inputs], -1)
        td.set(keys.ACTION, self.module(obs.reshape(-1, obs.shape[-1])).reshape(*obs.shape[:nb], -1))
        return td


def _is_torchscript(path: Path) -> bool:
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as z:
        return any("/code/" in n for n in z.namelist())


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


def load_policy(path: str | os.PathLike, device: str | torch.device = "cpu", model_cfg: Any = None) -> LoadedPolicy:
    """Load a PPO checkpoint or an exported TorchScript policy as a TensorDict module.

    Raises:
        CheckpointError: the file is missing, corrupted, or neither kind of policy; the message names
            the path and the problem.
    """
    from torchloco.pretrained import resolve

    p = Path(resolve(path))
    if not p.is_file():
        raise CheckpointError(f"policy {str(p)!r} does not exist (or is not a file)")
    from torchloco.eval.system import is_system_file, load_system

    if is_system_file(p):  # lookahead policy + g_0 + g_i, composed by reference
        return load_system(p, device)
    layout_path = p.with_suffix(".json")
    if _is_torchscript(p):
        if not layout_path.is_file():
            raise CheckpointError(f"{str(p)!r} is a TorchScript policy but its input layout {str(layout_path)!r} is missing")
        try:
            layout = json.loads(layout_path.read_text())
            ins = [(_key(s["key"]), int(s["stop"]) - int(s["start"])) for s in layout["inputs"]]
        except (ValueError, KeyError, TypeError) as err:
            raise CheckpointError(f"input layout {str(layout_path)!r} is unreadable ({type(err).__name__}: {err})") from err
        try:
            with warnings.catch_warnings():  # torch.jit is deprecated in favour of torch.export; export.py writes it
                warnings.simplefilter("ignore", DeprecationWarning)
                module = torch.jit.load(str(p), map_location=device).eval()
        except Exception as err:  # torch raises several types for corrupt archives
            raise CheckpointError(f"exported policy {str(p)!r} is corrupted ({type(err).__name__}: {err})") from err
        return LoadedPolicy(ExportedPolicy(module, layout), ins, "exported", None, None, layout.get("actuation"),
                            layout.get("commands"))

    state = load_checkpoint(p, map_location=device)
    from torchloco.deploy.export import FlatPolicy
    from torchloco.modules import make_models

    if state["stage"] == "adaptation":  # the teacher's head behind g_0
        from torchloco.modules.adaptation import deployable_policy, make_adaptation_module

        lookahead = state["teacher"]["stage"] == "lookahead"
        models = make_models(state["model"], lookahead=lookahead)
        policy = deployable_policy(models.policy, make_adaptation_module(state["adaptation"]),
                                   models.delta if lookahead else None)
    else:
        models = make_models(state.get("model", model_cfg), lookahead=state["stage"] == "lookahead")
        policy = models.policy
    try:
        policy.load_state_dict(state["policy"])
    except RuntimeError as err:
        raise CheckpointError(f"the networks in {str(p)!r} do not match its model config: {err}") from err
    policy = policy.to(device).eval()
    ins = [(_key(s.key), s.stop - s.start) for s in FlatPolicy(policy).layout]
    return LoadedPolicy(policy, ins, "checkpoint", str(state["stage"]), int(state["frames"]), state.get("actuation"),
                        state.get("commands"), state.get("averaged_from"))


def _key_text(key: Any) -> str:
    return key if isinstance(key, str) else "/".join(key)


def with_policy_actuation(env_node: dict | None, policy: LoadedPolicy) -> dict:
    """``env_node`` with the action settings the policy was trained under (a note on stderr when they
    replace the config's); policies that record none are warned about and run under the config's."""
    from torchloco.envs.config import actuation_of, canonical_actuation
    from torchloco.trainers.checkpoint import warn_unrecorded_actuation

    node = dict(env_node or {})
    current = actuation_of(node)
    if policy.actuation is None:
        warn_unrecorded_actuation("the policy", current)
        return node
    changed = {k: v for k, v in canonical_actuation(policy.actuation).items() if k in current and current[k] != v}
    if changed:
        print("evaluate: using the policy's " + ", ".join(f"env.{k}={v} (config: {current[k]})" for k, v in changed.items()),
              file=sys.stderr)
        node.update(changed)
    return node


FIXED_BY_COMMAND = ("slow_prob", "vx", "wz", "stairs_vx", "stairs_wz")
"""Command fields that ``eval.command`` (``--command VX WZ``) replaces on purpose."""


def command_differences(policy: LoadedPolicy, env_cfg: Any, fixed_command: bool = False) -> dict[str, tuple[Any, Any]]:
    """``{field: (trained, evaluated)}`` where the evaluation's command rule differs from the policy's
    (empty when the policy records none). With ``fixed_command`` the fields it replaces are left out."""
    from torchloco.envs.config import commands_of

    if policy.commands is None:
        return {}
    now = commands_of(env_cfg)

    def norm(v: Any) -> Any:
        return [round(float(x), 9) for x in v] if isinstance(v, (list, tuple)) else v

    skip = FIXED_BY_COMMAND if fixed_command else ()
    return {k: (v, now[k]) for k, v in policy.commands.items()
            if k in now and k not in skip and norm(v) != norm(now[k])}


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
            raise ValueError(f"env observation {k!r} has {size} values per robot ({tuple(spec[k].shape[nb:])}), "
                             f"the policy reads {d}")


# ----------------------------------------------------------------------------------------------
# the environment
# ----------------------------------------------------------------------------------------------
def eval_env_config(env_cfg: Any, ev: EvalConfig, num_envs: int, camera: dict | None = None,
                    record_kind: str | None = None):
    """The :class:`~torchloco.envs.EnvConfig` to evaluate on: ``env_cfg`` with the curriculum off,
    ``num_envs`` robots and the ``eval`` restrictions (kinds, riser range, fixed command)."""
    from torchloco.envs import EnvConfig

    base = EnvConfig.from_mapping(env_cfg if env_cfg is not None else {})
    c = dataclasses.replace(base, num_envs=int(num_envs), curriculum=dataclasses.replace(base.curriculum, enabled=False))
    terrain = c.terrain
    if ev.kinds is not None:
        terrain = dataclasses.replace(terrain, mix={k: 1.0 for k in ev.kinds})
    if record_kind is not None:
        terrain = dataclasses.replace(terrain, mix={record_kind: 1.0})
    if ev.stair_height is not None:
        terrain = dataclasses.replace(terrain, step_height=tuple(ev.stair_height))
    c = dataclasses.replace(c, terrain=terrain)
    if ev.command is not None:
        vx, wz = ev.command
        c = dataclasses.replace(c, commands=dataclasses.replace(
            c.commands, slow_prob=0.0, vx=(vx, vx), wz=(wz, wz), stairs_vx=(vx, vx), stairs_wz=(wz, wz)))
    if camera is not None:
        from torchloco.sim.config import CameraConfig, from_mapping

        c = dataclasses.replace(c, camera=from_mapping(CameraConfig, camera))
    return c


def _slim(td: TensorDictBase) -> TensorDict:
    """The entries the metrics read, from one step ``td`` (with ``"next"``), batch ``[M]``."""
    nxt = td.get(keys.NEXT)
    out = TensorDict({}, batch_size=td.batch_size, device=td.device)
    out.set(keys.COMMAND, td.get(keys.COMMAND))
    for k in (keys.DONE, keys.TERMINATED, keys.ODOMETRY, keys.BASE_LIN_VEL, keys.JOINT_TORQUE, keys.PROPRIO):
        out.set((keys.NEXT, *((k,) if isinstance(k, str) else k)), nxt.get(k))
    for key in (keys.TERRAIN_HEIGHT, keys.TERMINATION_CAUSE, keys.BASE_ANG_VEL):  # optional: not every env has them
        value = nxt.get(key, None)
        if value is not None:
            out.set((keys.NEXT, *key), value)
    return out


def episode_metrics(episodes: TensorDictBase, max_steps: int, dt: float, fraction: float = 0.99) -> dict[str, torch.Tensor]:
    """Per-episode metrics ``[E]`` of ``episodes`` (``[E, max_steps]``, each row one episode from its start)."""
    return {
        "success": metrics.success(episodes, max_steps, fraction).float(),
        "time_to_fall": metrics.time_to_fall(episodes, max_steps),
        "distance": metrics.distance(episodes).float(),
        "vx_error": metrics.velocity_tracking_error(episodes).float(),
        "smoothness": metrics.smoothness(episodes).float(),
        "energy": metrics.energy(episodes, dt).float(),
        "episode_length": metrics.episode_length(episodes).float(),
        "fell": metrics.fell(episodes).float(),
        **({"yaw_rate_error": metrics.yaw_rate_error(episodes).float()}
           if episodes.get((keys.NEXT, *keys.BASE_ANG_VEL), None) is not None else {}),
        **({"height_change": metrics.height_change(episodes).float()}
           if episodes.get((keys.NEXT, *keys.TERRAIN_HEIGHT), None) is not None else {}),
        **({"cause": metrics.termination_cause(episodes)}
           if episodes.get((keys.NEXT, *keys.TERMINATION_CAUSE), None) is not None else {}),
    }


def climbing_success(per: dict[str, torch.Tensor]) -> torch.Tensor | None:
    """``success``, but an up-hill episode (``UP_KINDS``) must also have gained ``CLIMB_MIN`` of height
    ``[E]``; None without ``height_change`` (an env without terrain heights)."""
    if "height_change" not in per:
        return None
    return per["success"] * (~_up_hill(per) | (per["height_change"] >= CLIMB_MIN)).float()


def _up_hill(per: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.isin(per["terrain_kind"], torch.tensor([TERRAIN_KINDS.index(k) for k in UP_KINDS]))


def _summary(per: dict[str, torch.Tensor]) -> dict[str, float]:
    names = {"success_rate": "success", "fall_rate": "fell"}
    out = {m: float(per[names.get(m, m)].mean()) for m in METRICS}
    if "yaw_rate_error" in per:
        out["yaw_rate_error"] = float(per["yaw_rate_error"].mean())
    return out


@torch.no_grad()
def evaluate(env: Any, policy: torch.nn.Module, episodes: int, max_steps: int, dt: float, fraction: float = 0.99,
             deterministic: bool = True) -> tuple[dict[str, torch.Tensor], int]:
    """Run ``policy`` on ``env`` until exactly ``episodes`` episodes have finished, shared between the envs.

    Env ``i`` of ``M`` counts its first ``episodes // M (+1 if i < episodes % M)`` episodes and then keeps
    stepping uncounted until the others are done. ``env`` must start every episode at step 0 and end it
    within ``max_steps`` (truncation). Returns per-episode tensors (:func:`episode_metrics` plus
    ``terrain_kind`` and ``env``) and the number of control steps simulated.
    """
    m = int(env.batch_size.numel())
    need = torch.tensor([episodes // m + (i < episodes % m) for i in range(m)])
    counted = torch.zeros(m, dtype=torch.long)
    t_ep = torch.zeros(m, dtype=torch.long)
    rows = torch.arange(m)
    buf: TensorDict | None = None
    parts: list[dict[str, torch.Tensor]] = []
    steps = 0
    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(exploration):
        while bool((counted < need).any()):
            td = policy(td)
            td, nxt = env.step_and_maybe_reset(td)
            steps += 1
            flat = td.reshape(-1)
            slim = _slim(flat).cpu()
            if buf is None:
                buf = slim.unsqueeze(1).expand(m, max_steps).clone().zero_()
            if bool((t_ep >= max_steps).any()):
                raise RuntimeError(f"an episode ran past {max_steps} steps without a done: the env must truncate "
                                   f"at env.episode_length ({max_steps})")
            buf[rows, t_ep] = slim
            t_ep += 1
            done = flat.get((keys.NEXT, keys.DONE)).reshape(m).cpu()
            take = done & (counted < need)
            if bool(take.any()):
                ids = take.nonzero().flatten()
                eps = buf[ids].clone()
                lengths = t_ep[ids]
                pad = torch.arange(max_steps)[None] >= lengths[:, None]
                eps[pad] = 0  # the rest of the row holds older episodes' steps
                part = episode_metrics(eps, max_steps, dt, fraction)
                kind = flat.get((keys.NEXT, keys.LOG, "terrain_kind"), None)
                part["terrain_kind"] = (kind.reshape(m).cpu()[ids] if kind is not None else torch.full_like(ids, -1))
                part["env"] = ids
                parts.append(part)
            counted += done.long()
            t_ep[done] = 0
            td = nxt
    per = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    return per, steps


# ----------------------------------------------------------------------------------------------
# recording one robot
# ----------------------------------------------------------------------------------------------
@torch.no_grad()
def record_episode(env: Any, policy: torch.nn.Module, steps: int, deterministic: bool = True):
    """Run one robot (``env`` of batch ``[1]``, a :class:`~torchloco.envs.LocomotionEnv`) for at most
    ``steps`` control steps, stopping when its episode ends; returns a :class:`~torchloco.eval.render.Trace`."""
    from torchloco.eval.render import Trace

    if int(env.batch_size.numel()) != 1:
        raise ValueError(f"record_episode needs a one-robot env, got batch {tuple(env.batch_size)}")
    sim = env.sim
    trunk, feet, contact, vx, vx_cmd, frames, frame_steps = [], [], [], [], [], [], []
    fell = False
    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    td = env.reset()
    with set_exploration_type(exploration):
        for t in range(steps):
            td = policy(td)
            cmd = float(td.get(keys.COMMAND).reshape(-1)[0])
            td = env.step(td)
            nxt = td.get(keys.NEXT)
            trunk.append(nxt.get(keys.BASE_POS).reshape(3).cpu().numpy())
            feet.append(sim.foot_pos.reshape(4, 3).cpu().numpy().copy())
            contact.append(nxt.get(keys.FOOT_CONTACT).reshape(4).cpu().numpy())
            vx.append(float(nxt.get(keys.BASE_LIN_VEL).reshape(-1)[0]))
            vx_cmd.append(cmd)
            if keys.CAMERA_GRAY in nxt.keys(include_nested=True) and bool(nxt.get(keys.CAMERA_IS_NEW).reshape(-1)[0]):
                frames.append(nxt.get(keys.CAMERA_GRAY)[0].cpu().numpy().copy())
                frame_steps.append(t)
            if bool(nxt.get(keys.DONE).reshape(-1)[0]):
                fell = bool(nxt.get(keys.TERMINATED).reshape(-1)[0])
                break
            td = step_mdp(td)
    trunk_a, feet_a = np.stack(trunk), np.stack(feet)
    # terrain under the path (profile for the side view) and around it (height map for the top view),
    # over at least VIEW_AHEAD metres from the start so that the terrain ahead shows even if the robot stands
    xs = np.concatenate([trunk_a[:, 0], feet_a[..., 0].ravel()])
    ys = np.concatenate([trunk_a[:, 1], feet_a[..., 1].ravel()])
    x0 = float(xs.min()) - 0.3
    x1 = max(float(xs.max()) + 0.5, x0 + VIEW_AHEAD)
    yc, half = float(np.median(trunk_a[:, 1])), max(float(np.abs(ys - np.median(trunk_a[:, 1])).max()) + 0.3, 0.6)
    y0, y1 = yc - half, yc + half
    px = np.linspace(x0, x1, 400)
    py = np.full_like(px, float(np.median(trunk_a[:, 1])))
    res = 0.02  # [m] height-map cell
    gx = np.arange(x0, x1, res)
    gy = np.arange(y0, y1, res)
    grid = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
    pts = torch.as_tensor(np.concatenate([np.stack([px, py], -1), grid]), dtype=torch.float32, device=sim.all_worlds.device)
    heights = sim.height(sim.all_worlds[:1, None], pts[None]).reshape(-1).cpu().numpy()
    return Trace(trunk=trunk_a, feet=feet_a, contact=np.stack(contact).astype(bool), vx=np.array(vx), vx_cmd=np.array(vx_cmd),
                 dt=float(sim.control_dt), profile_x=px, profile_z=heights[: len(px)],
                 height_map=heights[len(px):].reshape(len(gy), len(gx)), map_extent=(x0, x1, y0, y1),
                 frames=frames, frame_steps=frame_steps, fell=fell)


# ----------------------------------------------------------------------------------------------
# the stage
# ----------------------------------------------------------------------------------------------
def _terrain_choice() -> str | None:
    """The terrain preset chosen on the Hydra command line, if this runs under Hydra."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return HydraConfig.get().runtime.choices.get("terrain@env.terrain")


def _by_kind(per: dict[str, torch.Tensor]) -> dict[str, dict[str, float]]:
    out = {}
    for k in per["terrain_kind"].unique().tolist():
        sel = per["terrain_kind"] == k
        name = TERRAIN_KINDS[k] if 0 <= k < len(TERRAIN_KINDS) else str(k)
        out[name] = {"episodes": int(sel.sum()), "success_rate": float(per["success"][sel].mean()),
                     "time_to_fall": float(per["time_to_fall"][sel].mean()), "distance": float(per["distance"][sel].mean())}
        if "height_change" in per:
            out[name]["height_change"] = float(per["height_change"][sel].mean())
            if name in UP_KINDS:
                out[name]["climbed"] = float((per["height_change"][sel] >= CLIMB_MIN).float().mean())
                out[name]["climbing_success_rate"] = float(climbing_success(per)[sel].mean())
        if "cause" in per:
            out[name]["fall_causes"] = metrics.cause_shares(per["cause"][sel])
    return out


def _write_csv(path: str, per: dict[str, torch.Tensor]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    numeric = ["time_to_fall", "distance", "vx_error", "smoothness", "energy"] + [
        k for k in ("yaw_rate_error", "height_change") if k in per]
    cols = ["episode", "env", "terrain_kind", "success", "fell", "episode_length", *numeric] + (
        ["fall_cause"] if "cause" in per else [])
    with open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(len(per["success"])):
            k = int(per["terrain_kind"][i])
            w.writerow([i, int(per["env"][i]), TERRAIN_KINDS[k] if 0 <= k < len(TERRAIN_KINDS) else k,
                        int(per["success"][i]), int(per["fell"][i]), int(per["episode_length"][i]),
                        *(f"{float(per[c][i]):.6g}" for c in numeric),
                        *([metrics.cause_names(int(per["cause"][i]))] if "cause" in per else [])])


def run(cfg: Any) -> dict[str, Any]:
    """Evaluate ``cfg.eval.checkpoint`` on ``cfg.env`` and return the summary (the recipe prints it as JSON)."""
    from torchloco.envs import make_env, physics_overflow
    from torchloco.envs.config import commands_of
    from torchloco.envs.make import resolve_device

    t0 = time.time()
    ev = eval_config(cfg_get(cfg, "eval"))
    if not ev.checkpoint:
        raise ValueError("eval.checkpoint is not set: pass eval.checkpoint=PATH (a PPO checkpoint or an exported policy.pt)")
    seed = int(cfg_get(cfg, "seed", 0) or 0)
    torch.manual_seed(seed)
    device = resolve_device(str(cfg_get(cfg, "device", "auto") or "auto"))
    policy = load_policy(ev.checkpoint, device, cfg_get(cfg, "model"))
    env_node = with_policy_actuation(to_container(cfg_get(cfg, "env")), policy)
    if policy.history_length:  # a policy behind g_0 reads the proprio history: the env must produce it
        env_node["proprio_history"] = policy.history_length
    if policy.camera:  # a vision system: the camera renders what its g_i was trained on
        from torchloco.eval.system import with_policy_camera

        env_node = with_policy_camera(env_node, policy)
    num_envs = min(ev.episodes, ev.num_envs or 128)
    env_cfg = eval_env_config(env_node, ev, num_envs)
    diff = command_differences(policy, env_cfg, fixed_command=ev.command is not None)
    if diff:  # e.g. trained with another heading-hold limit on stairs: a different task, not an error
        print("evaluate: note: the policy was trained with other commands: "
              + ", ".join(f"env.commands.{k}={tr} (here: {now})" for k, (tr, now) in diff.items())
              + "; pass +env.commands.FIELD=VALUE to evaluate it as trained", file=sys.stderr)
    env = make_env(env_cfg, device=device, num_workers=ev.num_workers, seed=seed)
    try:
        check_inputs(env, policy.inputs)
        dt = env_cfg.physics_dt * env_cfg.substeps
        t_sim = time.time()
        per, steps = evaluate(env, policy.module, ev.episodes, env_cfg.episode_length, dt, ev.success_fraction, ev.deterministic)
        sim_s = time.time() - t_sim
        overflow = physics_overflow(env)
    finally:
        env.close()
    summary: dict[str, Any] = {
        "stage": "eval",
        "checkpoint": str(ev.checkpoint),
        "policy": policy.kind,
        "trained_stage": policy.stage,
        "trained_frames": policy.frames,
        "privileged_inputs": policy.privileged_inputs,
        "inputs": [_key_text(k) for k, _ in policy.inputs],
        **({"camera": policy.camera} if policy.camera else {}),
        **({"averaged_from": policy.averaged_from} if policy.averaged_from else {}),
        "episodes": int(len(per["success"])),
        **_summary(per),
        **({"success_rate_climbing": float(climbing_success(per).mean())}
           if "height_change" in per and bool(_up_hill(per).any()) else {}),
        **({"fall_causes": metrics.cause_shares(per["cause"])} if "cause" in per else {}),
        "by_kind": _by_kind(per),
        "terrain": {"name": ev.terrain_name or _terrain_choice(), "mix": env_cfg.terrain.mix,
                    "step_height": list(env_cfg.terrain.step_height)},
        "settings": {"num_envs": num_envs, "episode_length": env_cfg.episode_length, "success_fraction": ev.success_fraction,
                     "deterministic": ev.deterministic, "command": ev.command, "curriculum": False,
                     "randomization": env_cfg.randomization.enabled, "seed": seed, "device": str(device),
                     "control_dt": dt, "actuation": env_cfg.actuation(), "commands": commands_of(env_cfg),
                     **({"trained_commands_differ": {k: list(v) for k, v in diff.items()}} if diff else {})},
        "steps": steps,
        "steps_per_s": steps * num_envs / max(sim_s, 1e-9),
        "physics_overflow": overflow,
    }
    if ev.episodes_csv:
        _write_csv(ev.episodes_csv, per)
        summary["episodes_csv"] = ev.episodes_csv
    if ev.video or ev.strip:
        summary.update(_record(env_node, ev, policy, device, seed))
    summary["seconds"] = time.time() - t0
    if ev.output:
        out = Path(ev.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(summary, indent=2, default=str))
    return summary


def _record(env_node: Any, ev: EvalConfig, policy: LoadedPolicy, device: str, seed: int) -> dict[str, Any]:
    from torchloco.envs.locomotion import LocomotionEnv
    from torchloco.eval.render import write_strip, write_video

    kind = ev.record_kind or (ev.kinds[0] if ev.kinds else None)
    camera = env_node["camera"] if policy.camera else ev.camera  # a vision system needs its own camera size
    rec_cfg = eval_env_config(env_node, ev, 1, camera=camera, record_kind=kind)
    rec_cfg = dataclasses.replace(rec_cfg, device=device, seed=ev.record_seed if ev.record_seed is not None else seed)
    env = LocomotionEnv(rec_cfg)
    try:
        check_inputs(env, policy.inputs)
        trace = record_episode(env, policy.module, ev.record_steps or rec_cfg.episode_length, ev.deterministic)
        recorded_kind = env.terrain_kinds()[0]
    finally:
        env.close()
    out: dict[str, Any] = {"recording": {"terrain_kind": recorded_kind, "steps": trace.steps, "fell": trace.fell,
                                         "frames": len(trace.frames)}}
    if ev.video:
        out["video"] = str(write_video(trace, ev.video, fps=rec_cfg.camera_rate))
    if ev.strip:
        out["strip"] = str(write_strip(trace, ev.strip))
    return out
