"""A tiny batched stand-in for the locomotion env: same keys, trivial dynamics. TEST FIXTURE ONLY.

It follows the env contract the PPO trainer is written against (``torchloco.envs.make``):
``make_env(cfg_env, device=..., num_workers=..., seed=...)``, ``curriculum_update``,
``curriculum_state``, ``load_curriculum_state``, ``set_reward_scales``. Nothing in ``torchloco/`` imports it.

Dynamics (dt = 0.1 s): each env has a hidden "motor strength" ``s`` in [0.5, 1.5] (exposed in
``EXTRINSICS[0]``). The forward velocity is ``vx = s * mean(a[0:4])``, the lateral one
``vy = mean(a[4:8])``; the lateral position ``y`` integrates ``vy``. The reward tracks the
commanded ``vx`` (``exp(-4 |vx - vx_cmd|)``) and penalises ``|vy|``; the episode terminates ("falls")
when ``|y| > 0.5`` and is truncated after ``max_steps``. The command sits in ``PROPRIO[38:42]`` and
``COMMAND``; ``PROPRIO[26:38]`` holds the previous action. The curriculum widens the command range.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchloco import keys

REWARD_TERM_NAMES = ("tracking", "lateral")


class PointEnv(EnvBase):
    """Batched stand-in env with ``num_envs`` independent rows."""

    def __init__(
        self,
        num_envs: int = 16,
        max_steps: int = 50,
        device: str = "cpu",
        seed: int = 0,
        imitation_fraction: float = 0.0,
        frames_per_level: int = 2000,
        start_level: int = 0,
    ):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.dt = 0.1
        self.imitation_fraction = imitation_fraction
        self.start_level = start_level
        self.level = start_level
        self.frames_seen = 0
        self.frames_per_level = frames_per_level
        self._gen = torch.Generator(device="cpu").manual_seed(seed)
        n = (num_envs,)
        z = torch.zeros
        self._s = z(num_envs, 1)
        self._cmd = z(num_envs, 1)
        self._y = z(num_envs, 1)
        self._odo = z(num_envs, 1)
        self._t = torch.zeros(num_envs, 1, dtype=torch.long)
        self._prev_a = z(num_envs, 12)
        self._mask = torch.zeros(num_envs, 1, dtype=torch.bool)
        self.reward_scales = {k: 1.0 for k in REWARD_TERM_NAMES}
        f = lambda d: Unbounded((*n, d), device=device)  # noqa: E731
        self.observation_spec = Composite(
            {
                keys.PROPRIO: f(42),
                keys.COMMAND: f(4),
                keys.PRIV: Composite(
                    {
                        "extrinsics": f(23),
                        "h_t": f(2),
                        "h_ahead": f(2),
                        "imitation_mask": Categorical(2, (*n, 1), dtype=torch.bool, device=device),
                    },
                    shape=n,
                ),
                keys.SENSORS: Composite(
                    {"base_lin_vel": f(3), "odometry": f(1), "joint_torque": f(12), "foot_contact": f(4)}, shape=n
                ),
                keys.LOG: Composite(
                    {"reward_terms": Composite({k: f(1) for k in REWARD_TERM_NAMES}, shape=n)}, shape=n
                ),
            },
            shape=n,
        )
        self.action_spec = Bounded(-1.0, 1.0, (*n, 12), device=device)
        self.reward_spec = Unbounded((*n, 1), device=device)
        self.done_spec = Composite(
            {k: Categorical(2, (*n, 1), dtype=torch.bool, device=device) for k in ("done", "terminated", "truncated")},
            shape=n,
        )

    # --- helpers --------------------------------------------------------------------------
    def _rand(self, rows: int, lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(rows, 1, generator=self._gen)

    def _cmd_max(self) -> float:
        return min(0.2 + 0.1 * self.level, 0.5)

    def _obs(self, vx: torch.Tensor, vy: torch.Tensor, terms: dict[str, torch.Tensor] | None) -> TensorDict:
        n = self.num_envs
        cmd = torch.cat([self._cmd, torch.zeros(n, 3)], -1)
        proprio = torch.cat([torch.zeros(n, 2), self._prev_a, self._prev_a * 0.5, self._prev_a, cmd], -1)
        extr = torch.cat([self._s, torch.zeros(n, 22)], -1)
        h = torch.cat([self._y, -self._y], -1)
        if terms is None:
            terms = {k: torch.zeros(n, 1) for k in REWARD_TERM_NAMES}
        td = TensorDict(
            {
                keys.PROPRIO: proprio,
                keys.COMMAND: cmd,
                keys.EXTRINSICS: extr,
                keys.TERRAIN_NOW: h,
                keys.TERRAIN_AHEAD: h * 0.5,
                keys.IMITATION_MASK: self._mask.clone(),
                keys.BASE_LIN_VEL: torch.cat([vx, vy, torch.zeros(n, 1)], -1),
                keys.ODOMETRY: self._odo.clone(),
                keys.JOINT_TORQUE: self._prev_a * 10.0,
                keys.FOOT_CONTACT: torch.ones(n, 4),
            },
            batch_size=[n],
        )
        for k, v in terms.items():
            td.set((*keys.REWARD_TERMS, k), v)
        return td.to(self.device)

    # --- EnvBase API ----------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        n = self.num_envs
        mask = torch.ones(n, dtype=torch.bool)
        if tensordict is not None and keys.RESET in tensordict.keys():
            mask = tensordict.get(keys.RESET).reshape(n).cpu()
        rows = int(mask.sum())
        self._s[mask] = self._rand(rows, 0.5, 1.5)
        self._cmd[mask] = self._rand(rows, 0.0, self._cmd_max())
        self._y[mask] = 0.0
        self._odo[mask] = 0.0
        self._t[mask] = 0
        self._prev_a[mask] = 0.0
        self._mask[mask] = torch.rand(rows, 1, generator=self._gen) < self.imitation_fraction
        td = self._obs(torch.zeros(n, 1), torch.zeros(n, 1), None)
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        td.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        return td

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get(keys.ACTION).cpu().clamp(-1.0, 1.0)
        vx = self._s * a[:, 0:4].mean(-1, keepdim=True)
        vy = a[:, 4:8].mean(-1, keepdim=True)
        self._y += vy * self.dt * 3.0
        self._odo += vx * self.dt
        self._t += 1
        self._prev_a = a.clone()
        terms = {"tracking": torch.exp(-4.0 * (vx - self._cmd).abs()), "lateral": -0.5 * vy.abs()}
        terms = {k: v * self.reward_scales[k] for k, v in terms.items()}
        reward = sum(terms.values())
        terminated = self._y.abs() > 0.5
        truncated = (self._t >= self.max_steps) & ~terminated
        td = self._obs(vx, vy, terms)
        td.set(keys.REWARD, reward.to(self.device))
        td.set(keys.TERMINATED, terminated.to(self.device))
        td.set(keys.TRUNCATED, truncated.to(self.device))
        td.set(keys.DONE, (terminated | truncated).to(self.device))
        return td

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._gen.manual_seed(seed)

    def set_reward_scales(self, scales: dict) -> dict:
        """As ``LocomotionEnv.set_reward_scales``: the terms' scales (``{}``: none); returns those in force."""
        unknown = sorted(set(scales) - set(self.reward_scales))
        if unknown:
            raise ValueError(
                f"reward terms {unknown} are not computed here; its terms are {sorted(self.reward_scales)}"
            )
        self.reward_scales.update({k: float(v) for k, v in scales.items()})
        return dict(self.reward_scales)


