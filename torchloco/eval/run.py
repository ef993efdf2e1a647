"""Evaluate a trained policy: ``run(cfg) -> dict`` (stage ``eval``) and the pieces it is made of.

    python recipes/train.py +stage=eval eval.checkpoint=runs/blind/<date>/checkpoints/ckpt_<frames>.pt
    python recipes/evaluate.py --checkpoint PATH --terrain stairs --stair-height 0.10 0.17 --episodes 100

The policy comes from a PPO checkpoint (``torchloco.checkpoint``: the networks are rebuilt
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

import dataclasses
import sys
import time
from typing import Any

import torch

from torchloco.configutil import cfg_get, resolve_device, to_container
from torchloco.eval import metrics
from torchloco.eval.config import EvalConfig, command_differences, eval_config, eval_env_config, with_policy_actuation
from torchloco.eval.policy import LoadedPolicy, check_inputs, key_text
from torchloco.eval.report import by_kind, climbing_success, mean_metrics, up_hill, write_csv, write_summary
from torchloco.eval.rollout import evaluate, record_episode
from torchloco.eval.system import load_policy


def _terrain_choice() -> str | None:
    """The terrain preset chosen on the Hydra command line, if this runs under Hydra."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return HydraConfig.get().runtime.choices.get("terrain@env.terrain")


def run(cfg: Any) -> dict[str, Any]:
    """Evaluate ``cfg.eval.checkpoint`` on ``cfg.env`` and return the summary (the recipe prints it as JSON)."""
    from torchloco.envs import make_env, physics_overflow
    from torchloco.envs.config import commands_of

    t0 = time.time()
    ev = eval_config(cfg_get(cfg, "eval"))
    if not ev.checkpoint:
        raise ValueError(
            "eval.checkpoint is not set: pass eval.checkpoint=PATH (a PPO checkpoint or an exported policy.pt)"
        )
    seed = int(cfg_get(cfg, "seed", 0) or 0)
    torch.manual_seed(seed)
    device = str(resolve_device(cfg_get(cfg, "device", "auto") or "auto"))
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
        print(
            "evaluate: note: the policy was trained with other commands: "
            + ", ".join(f"env.commands.{k}={tr} (here: {now})" for k, (tr, now) in diff.items())
            + "; pass +env.commands.FIELD=VALUE to evaluate it as trained",
            file=sys.stderr,
        )
    env = make_env(env_cfg, device=device, num_workers=ev.num_workers, seed=seed)
    try:
        check_inputs(env, policy.inputs)
        dt = env_cfg.physics_dt * env_cfg.substeps
        t_sim = time.time()
        per, steps = evaluate(
            env, policy.module, ev.episodes, env_cfg.episode_length, dt, ev.success_fraction, ev.deterministic
        )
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
        "inputs": [key_text(k) for k, _ in policy.inputs],
        **({"camera": policy.camera} if policy.camera else {}),
        **({"averaged_from": policy.averaged_from} if policy.averaged_from else {}),
        "episodes": int(len(per["success"])),
        **mean_metrics(per),
        **(
            {"success_rate_climbing": float(climbing_success(per).mean())}
            if "height_change" in per and bool(up_hill(per).any())
            else {}
        ),
        **({"fall_causes": metrics.cause_shares(per["cause"])} if "cause" in per else {}),
        "by_kind": by_kind(per),
        "terrain": {
            "name": ev.terrain_name or _terrain_choice(),
            "mix": env_cfg.terrain.mix,
            "step_height": list(env_cfg.terrain.step_height),
        },
        "settings": {
            "num_envs": num_envs,
            "episode_length": env_cfg.episode_length,
            "success_fraction": ev.success_fraction,
            "deterministic": ev.deterministic,
            "terminations": ev.terminations,
            "command": ev.command,
            "curriculum": False,
            "randomization": env_cfg.randomization.enabled,
            "seed": seed,
            "device": str(device),
            "control_dt": dt,
            "actuation": env_cfg.actuation(),
            "commands": commands_of(env_cfg),
            **({"trained_commands_differ": {k: list(v) for k, v in diff.items()}} if diff else {}),
        },
        "steps": steps,
        "steps_per_s": steps * num_envs / max(sim_s, 1e-9),
        "physics_overflow": overflow,
    }
    if ev.episodes_csv:
        write_csv(ev.episodes_csv, per)
        summary["episodes_csv"] = ev.episodes_csv
    if ev.video or ev.strip:
        summary.update(_record(env_node, ev, policy, device, seed))
    summary["seconds"] = time.time() - t0
    if ev.output:
        write_summary(ev.output, summary)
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
    out: dict[str, Any] = {
        "recording": {
            "terrain_kind": recorded_kind,
            "steps": trace.steps,
            "fell": trace.fell,
            "frames": len(trace.frames),
        }
    }
    if ev.video:
        out["video"] = str(write_video(trace, ev.video, fps=rec_cfg.camera_rate))
    if ev.strip:
        out["strip"] = str(write_strip(trace, ev.strip))
    return out
