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

import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchloco import keys
from torchloco.configutil import cfg_get, resolve_device, resolve_workers, to_container
from torchloco.trainers import interrupt
from torchloco.trainers.collect_config import collect_config
from torchloco.trainers.episode_recorder import PRIV_KEYS, STEP_KEYS, EpisodeRecorder, key_name

STAGE = "collect"
MAX_PENDING_WRITES = 64
"""Finished episodes queued for the writer threads before the collection waits for them."""
WRITER_THREADS = 4
"""Logs written at once. About half of a write waits on fsync (every file of a chunk before its commit), and
those waits overlap across threads: 26 -> 23 ms an episode with four; the rest holds the GIL. It matters at a
collection's end, when every robot's episode is written at once."""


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
    wall time and the rate. Logs are written by background threads while the robots walk on.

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
    pool = ThreadPoolExecutor(max_workers=WRITER_THREADS, thread_name_prefix="collect-writer")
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
                interrupt.check()
                td = policy(td)
                flat = td.reshape(-1)
                missing = [key_name(k) for k in (keys.LATENT_Z, keys.LATENT_GAMMA_NOW) if flat.get(k, None) is None]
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
    priv = [key_name(k) for k, _ in loaded.inputs if isinstance(k, tuple) and k[0] == keys.PRIV]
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
        "privileged_columns": ([key_name(k) for k in PRIV_KEYS] if c.log_privileged else []),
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
