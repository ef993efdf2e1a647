"""The collect stage: a deployed system walks robots in the simulator and writes rollout logs.

    python recipes/train.py +stage=collect collect.policy=runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt \\
        terrain@env.terrain=stairs collect.seconds=120
    python recipes/train.py +stage=collect collect.policy=system.json    # lookahead + g_0 + g_i (eval/system.py)

The policy (``collect.policy``: an adaptation checkpoint or its export, a vision system file, or
``pretrained:NAME``) runs as TensorDict modules (an export is rebuilt: :func:`torchloco.eval.system.tensordict_policy`),
so that ``g_0``'s estimates are in the TensorDict. ``env.num_envs`` robots walk on ``env.terrain`` (curriculum
off; ``collect.kinds`` / ``collect.stair_height`` / ``collect.command`` restrict it as ``eval`` does) with the
egocentric camera (``env.camera``, ``env.camera_rate``) for ``collect.seconds`` of simulated time each.

Each robot-episode becomes one native run (:class:`~torchloco.data.RolloutWriter`) under ``collect.out_dir``,
named ``<collect.name_prefix>ep<episode id>``:

* step rows at the control rate, the observation each action was taken on: ``sensors.run_time`` (from the
  episode's start), ``sensors.episode_id``, ``camera.counter``, ``sensors.roll_pitch`` (IMU), ``command``,
  ``latent.z`` / ``latent.gamma_t`` **as g_0 wrote them** (the proprioceptive estimate the CMS labels come
  from), ``sensors.odometry``, ``sensors.base_lin_vel``, ``proprio``, and ``latent.gamma_ahead`` when a
  vision module wrote it;
* frames at the camera rate (``camera.gray``, counted from 0 in each episode), timed at the step they arrived.

With ``collect.log_privileged`` the simulator's privileged terrain (``h_t``, ``h_{t+dt}``, terrain height,
trunk position) is logged beside, under ``keys.PRIV_LOG`` only: nothing that labels reads that group. A
policy that reads privileged inputs is refused unless ``collect.allow_privileged`` (for analysis: its
latents are then ``mu`` / ``delta``'s, and the logs' ``meta["latent_source"]`` says so). Episodes still
running when the time is up are written too (``meta["ended"] = "collection_stopped"``) unless
``collect.keep_partial=false``. ``collect.authors=true`` also writes each run in the authors' format under
``<out_dir>/authors/``. The summary reports the collection rate: simulated robot-seconds per wall-second.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchloco import keys
from torchloco.configutil import cfg_get, dataclass_from, resolve_device, resolve_workers, to_container

STAGE = "collect"
MAX_PENDING_WRITES = 64
"""Finished episodes queued for the writer thread before the collection waits for it."""


@dataclass
class CollectConfig:
    """The ``collect:`` node of ``conf/stage/collect.yaml``."""

    policy: str | None = None
    """The deployed system: adaptation checkpoint or export (policy + g_0), vision system file, or ``pretrained:NAME``."""
    out_dir: str = "logs"
    """Where the runs go (one folder per robot-episode)."""
    seconds: float = 60.0
    """[s] Simulated time per robot."""
    max_episodes: int | None = None
    """Stop once this many episodes have ended (None: run for ``seconds``)."""
    name_prefix: str | None = None
    """Prefix of the run names (run names key the CMS buffer: keep them unique across collections);
    None: ``sim_<date-time>_s<seed>_``."""
    keep_partial: bool = True
    """Also write the episodes still running when the collection stops."""
    log_privileged: bool = True
    """Log the privileged terrain beside (``keys.PRIV_LOG``, analysis only)."""
    allow_privileged: bool = False
    """Run a policy that reads privileged inputs (analysis only: its latents are then privileged)."""
    authors: bool = False
    """Also write each run in the authors' format (``<out_dir>/authors/<name>``)."""
    deterministic: bool = True
    """Act with the mean action (True) or sample (False)."""
    num_workers: int | str = "auto"
    """Env worker processes (``env.num_envs`` must split over them); ``auto``: one per core on the CPU (the
    camera and the physics of each worker then run on their own core), one on a GPU."""
    kinds: list[str] | None = None
    """Restrict ``env.terrain.mix`` to these kinds (as ``eval.kinds``)."""
    stair_height: list[float] | None = None
    """Riser range ``[low, high]`` [m] (as ``eval.stair_height``)."""
    command: list[float] | None = None
    """Fixed ``[vx [m/s], wz [rad/s]]`` (as ``eval.command``)."""
    chunk_steps: int = 2000
    """Step rows per committed chunk of a run."""

    def __post_init__(self) -> None:
        if not (isinstance(self.seconds, (int, float)) and self.seconds > 0):
            raise ValueError(f"collect.seconds = {self.seconds!r}; expected > 0 [s of simulated time per robot]")
        if self.max_episodes is not None and (not isinstance(self.max_episodes, int) or self.max_episodes < 1):
            raise ValueError(f"collect.max_episodes = {self.max_episodes!r}; expected an integer >= 1 or null")
        if self.num_workers != "auto" and (not isinstance(self.num_workers, int) or self.num_workers < 1):
            raise ValueError(f"collect.num_workers = {self.num_workers!r}; expected an integer >= 1 or 'auto'")


