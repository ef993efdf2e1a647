"""``make_env(cfg)``: the env with its transforms, in one process or one batched env per worker process.

Warp runs CPU kernels on one thread, so ``num_workers > 1`` runs one :class:`LocomotionEnv` of
``num_envs / num_workers`` robots per process behind TorchRL's :class:`~torchrl.envs.ParallelEnv`
(batch size ``[num_workers, num_envs / num_workers]``).
"""

from __future__ import annotations

import time
from typing import Any

import torch
from torchrl.envs import EnvBase, ParallelEnv, StepCounter, TransformedEnv

from torchloco.configutil import resolve_device, resolve_workers
from torchloco.envs.config import EnvConfig


class PoliteParallelEnv(ParallelEnv):
    """A ParallelEnv whose parent sleeps while it waits for the workers.

    TorchRL's parent spin-polls shared-memory flags, which costs a whole core; with one worker per
    core (Warp's CPU kernels are single-threaded) that core is taken from a worker. Measured on a
    2-core machine, 2 workers x 512 robots: the parent at 81% CPU and the physics at 58% of its
    one-worker speed per worker.
    """

    poll_seconds = 2e-4

    def _wait_for_workers(self, workers_range):
        if getattr(self, "_use_buffers", False):
            flags, index = self._shm_done_flags, self._worker_indices
            start = time.time()
            while not all(flags[index[i]] for i in workers_range):
                time.sleep(self.poll_seconds)
                if time.time() - start > 1.0:  # let TorchRL's own loop check for dead workers and time-outs
                    break
        return super()._wait_for_workers(workers_range)


class _EnvFactory:
    """Picklable constructor for worker processes."""

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg

    def __call__(self) -> EnvBase:
        from torchloco.envs.locomotion import LocomotionEnv

        torch.set_num_threads(1)
        return LocomotionEnv(self.cfg)


def make_env(
    cfg: Any,
    device: str | None = None,
    num_workers: int | str | None = None,
    seed: int | None = None,
    step_counter: bool = False,
) -> EnvBase:
    """Build the locomotion env from an :class:`EnvConfig` or a Hydra/dict node.

    ``device`` / ``num_workers`` / ``seed`` override the config ("auto" picks CUDA when present, else
    CPU with one worker per core). Each worker gets ``num_envs / num_workers`` robots and seed
    ``seed + rank``.
    """
    if not isinstance(cfg, EnvConfig):
        cfg = EnvConfig.from_mapping(cfg)
    dev = str(resolve_device(device if device is not None else cfg.device))
    workers = resolve_workers(num_workers, dev)
    if cfg.num_envs % workers:
        raise ValueError(
            f"num_envs = {cfg.num_envs} does not split over {workers} workers; choose a multiple of {workers}"
        )
    base_seed = cfg.seed if seed is None else int(seed)
    from dataclasses import replace

    if workers == 1:
        from torchloco.envs.locomotion import LocomotionEnv

        env: EnvBase = LocomotionEnv(replace(cfg, device=dev, seed=base_seed))
    else:
        per = cfg.num_envs // workers
        factories = [
            _EnvFactory(
                replace(
                    cfg, num_envs=per, device=dev, seed=base_seed + r, episode_id_offset=r, episode_id_stride=workers
                )
            )
            for r in range(workers)
        ]
        cls = PoliteParallelEnv if dev == "cpu" else ParallelEnv
        env = cls(workers, factories, mp_start_method="spawn", device=dev)
    if step_counter:
        env = TransformedEnv(env, StepCounter(max_steps=cfg.episode_length))
    return env


def _base(env: EnvBase) -> EnvBase:
    while isinstance(env, TransformedEnv):
        env = env.base_env
    return env


def _call(env: EnvBase, method: str, *args):
    base = _base(env)
    if isinstance(base, ParallelEnv) and base.is_closed:
        base.start()  # workers start lazily; a resume restores the curriculum before the first reset
    result = getattr(base, method)(*args)
    return result if isinstance(base, ParallelEnv) else [result]


def curriculum_update(env: EnvBase, frames_collected: int) -> bool:
    """Advance every worker's curriculum to ``frames_collected`` steps in all; True if the level changed."""
    return any(_call(env, "curriculum_update", int(frames_collected)))


def curriculum_state(env: EnvBase) -> dict:
    """The curriculum state: the global part is the same in every worker (all receive the global
    frame count); per-world levels (``mode=performance``) are concatenated in worker order."""
    states = _call(env, "curriculum_state")
    state = dict(states[0])
    if len(states) > 1:
        for key in ("world_levels", "world_kinds"):
            if key in state:
                state[key] = [v for s in states for v in s[key]]
    return state


def physics_overflow(env: EnvBase) -> float:
    """Share of robot-substeps since the last call in which the solver dropped contacts or constraint
    rows, over all workers (equal sizes); restarts the count. Above zero: raise ``env.njmax`` /
    ``env.nconmax``."""
    shares = _call(env, "take_physics_overflow")
    return float(sum(shares) / len(shares))


def load_curriculum_state(env: EnvBase, state: dict) -> None:
    _call(env, "load_curriculum_state", state)


def env_state(env: EnvBase) -> dict | None:
    """The robots' state (:mod:`~torchloco.envs.env_state`) of an env that restores exactly: one
    in-process CPU env; ``None`` otherwise (worker processes, transforms, a GPU)."""
    if env is not _base(env) or isinstance(env, ParallelEnv) or env.device.type != "cpu":
        return None
    return env.robots_state()


def env_state_mismatch(
    cfg: Any, state: dict, device: str | None = None, num_workers: int | str | None = None
) -> str | None:
    """Why :func:`make_env` of these arguments could not load ``state`` (``None``: it can, built with
    the seed ``state["seed"]``)."""
    from dataclasses import replace

    from torchloco.envs.env_state import mismatch

    if not isinstance(cfg, EnvConfig):
        cfg = EnvConfig.from_mapping(cfg)
    dev = str(resolve_device(device if device is not None else cfg.device))
    workers = resolve_workers(num_workers, dev)
    if workers != 1:
        return f"checkpoint env_state restores one in-process env; this run has {workers} workers"
    return mismatch(replace(cfg, device=dev), state)


def load_env_state(env: EnvBase, state: dict) -> None:
    """Continue ``env``'s robots from :func:`env_state`'s result."""
    _base(env).load_robots_state(state)


def set_reward_scales(env: EnvBase, scales: dict[str, float]) -> dict[str, float]:
    """Set reward-term scales in every worker (``{}``: change none); returns the scales in force, the
    same in every worker. A term the env does not compute is an error: the caller checks the names
    against what ``set_reward_scales(env, {})`` returns first, because an error inside a worker
    process ends that worker."""
    in_force = _call(env, "set_reward_scales", dict(scales))
    if any(s != in_force[0] for s in in_force[1:]):
        raise RuntimeError(f"env workers hold different reward scales after set_reward_scales: {in_force}")
    return in_force[0]
