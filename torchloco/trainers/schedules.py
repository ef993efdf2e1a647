"""Learning-rate schedules for PPO: constant, linear decay, adaptive KL (rsl_rl / legged_gym style).

Each schedule writes the learning rate into the optimiser's param groups itself and has
``state_dict`` / ``load_state_dict`` for checkpoints.
"""

from __future__ import annotations

from typing import Any

import torch


class LRSchedule:
    """Base: a constant learning rate ``lr``."""

    def __init__(self, optimizer: torch.optim.Optimizer, lr: float) -> None:
        if lr <= 0:
            raise ValueError(f"learning rate must be positive, got {lr}")
        self.optimizer = optimizer
        self.lr = float(lr)
        self._apply()

    def _apply(self) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr

    def step_minibatch(self, kl: float | None = None) -> None:
        """Called before each optimiser step with the minibatch's KL(old || new) (adaptive only)."""

    def step_iteration(self, progress: float) -> None:
        """Called after each iteration with the training progress in [0, 1]."""

    @property
    def needs_kl(self) -> bool:
        return False

    def state_dict(self) -> dict[str, Any]:
        return {"lr": self.lr}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.lr = float(state["lr"])
        self._apply()


class ConstantLR(LRSchedule):
    """``lr`` for the whole run (released)."""


class LinearLR(LRSchedule):
    """``lr = max(lr0 * (1 - progress), min_lr)``, progress = frames / max_frames."""

    def __init__(self, optimizer: torch.optim.Optimizer, lr: float, min_lr: float = 0.0) -> None:
        self.lr0 = float(lr)
        self.min_lr = float(min_lr)
        super().__init__(optimizer, lr)

    def step_iteration(self, progress: float) -> None:
        self.lr = max(self.lr0 * (1.0 - min(max(progress, 0.0), 1.0)), self.min_lr)
        self._apply()


class AdaptiveKLLR(LRSchedule):
    """Divide ``lr`` by ``factor`` when KL > 2 * desired_kl, multiply it when KL < desired_kl / 2,
    clamped to ``[min_lr, max_lr]``; updated on every minibatch (as rsl_rl)."""

    def __init__(
        self,
        optimizer: torch.optim.Optimizer,
        lr: float,
        desired_kl: float = 0.01,
        min_lr: float = 1e-5,
        max_lr: float = 1e-2,
        factor: float = 1.5,
    ) -> None:
        if desired_kl <= 0:
            raise ValueError(f"desired_kl must be positive, got {desired_kl}")
        self.desired_kl = float(desired_kl)
        self.min_lr, self.max_lr, self.factor = float(min_lr), float(max_lr), float(factor)
        super().__init__(optimizer, lr)

    @property
    def needs_kl(self) -> bool:
        return True

    def step_minibatch(self, kl: float | None = None) -> None:
        if kl is None:
            raise ValueError("AdaptiveKLLR.step_minibatch needs the KL")
        if kl > 2.0 * self.desired_kl:
            self.lr = max(self.lr / self.factor, self.min_lr)
        elif 0.0 < kl < 0.5 * self.desired_kl:
            self.lr = min(self.lr * self.factor, self.max_lr)
        self._apply()


def make_lr_schedule(optimizer: torch.optim.Optimizer, algo: Any) -> LRSchedule:
    """The schedule named by ``algo.lr_schedule`` (a :class:`~torchloco.objectives.ppo.PPOConfig`)."""
    name = algo.lr_schedule
    if name == "constant":
        return ConstantLR(optimizer, algo.lr)
    if name == "linear":
        return LinearLR(optimizer, algo.lr, algo.min_lr)
    if name == "adaptive":
        return AdaptiveKLLR(optimizer, algo.lr, algo.desired_kl, algo.min_lr, algo.max_lr)
    raise ValueError(f"unknown lr_schedule {name!r}; expected 'constant', 'linear' or 'adaptive'")