def collect_config(node: Any) -> CollectConfig:
    """A :class:`CollectConfig` from a mapping / OmegaConf node; unknown keys raise, naming them."""
    return dataclass_from(CollectConfig, node, "collect config")


# ----------------------------------------------------------------------------------------------
# what a step row and a frame hold
# ----------------------------------------------------------------------------------------------
STEP_KEYS = (
    keys.ROLL_PITCH,
    keys.COMMAND,
    keys.LATENT_Z,
    keys.LATENT_GAMMA_NOW,
    keys.ODOMETRY,
    keys.BASE_LIN_VEL,
    keys.PROPRIO,
)
"""Columns copied from the TensorDict the policy acted on (float32)."""
PRIV_KEYS = {
    keys.PRIV_LOG_TERRAIN_NOW: keys.TERRAIN_NOW,
    keys.PRIV_LOG_TERRAIN_AHEAD: keys.TERRAIN_AHEAD,
    keys.PRIV_LOG_TERRAIN_HEIGHT: keys.TERRAIN_HEIGHT,
    keys.PRIV_LOG_BASE_POS: keys.BASE_POS,
}
"""Analysis column -> the env key it copies (``collect.log_privileged``)."""


def _name(key: Any) -> str:
    return key if isinstance(key, str) else "/".join(key)


class EpisodeRecorder:
    """Per-robot buffers of the current episode's step rows and frames; a finished episode comes out as a
    :class:`~torchloco.data.RolloutLog`.

    Buffers are ``[M, episode_length, ...]`` (frames ``[M, F, H, W]``) written one step for all robots at
    once, so recording costs a few tensor writes per step whatever ``M`` is.
    """

    def __init__(self, m: int, max_steps: int, dt: float, camera_rate: float, step_keys: dict[Any, Any]) -> None:
        self.m, self.max_steps, self.dt = m, int(max_steps), float(dt)
        self.max_frames = int(math.ceil(max_steps * dt * camera_rate)) + 2
        self.step_keys = step_keys  # log column -> key in the TensorDict
        self.rows = torch.arange(m)
        self.t = torch.zeros(m, dtype=torch.long)  # steps recorded in the current episode
        self.f = torch.zeros(m, dtype=torch.long)  # frames recorded in the current episode
        self.cols: dict[Any, torch.Tensor] | None = None
        self.frames: torch.Tensor | None = None

    def _allocate(self, td: TensorDict, gray: torch.Tensor) -> None:
        m, t = self.m, self.max_steps
        self.cols = {
            k: torch.zeros(m, t, *td.get(src).shape[1:], dtype=torch.float32) for k, src in self.step_keys.items()
        }
        self.cols[keys.EPISODE_ID] = torch.zeros(m, t, dtype=torch.int64)
        self.cols[keys.CAMERA_COUNTER] = torch.zeros(m, t, dtype=torch.int64)
        self.frames = torch.zeros(m, self.max_frames, *gray.shape[1:], dtype=torch.uint8)
        self.frame_step = torch.zeros(m, self.max_frames, dtype=torch.long)
        self.kind = torch.zeros(m, dtype=torch.long)

    def record(self, td: TensorDict) -> None:
        """One control step of every robot: ``td`` (``[M]``, on the CPU) is the observation the policy acted on."""
        gray = td.get(keys.CAMERA_GRAY)
        if self.cols is None:
            self._allocate(td, gray)
        rows, t = self.rows, self.t
        if bool((t >= self.max_steps).any()):
            raise RuntimeError(
                f"an episode ran past {self.max_steps} steps without a done: the env must truncate at "
                "env.episode_length"
            )
        for k, src in self.step_keys.items():
            self.cols[k][rows, t] = td.get(src).float()
        self.cols[keys.EPISODE_ID][rows, t] = td.get(keys.EPISODE_ID).reshape(self.m)
        new = td.get(keys.CAMERA_IS_NEW).reshape(self.m) & (self.f < self.max_frames)
        if bool(new.any()):
            ids = new.nonzero().flatten()
            self.frames[ids, self.f[ids]] = gray[ids]
            self.frame_step[ids, self.f[ids]] = t[ids]
            self.f[ids] += 1
        self.cols[keys.CAMERA_COUNTER][rows, t] = self.f - 1  # -1 before the episode's first frame
        kind = td.get((keys.LOG, "terrain_kind"), None)
        if kind is not None:
            self.kind.copy_(kind.reshape(self.m))
        self.t += 1

    def take(self, r: int):
        """Robot ``r``'s episode so far as ``(steps, frames)`` TensorDicts (None if it has no frame); restarts it."""
        n, nf = int(self.t[r]), int(self.f[r])
        self.t[r] = 0
        self.f[r] = 0
        if n == 0 or nf == 0 or self.cols is None:
            return None
        run_time = torch.arange(n, dtype=torch.float64) * self.dt  # [s] from the episode's start, exact
        steps = TensorDict({k: v[r, :n].clone() for k, v in self.cols.items()}, batch_size=[n])
        steps.set(keys.RUN_TIME, run_time)
        frames = TensorDict(
            {
                keys.RUN_TIME: run_time[self.frame_step[r, :nf]],
                keys.CAMERA_COUNTER: torch.arange(nf, dtype=torch.int64),
                keys.CAMERA_GRAY: self.frames[r, :nf].clone(),
            },
            batch_size=[nf],
        )
        return steps, frames