# --- the env-module contract (mirrors torchloco.envs.make) ----------------------------------
def make_env(cfg_env: Any = None, device: str = "cpu", num_workers: int = 1, seed: int = 0) -> PointEnv:
    """Build the stand-in env from ``cfg_env`` (keys: num_envs, max_steps, imitation_fraction, frames_per_level, start_level)."""
    cfg_env = dict(cfg_env or {})
    return PointEnv(
        num_envs=int(cfg_env.get("num_envs", 16)),
        max_steps=int(cfg_env.get("max_steps", 50)),
        device=device,
        seed=seed,
        imitation_fraction=float(cfg_env.get("imitation_fraction", 0.0)),
        frames_per_level=int(cfg_env.get("frames_per_level", 2000)),
        start_level=int(cfg_env.get("start_level", 0)),
    )


def curriculum_update(env: PointEnv, frames_collected: int) -> None:
    """Raise the command range by one level every ``env.frames_per_level`` frames (at most level 3)."""
    env.frames_seen = int(frames_collected)
    env.level = max(env.start_level, min(int(frames_collected) // env.frames_per_level, 3))


def curriculum_state(env: PointEnv) -> dict:
    return {"level": env.level, "frames_seen": env.frames_seen}


def load_curriculum_state(env: PointEnv, state: dict) -> None:
    env.level = int(state["level"])
    env.frames_seen = int(state["frames_seen"])


def set_reward_scales(env: PointEnv, scales: dict) -> dict:
    return env.set_reward_scales(scales)
