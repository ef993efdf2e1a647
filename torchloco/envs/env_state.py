"""A :class:`~torchloco.envs.locomotion.LocomotionEnv`'s robots as plain values, and their restoration:
an env built from the same config and seed, given :func:`env_state`, steps on bit for bit as the one
it was taken from (``LocomotionEnv.robots_state`` / ``load_robots_state``).

It holds the simulator (:mod:`~torchloco.sim.snapshot`), the env's generator, every per-world buffer
and timer (commands, last actions, filters, odometry, episode counters, the interval events and the
physics they queued, the reset draws, the proprioceptive history, the camera's last frames) and the
curriculum's per-world bookkeeping. What is derived from these (the device copies of terrain flags and
physics in force) is refreshed after loading.

The env is typed by its base class here: naming :class:`~torchloco.envs.locomotion.LocomotionEnv`
would import it back (an import cycle).
"""

from __future__ import annotations

import dataclasses

import torch
from torchrl.envs import EnvBase

from torchloco.sim.randomization import DomainParams
from torchloco.sim.snapshot import load_sim_state, sim_state

__all__ = ["config_key", "env_state", "load_env_state", "mismatch"]

FORMAT = "torchloco.env_state"


def config_key(cfg) -> str:
    """The env config as a string, less what may differ between two segments of one run (the seed, which
    a resumed run offsets, and the device, which is recorded apart)."""
    values = dataclasses.asdict(cfg)
    values.pop("seed")
    values.pop("device")
    return repr(values)


def mismatch(cfg, state: dict) -> str | None:
    """Why ``state`` cannot be loaded into an env of config ``cfg`` (``None``: it can)."""
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        return "checkpoint env_state is not an env state of this version"
    if int(state["num_envs"]) != cfg.num_envs:
        return f"checkpoint env_state is for {state['num_envs']} robots; this run has {cfg.num_envs}"
    if state["device"] != str(cfg.device):
        return f"checkpoint env_state is from device {state['device']}; this run is on {cfg.device}"
    if state["config"] != config_key(cfg):
        return "checkpoint env_state is for another env config"
    return None


def _tensors(d: dict) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in d.items()}


def env_state(env: EnvBase) -> dict:
    """Everything of ``env``'s robots that a later step reads (CPU tensors and plain values)."""
    ev, tc = env.events, env.terrain_curriculum
    out = {
        "format": FORMAT,
        "num_envs": env.cfg.num_envs,
        "device": str(env.cfg.device),
        "seed": int(env.cfg.seed),
        "config": config_key(env.cfg),
        "generator": env._generator.get_state(),
        "sim": sim_state(env.sim),
        "buffers": _tensors(env._state),
        "flags": _tensors(
            {
                "exploded_seen": env._exploded_seen,
                "reset_since": env._reset_since,
                "episode_counter": env._episode_counter,
            }
        ),
        "events": {
            "steps_taken": int(ev.steps_taken),
            "friction_pending": ev.friction_pending.clone(),
            "inertial_pending": ev.inertial_pending.clone(),
            **({"pending": _tensors(dataclasses.asdict(ev._pending))} if ev._pending is not None else {}),
        },
        "draws": {"host": env._draws.host.clone(), "table": env._draws.table.cpu().clone()},
        "terrain_curriculum": {"stale": tc.stale.clone(), "next_kind": tc.next_kind.clone()},
        "curriculum": {
            "frames": int(tc.curriculum.frames),
            "level": int(tc.curriculum.level),
            **({"world_levels": tc.curriculum.world_levels.clone()} if tc.curriculum.world_levels is not None else {}),
        },
    }
    if env._history is not None:
        out["history"] = {"buffer": env._history.buffer.cpu().clone(), "restart": env._history.restart.cpu().clone()}
    if env._camera_frames is not None:
        cam = env._camera_frames
        out["camera"] = {"clock": int(cam._clock), "frames": _tensors(cam._frames)}
    return out


def load_env_state(env: EnvBase, state: dict) -> None:
    """Restore :func:`env_state`'s result into ``env``; a ValueError names a state of another layout.

    Tensors are written in place: the step and reset passes (CUDA graphs on a GPU) hold their addresses.
    """
    reason = mismatch(env.cfg, state)
    if reason is not None:
        raise ValueError(reason)
    env._generator.set_state(state["generator"])
    load_sim_state(env.sim, state["sim"])
    for k, v in state["buffers"].items():
        env._state[k].copy_(v)  # the timers are views of the events' one tensor: copied through them
    flags = state["flags"]
    env._exploded_seen.copy_(flags["exploded_seen"])
    env._reset_since.copy_(flags["reset_since"])
    env._episode_counter.copy_(flags["episode_counter"])
    ev, saved = env.events, state["events"]
    ev.steps_taken = int(saved["steps_taken"])
    ev.friction_pending.copy_(saved["friction_pending"])
    ev.inertial_pending.copy_(saved["inertial_pending"])
    ev._pending = DomainParams(**{k: v.clone() for k, v in saved["pending"].items()}) if "pending" in saved else None
    env._draws.host.copy_(state["draws"]["host"])
    env._draws.table.copy_(state["draws"]["table"])
    tc = env.terrain_curriculum
    tc.stale.copy_(state["terrain_curriculum"]["stale"])
    tc.next_kind.copy_(state["terrain_curriculum"]["next_kind"])
    cur = tc.curriculum
    cur.frames, cur.level = int(state["curriculum"]["frames"]), int(state["curriculum"]["level"])
    if "world_levels" in state["curriculum"]:
        cur.world_levels.copy_(state["curriculum"]["world_levels"])
    if env._history is not None:
        env._history.buffer.copy_(state["history"]["buffer"])
        env._history.restart.copy_(state["history"]["restart"])
    if env._camera_frames is not None and "camera" in state:
        cam = env._camera_frames
        cam._clock = int(state["camera"]["clock"])
        cam._frames = {k: v.to(env.device) for k, v in state["camera"]["frames"].items()}
    env._refresh_domain()
    env._refresh_terrain_flags()