def _write(log, out_dir: Path, authors: bool, chunk_steps: int) -> Path:
    from torchloco.data import write_authors, write_native
    from torchloco.data.authors import LOG_EXTRA

    path = write_native(log, out_dir / log.name, chunk_steps=chunk_steps)
    if authors:
        proprio = log.steps.get(keys.PROPRIO, None)
        if proprio is not None:  # the released logger's joint velocities and last actions
            log.steps.set((*LOG_EXTRA, "joint_vel"), proprio[:, 14:26])
            log.steps.set((*LOG_EXTRA, "last_action"), proprio[:, 26:38])
        write_authors(log, out_dir / "authors" / log.name)
    return path


def collect(
    env: Any,
    policy: torch.nn.Module,
    out_dir: str | Path,
    *,
    steps: int,
    dt: float,
    camera_rate: float,
    episode_length: int,
    meta: dict[str, Any],
    name_prefix: str,
    max_episodes: int | None = None,
    keep_partial: bool = True,
    log_privileged: bool = True,
    log_gamma_ahead: bool = False,
    privileged_gamma_ahead: bool = False,
    authors: bool = False,
    deterministic: bool = True,
    chunk_steps: int = 2000,
) -> dict[str, Any]:
    """Run ``policy`` on ``env`` (camera on) for ``steps`` control steps and write one log per robot-episode.

    Returns counts (runs written, episodes ended, frames, skipped episodes), the simulated robot-seconds, the
    wall time and the rate. Logs are written by a background thread while the robots walk on.

    Raises:
        ValueError: the env has no camera, the policy writes no ``g_0`` latents, or nothing was written.
    """
    from torchloco.data import RolloutLog
    from torchloco.sim.config import TERRAIN_KINDS

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    present = set(env.observation_spec.keys(include_nested=True, leaves_only=True))
    if keys.CAMERA_GRAY not in present:
        raise ValueError(
            "the env has no camera: set env.camera={width: 48, height: 36} (the frames are what CMS learns from)"
        )
    step_keys = {k: k for k in STEP_KEYS}
    if log_gamma_ahead:
        step_keys[keys.LATENT_GAMMA_AHEAD] = keys.LATENT_GAMMA_AHEAD
    if log_privileged:
        step_keys.update({k: v for k, v in PRIV_KEYS.items() if v in present})
        if privileged_gamma_ahead:
            step_keys[keys.PRIV_LOG_GAMMA_AHEAD] = keys.LATENT_GAMMA_AHEAD
    m = int(env.batch_size.numel())
    rec = EpisodeRecorder(m, episode_length, dt, camera_rate, step_keys)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="collect-writer")
    pending: list[Future] = []
    counts = {"runs": 0, "episodes_ended": 0, "frames": 0, "steps_logged": 0, "skipped_no_frame": 0, "partial": 0}
    names: list[str] = []

    def finish(r: int, ended: str) -> None:
        if int(rec.t[r]) == 0:  # ended on the step before: nothing of a new episode yet
            return
        taken = rec.take(r)
        if taken is None:
            counts["skipped_no_frame"] += 1
            return
        st, fr = taken
        eid = int(st.get(keys.EPISODE_ID)[0])
        kind = int(rec.kind[r])
        name = f"{name_prefix}ep{eid:06d}"
        log_meta = {
            **meta,
            "episode_id": eid,
            "robot": r,
            "ended": ended,
            "complete": ended != "collection_stopped",
            "terrain_kind": TERRAIN_KINDS[kind] if 0 <= kind < len(TERRAIN_KINDS) else kind,
            "steps": int(st.batch_size[0]),
            "frames": int(fr.batch_size[0]),
        }
        log = RolloutLog(steps=st, frames=fr, name=name, frame_kind="gray", meta=log_meta)
        pending.append(pool.submit(_write, log, out_dir, authors, chunk_steps))
        for f in [f for f in pending if f.done()]:
            f.result()  # a write error surfaces at once
            pending.remove(f)
        while len(pending) > MAX_PENDING_WRITES:  # the disk sets the pace, not the memory
            pending.pop(0).result()
        names.append(name)
        counts["runs"] += 1
        counts["frames"] += int(fr.batch_size[0])
        counts["steps_logged"] += int(st.batch_size[0])
        counts["partial"] += int(ended == "collection_stopped")

    exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    t0 = time.perf_counter()
    done_steps = 0
    try:
        with torch.no_grad(), set_exploration_type(exploration):
            td = env.reset()
            for _ in range(int(steps)):
                td = policy(td)
                flat = td.reshape(-1)
                missing = [_name(k) for k in (keys.LATENT_Z, keys.LATENT_GAMMA_NOW) if flat.get(k, None) is None]
                if missing:
                    raise ValueError(
                        f"the policy wrote no {missing}: collect logs g_0's estimates, so it needs a policy "
                        "behind g_0 (an adaptation checkpoint or its export)"
                    )
                rec.record(flat.cpu())
                td, nxt = env.step_and_maybe_reset(td)
                done_steps += 1
                done = td.get((keys.NEXT, keys.DONE)).reshape(-1).cpu()
                if bool(done.any()):
                    terminated = td.get((keys.NEXT, keys.TERMINATED)).reshape(-1).cpu()
                    for r in done.nonzero().flatten().tolist():
                        finish(r, "terminated" if bool(terminated[r]) else "truncated")
                    counts["episodes_ended"] += int(done.sum())
                td = nxt
                if max_episodes is not None and counts["episodes_ended"] >= max_episodes:
                    break
        loop_s = time.perf_counter() - t0
        for r in range(m):
            if keep_partial:
                finish(r, "collection_stopped")
            else:
                rec.take(r)
        for f in pending:
            f.result()  # a write error surfaces here
    finally:
        pool.shutdown(wait=True)
    wall = time.perf_counter() - t0
    if counts["runs"] == 0:
        what = "episode ended" if not keep_partial else "episode"
        raise ValueError(
            f"the collection wrote no log: no {what} with a camera frame in {done_steps} control steps of "
            f"{m} robots ({done_steps * dt:.3g} s each; {counts['episodes_ended']} episodes ended, "
            f"{counts['skipped_no_frame']} without a frame): raise collect.seconds (or collect.max_episodes)"
            + ("" if keep_partial else ", or set collect.keep_partial=true")
        )
    robot_s = done_steps * m * dt
    return {
        **counts,
        "run_names": names,
        "control_steps": done_steps,
        "robots": m,
        "robot_seconds": robot_s,
        "wall_s": wall,
        "loop_s": loop_s,
        "drain_s": wall - loop_s,
        "rate": robot_s / max(wall, 1e-9),
    }


