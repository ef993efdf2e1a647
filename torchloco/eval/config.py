"""What an evaluation runs: the ``eval:`` node (:class:`EvalConfig`) and the env it evaluates on, with
the action settings and commands a policy was trained under."""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from typing import Any

from torchloco.checkpoint import canonical_actuation, warn_unrecorded_actuation
from torchloco.configutil import dataclass_from
from torchloco.eval.policy import LoadedPolicy
from torchloco.sim.config import TERRAIN_KINDS


RELEASED_EVAL_TERMINATIONS = {
    "max_pitch_flat": 0.8,
    "max_pitch_stairs": 0.8,
    "min_height_flat": 0.10,
    "min_height_stairs": 0.10,
    "max_yaw_stairs": math.inf,
}
"""``env.terminations`` of the released code's evaluation (its ``eval: true`` flag): the stairs limits on every
terrain (|pitch| <= 0.8 rad, trunk >= 0.10 m above the terrain) and no yaw rule; roll and body contact as trained.
Under the training rules a blind stairs policy succeeds in 3-5% of the episodes on fractal ground, under these
in 40-65%: the 0.2 rad pitch limit ends most of them (docs/environment.md#episodes-termination-and-truncation)."""

TERMINATION_PROTOCOLS = ("training", "released")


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
    terminations: str = "training"
    """What ends an episode as a fall: ``training``, the env's rules as the policy was trained (``env.terminations``:
    off stairs |pitch| > 0.2 rad or a trunk under 0.24 m); ``released``, the released code's evaluation rules
    (``RELEASED_EVAL_TERMINATIONS``), which the paper's figures were measured with."""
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
                raise ValueError(
                    f"eval.stair_height = {self.stair_height}; expected [low, high] with 0 < low <= high <= 0.5 [m]"
                )
            self.stair_height = sh
        if self.command is not None:
            c = [float(v) for v in self.command]
            if len(c) != 2 or not all(math.isfinite(v) for v in c):
                raise ValueError(f"eval.command = {self.command}; expected [vx [m/s], wz [rad/s]]")
            self.command = c
        if self.terminations not in TERMINATION_PROTOCOLS:
            raise ValueError(
                f"eval.terminations = {self.terminations!r}; expected one of {list(TERMINATION_PROTOCOLS)}"
            )
        if not 0 < float(self.success_fraction) <= 1:
            raise ValueError(f"eval.success_fraction = {self.success_fraction}; expected in (0, 1]")
        if self.record_steps is not None and (not isinstance(self.record_steps, int) or self.record_steps < 1):
            raise ValueError(f"eval.record_steps = {self.record_steps!r}; expected an integer >= 1 or null")
        if self.record_kind is not None and self.record_kind not in TERRAIN_KINDS:
            raise ValueError(f"eval.record_kind = {self.record_kind!r}; expected one of {TERRAIN_KINDS}")


def eval_config(cfg: Any) -> EvalConfig:
    """An :class:`EvalConfig` from a mapping / OmegaConf node; unknown keys raise, naming them."""
    return dataclass_from(EvalConfig, cfg, "eval config")


def with_policy_actuation(env_node: dict | None, policy: LoadedPolicy) -> dict:
    """``env_node`` with the action settings the policy was trained under (a note on stderr when they
    replace the config's); policies that record none are warned about and run under the config's."""
    from torchloco.envs.config import actuation_of

    node = dict(env_node or {})
    current = actuation_of(node)
    if policy.actuation is None:
        warn_unrecorded_actuation("the policy", current)
        return node
    changed = {k: v for k, v in canonical_actuation(policy.actuation).items() if k in current and current[k] != v}
    if changed:
        print(
            "evaluate: using the policy's "
            + ", ".join(f"env.{k}={v} (config: {current[k]})" for k, v in changed.items()),
            file=sys.stderr,
        )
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
    return {
        k: (v, now[k]) for k, v in policy.commands.items() if k in now and k not in skip and norm(v) != norm(now[k])
    }


def eval_env_config(
    env_cfg: Any, ev: EvalConfig, num_envs: int, camera: dict | None = None, record_kind: str | None = None
):
    """The :class:`~torchloco.envs.EnvConfig` to evaluate on: ``env_cfg`` with the curriculum off,
    ``num_envs`` robots and the ``eval`` restrictions (kinds, riser range, fixed command, termination rules)."""
    from torchloco.envs import EnvConfig

    base = EnvConfig.from_mapping(env_cfg if env_cfg is not None else {})
    c = dataclasses.replace(
        base, num_envs=int(num_envs), curriculum=dataclasses.replace(base.curriculum, enabled=False)
    )
    terrain = c.terrain
    if ev.kinds is not None:
        terrain = dataclasses.replace(terrain, mix={k: 1.0 for k in ev.kinds})
    if record_kind is not None:
        terrain = dataclasses.replace(terrain, mix={record_kind: 1.0})
    if ev.stair_height is not None:
        terrain = dataclasses.replace(terrain, step_height=tuple(ev.stair_height))
    c = dataclasses.replace(c, terrain=terrain)
    if ev.terminations == "released":
        c = dataclasses.replace(c, terminations=dataclasses.replace(c.terminations, **RELEASED_EVAL_TERMINATIONS))
    if ev.command is not None:
        vx, wz = ev.command
        c = dataclasses.replace(
            c,
            commands=dataclasses.replace(
                c.commands, slow_prob=0.0, vx=(vx, vx), wz=(wz, wz), stairs_vx=(vx, vx), stairs_wz=(wz, wz)
            ),
        )
    if camera is not None:
        from torchloco.sim.config import CameraConfig

        c = dataclasses.replace(c, camera=dataclass_from(CameraConfig, camera, sequences=tuple))
    return c


def eval_stage_config(
    checkpoint: Any, env: dict, *, seed: int, device: Any, model: Any, episodes: int, num_envs: int | None, **eval_node
) -> dict:
    """The whole config of one evaluation (:func:`torchloco.eval.run.run`): ``checkpoint`` on the env node
    ``env``, with more ``eval`` fields (``terrain_name``, ``kinds``, ``stair_height``, ``command``, ...)."""
    node = {"checkpoint": checkpoint, "episodes": episodes, "num_envs": num_envs, **eval_node}
    return {"stage": "eval", "seed": seed, "device": device, "model": model, "env": env, "eval": node}
