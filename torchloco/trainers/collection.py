"""Where the PPO trainer's frames come from: the env contract, and the collectors behind it.

``train.collector`` picks one:

* ``local`` (:class:`LocalCollection`): the env in this process, or its worker processes behind
  ``ParallelEnv`` (``train.num_workers``), stepped by one ``torchrl.collectors.Collector``.
* ``ray`` (:class:`~torchloco.trainers.ray_collection.RayCollection`): K remote collectors on a Ray
  cluster (``train.ray.*``), each a batched env of ``num_envs / K`` robots on its own core or GPU.

Both give the trainer the same surface: iterate for batches ``[*B, T]`` on the learner's device,
push the policy's weights, and call the env contract (curriculum, reward scales, physics overflow)
on every env as one.
"""

from __future__ import annotations

from typing import Any, Callable, Iterator

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from torchloco.trainers.env_contract import EnvFns, check_env_against_models

__all__ = ["COLLECTORS", "EnvFns", "LocalCollection", "check_env_against_models", "make_collection"]

COLLECTORS = ("local", "ray")


class LocalCollection:
    """The env in this process (or its ``ParallelEnv`` workers) and one ``Collector``.

    Built in three steps so that a resumed checkpoint reaches the env before its first reset:
    the constructor builds the env, :meth:`open` takes the policy, :meth:`start` builds the collector.
    """

    kind = "local"

    def __init__(self, env_fns: EnvFns, env_cfg: Any, device: torch.device, num_workers: int, seed: int) -> None:
        self.env_fns = env_fns
        self.device = device
        self.env = env_fns.make_env(env_cfg, device=device, num_workers=num_workers, seed=seed)
        self.collector: Collector | None = None
        self._policy = None
        self._steps = 0

    # --- building -------------------------------------------------------------------------------
    def open(self, policy: torch.nn.Module, steps_per_env: int) -> None:
        self._policy, self._steps = policy, int(steps_per_env)

    def start(self) -> None:
        self.collector = Collector(
            self.env,
            self._policy,
            frames_per_batch=self.frames_per_batch,
            total_frames=-1,
            device=self.device,
            storing_device=self.device,
            auto_register_policy_transforms=False,
        )

    @property
    def observation_spec(self):
        return self.env.observation_spec

    @property
    def action_spec(self):
        return self.env.action_spec

    @property
    def batch_envs(self) -> int:
        return int(self.env.batch_size.numel())

    @property
    def frames_per_batch(self) -> int:
        return self.batch_envs * self._steps

    def describe(self) -> str:
        return f"{self.batch_envs} envs in batch {tuple(self.env.batch_size)} on {self.device}"

    # --- the loop -------------------------------------------------------------------------------
    def __iter__(self) -> Iterator[TensorDictBase]:
        if self.collector is None:
            raise RuntimeError("LocalCollection: start() builds the collector before iterating")
        return iter(self.collector)

    def update_policy_weights(self) -> None:
        self.collector.update_policy_weights_()

    # --- the env contract, on every env -----------------------------------------------------------
    def curriculum_update(self, frames: int) -> bool:
        return bool(self.env_fns.curriculum_update(self.env, frames))

    def curriculum_state(self) -> dict:
        return self.env_fns.curriculum_state(self.env) or {}

    def load_curriculum_state(self, state: dict) -> None:
        self.env_fns.load_curriculum_state(self.env, state)

    # --- the robots, for an exact resume ---------------------------------------------------------
    def robots_state(self) -> dict | None:
        """The env's robots and the observation the collector carries into its next batch (``None``: the
        env does not restore exactly, see ``EnvFns.env_state``)."""
        if self.env_fns.env_state is None or self.collector is None:
            return None
        env = self.env_fns.env_state(self.env)
        if env is None:
            return None
        c = self.collector
        # torchrl's Collector.state_dict says the carried observation is not kept: it is taken here
        return {
            "env": env,
            "carrier": c._carrier.to_dict(),
            "collector": {"frames": int(c._frames), "iter": int(c._iter), "traj_pool": c._traj_pool.state_dict()},
        }

    def load_robots_state(self, state: dict) -> None:
        """Continue from :meth:`robots_state`'s result (after :meth:`start`: building the collector resets the env)."""
        from tensordict import TensorDict

        self.env_fns.load_env_state(self.env, state["env"])
        c = self.collector
        carrier = TensorDict(state["carrier"], batch_size=c._carrier.batch_size, device=c._carrier.device)
        if c._carrier_has_no_device:
            carrier.clear_device_()
        c._carrier = carrier
        c._frames, c._iter = int(state["collector"]["frames"]), int(state["collector"]["iter"])
        c._traj_pool.load_state_dict(state["collector"]["traj_pool"])

    @property
    def has_physics_overflow(self) -> bool:
        return self.env_fns.physics_overflow is not None

    def physics_overflow(self) -> float:
        return float(self.env_fns.physics_overflow(self.env))

    @property
    def has_reward_scales(self) -> bool:
        return self.env_fns.set_reward_scales is not None

    def set_reward_scales(self, scales: dict[str, float]) -> dict[str, float]:
        return self.env_fns.set_reward_scales(self.env, scales)

    def close(self) -> None:
        try:
            if self.collector is not None:
                self.collector.shutdown()
        finally:
            if not self.env.is_closed:
                self.env.close()


def make_collection(
    kind: str,
    *,
    env_fns: EnvFns | None,
    env_module: str,
    env_cfg: Any,
    device: torch.device,
    num_workers: int,
    seed: int,
    ray_cfg: Any = None,
    log_fn: Callable[[str], None] = print,
):
    """The collection ``kind`` (``train.collector``): ``local`` or ``ray``.

    ``env_fns`` (the contract as functions) serves a local collection; remote collectors import
    ``env_module`` by name in their own processes.
    """
    if kind == "local":
        return LocalCollection(env_fns or EnvFns.from_module(env_module), env_cfg, device, num_workers, seed)
    if kind == "ray":
        if env_fns is not None:
            raise ValueError(
                "train.collector=ray builds its envs in the collector processes from train.env_module "
                f"({env_module!r}); the trainer was also given env_fns, which cannot travel there: "
                "pass env_fns=None and name the module in train.env_module"
            )
        from torchloco.trainers.ray_collection import RayCollection, ray_config

        return RayCollection(env_module, env_cfg, ray_config(ray_cfg), seed=seed, learner_device=device, log_fn=log_fn)
    raise ValueError(f"train.collector = {kind!r}; expected one of {COLLECTORS}")