# ----------------------------------------------------------------------------------------------
# the stage
# ----------------------------------------------------------------------------------------------
def load_deployed(source: str, device: Any = "cpu", allow_privileged: bool = False):
    """The deployed system of ``source`` as TensorDict modules, and where its latents come from.

    Raises:
        ValueError: it reads privileged inputs and ``allow_privileged`` is off.
    """
    from torchloco.eval.system import adaptation_module, tensordict_policy

    loaded = tensordict_policy(source, device)
    priv = [_name(k) for k, _ in loaded.inputs if isinstance(k, tuple) and k[0] == keys.PRIV]
    if priv and not allow_privileged:
        raise ValueError(
            f"policy {source!r} reads privileged inputs {priv}: a deployed system reads none (its latents "
            "come from g_0, its gamma_ahead from g_i); give an adaptation checkpoint / export or a vision "
            "system, or set collect.allow_privileged=true for an analysis run (its logs' latents are then "
            "privileged)"
        )
    latent_source = "g_0" if adaptation_module(loaded.module) is not None else "privileged (mu, delta)"
    return loaded, latent_source, priv


def run(cfg: Any) -> dict[str, Any]:
    """``+stage=collect``: write the logs and return the summary (the recipe prints it as JSON)."""
    from torchloco.envs import make_env
    from torchloco.eval.config import EvalConfig, eval_env_config, with_policy_actuation
    from torchloco.eval.system import vision_producer, with_policy_camera

    t_start = time.time()
    c = collect_config(cfg_get(cfg, STAGE))
    if not c.policy:
        raise ValueError(
            "collect.policy is not set: pass collect.policy=PATH (an adaptation checkpoint or export, a "
            "vision system file, or pretrained:NAME)"
        )
    seed = int(cfg_get(cfg, "seed", 0) or 0)
    torch.manual_seed(seed)
    device = str(resolve_device(cfg_get(cfg, "device", "auto") or "auto"))
    if device == "cpu":
        torch.set_num_threads(1)  # the simulator and its camera run on one core each; torch's pool would contend
    loaded, latent_source, priv = load_deployed(str(c.policy), device, c.allow_privileged)
    env_node = with_policy_actuation(to_container(cfg_get(cfg, "env")), loaded)
    if loaded.history_length:
        env_node["proprio_history"] = loaded.history_length
    env_node = with_policy_camera(env_node, loaded)
    if not env_node.get("camera"):
        raise ValueError(
            "env.camera is null: collect needs the egocentric camera, e.g. env.camera={width: 48, height: 36}"
        )
    restrict = EvalConfig(kinds=c.kinds, stair_height=c.stair_height, command=c.command)
    env_cfg = eval_env_config(env_node, restrict, int(env_node.get("num_envs", 64)))
    dt = env_cfg.physics_dt * env_cfg.substeps
    steps = max(1, int(round(c.seconds / dt)))
    producer = vision_producer(loaded.module)
    prefix = c.name_prefix if c.name_prefix is not None else f"sim_{time.strftime('%y%m%d-%H%M%S')}_s{seed}_"
    cam = env_cfg.camera
    meta = {
        "source": "simulation",
        "stage": STAGE,
        "policy": str(c.policy),
        "policy_kind": loaded.kind,
        "policy_stage": loaded.stage,
        "latent_source": latent_source,
        "privileged_inputs": priv,
        "vision": loaded.camera.get("vision") if loaded.camera else None,
        "control_hz": 1.0 / dt,
        "camera_rate": float(env_cfg.camera_rate),
        "camera": {"width": cam.width, "height": cam.height, "fov_y": cam.fov_y, "pitch": cam.pitch, "yaw": cam.yaw},
        "terrain": {"mix": env_cfg.terrain.mix, "step_height": list(env_cfg.terrain.step_height)},
        "privileged_columns": ([_name(k) for k in PRIV_KEYS] if c.log_privileged else []),
        "seed": seed,
    }
    if priv:
        print(
            f"collect: note: analysis run with a privileged policy ({priv}); the logs' latents are {latent_source}",
            file=sys.stderr,
        )
    workers = resolve_workers(c.num_workers, device, "collect.num_workers")
    env = make_env(env_cfg, device=device, num_workers=workers, seed=seed)
    try:
        from torchloco.eval.policy import check_inputs

        check_inputs(env, loaded.inputs)
        result = collect(
            env,
            loaded.module,
            c.out_dir,
            steps=steps,
            dt=dt,
            camera_rate=float(env_cfg.camera_rate),
            episode_length=env_cfg.episode_length,
            meta=meta,
            name_prefix=prefix,
            max_episodes=c.max_episodes,
            keep_partial=c.keep_partial,
            log_privileged=c.log_privileged,
            log_gamma_ahead=producer is not None,
            privileged_gamma_ahead=producer is None and keys.LATENT_GAMMA_AHEAD in _head_keys(loaded.module),
            authors=c.authors,
            deterministic=c.deterministic,
            chunk_steps=c.chunk_steps,
        )
    finally:
        env.close()
    names = result.pop("run_names")
    return {
        "stage": STAGE,
        "out_dir": str(c.out_dir),
        "policy": str(c.policy),
        "policy_kind": loaded.kind,
        "latent_source": latent_source,
        "privileged_inputs": priv,
        "vision": meta["vision"],
        "camera": {**meta["camera"], "rate": meta["camera_rate"]},
        "num_envs": result["robots"],
        "num_workers": workers,
        "device": str(device),
        "control_dt": dt,
        **result,
        "first_runs": names[:3],
        "seconds": time.time() - t_start,
    }


def _head_keys(policy: torch.nn.Module) -> list:
    from torchloco.modules import find_actor_head

    return list(find_actor_head(policy).in_keys)
