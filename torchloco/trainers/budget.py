"""When a PPO training segment stops: ``train.max_frames``, ``train.max_minutes`` (this segment) and
``train.max_total_minutes`` (the whole run over its resumed segments), and the run's training time
that checkpoints carry as ``train_seconds``."""

from __future__ import annotations

import math
import time
from typing import Any

from torchloco.checkpoint import CheckpointError
from torchloco.trainers.ppo_config import TrainConfig


def prior_training_seconds(resume: dict[str, Any] | None, tc: TrainConfig) -> float | None:
    """The training time a resumed run has behind it [s] (0 for a fresh run, ``None``: the checkpoint
    does not say); a total budget needs it known and not yet spent."""
    if resume is None:
        return 0.0
    prior = resume.get("train_seconds")
    if not tc.max_total_minutes:
        return None if prior is None else float(prior)
    if prior is None:
        raise CheckpointError(
            f"checkpoint {tc.resume!r} has no 'train_seconds' (written before checkpoints kept the "
            "training time), so train.max_total_minutes cannot count its segment; "
            "set train.max_minutes to this segment's share instead"
        )
    if float(prior) >= float(tc.max_total_minutes) * 60.0:
        raise ValueError(
            f"train.max_total_minutes={tc.max_total_minutes} but checkpoint {tc.resume!r} has trained "
            f"{float(prior) / 60.0:.1f} minutes already; expected a budget above that"
        )
    return float(prior)


class RunClock:
    """Training time of a run: the earlier segments' (``prior``, ``None`` when a resumed checkpoint does not
    say) plus the running segment's."""

    def __init__(self, prior: float | None) -> None:
        self.prior = prior
        self.segment_t0: float | None = None
        """When the running segment started (``time.time()``); ``None`` between segments."""

    def start(self) -> float:
        self.segment_t0 = time.time()
        return self.segment_t0

    def seconds(self, now: float | None = None) -> float | None:
        """The run's training time until ``now`` (default: this moment) [s]."""
        if self.prior is None:
            return None
        if self.segment_t0 is None:
            return self.prior
        return self.prior + ((now if now is not None else time.time()) - self.segment_t0)

    def stop(self, now: float) -> float | None:
        """End the segment at ``now``: a checkpoint written later (or another segment) starts from here."""
        total = self.seconds(now)
        self.prior, self.segment_t0 = total, None
        return total


class Budget:
    """The budgets of one segment, checked after each iteration.

    The ``max_minutes`` clock starts when the first iteration is done (Warp compiles its kernels and the
    env records its CUDA graphs during the first steps: minutes that are not training); the total
    budget counts the segment from its start, first iteration included.
    """

    def __init__(self, tc: TrainConfig, clock: RunClock, frames: int) -> None:
        self.max_frames = int(tc.max_frames)
        self.segment_s = float(tc.max_minutes) * 60.0 if tc.max_minutes else math.inf
        # what the whole run's budget leaves this segment
        self.total_left_s = float(tc.max_total_minutes) * 60.0 - clock.prior if tc.max_total_minutes else math.inf
        self.t0 = clock.segment_t0
        self.first_iteration_s = math.nan
        self._t_train: float | None = None  # the max_minutes clock
        self._frames0 = frames
        self._t_iter = time.time()
        self._now, self._elapsed = self.t0, 0.0

    def lap(self) -> float:
        """Seconds since the running iteration started (its collection, when called after it)."""
        return time.time() - self._t_iter

    def end_iteration(self, frames: int, batch_frames: int) -> tuple[float, float, float]:
        """Close an iteration that brought the run to ``frames``; returns its seconds, its rate [frames/s]
        and the seconds left until the first budget is spent (estimated from the rate so far)."""
        now = time.time()
        dt, self._t_iter = now - self._t_iter, now
        if self._t_train is None:
            self._t_train, self._frames0, self.first_iteration_s = now, frames, now - self.t0
        self._now, self._elapsed = now, now - self._t_train
        steps_per_s = batch_frames / max(dt, 1e-9)
        rate = (frames - self._frames0) / self._elapsed if self._elapsed > 0 else steps_per_s
        eta = min(
            (self.max_frames - frames) / max(rate, 1e-9),
            self.segment_s - self._elapsed,
            self.total_left_s - (now - self.t0),
        )
        return dt, steps_per_s, eta

    def spent(self, frames: int) -> str | None:
        """The budget spent at the last :meth:`end_iteration` (``max_frames``, ``max_minutes``,
        ``max_total_minutes``), if any."""
        if frames >= self.max_frames:
            return "max_frames"
        if self._elapsed >= self.segment_s:
            return "max_minutes"
        if self._now - self.t0 >= self.total_left_s:
            return "max_total_minutes"
        return None
