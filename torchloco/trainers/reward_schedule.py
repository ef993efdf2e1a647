"""Reward scales that change during a run, by frames collected (``train.reward_schedule``).

    train:
      reward_schedule:
        - {frames: 204472320, scales: {flat_low_trunk: -600}}

An entry applies once, after the iteration whose frame count reaches ``frames``: the next batch is
collected under its scales, in every env worker. The schedule is a function of the frame count, as
the curriculum is, so that a run reproduces in one piece what was once done by stopping it and
resuming with other ``env.reward_scales``. Checkpoints keep the scales a schedule has set, so a resume
past an entry computes with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class ScheduleEntry:
    """From ``frames`` collected on, the reward terms named in ``scales`` have these scales."""

    frames: int
    scales: dict[str, float]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_reward_schedule(value: Any) -> list[ScheduleEntry]:
    """The entries of ``train.reward_schedule`` (a list of ``{frames, scales}`` mappings), checked.

    Raises:
        ValueError: naming the entry and the value, when an entry is not such a mapping, ``frames`` is
            not a positive integer or not above the previous entry's, or a scale is not a finite number.
            (Whether the env computes each named term is checked against the env: :func:`check_terms`.)
    """
    if value is None:
        return []
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ValueError(
            f"train.reward_schedule = {value!r}; expected a list of {{frames: N, scales: {{term: scale}}}}"
        )
    entries: list[ScheduleEntry] = []
    for i, item in enumerate(value):
        where = f"train.reward_schedule[{i}]"
        if not isinstance(item, dict) or set(item) != {"frames", "scales"}:
            raise ValueError(f"{where} = {item!r}; expected {{frames: N, scales: {{term: scale}}}}")
        frames, scales = item["frames"], item["scales"]
        if isinstance(frames, float) and frames.is_integer():
            frames = int(frames)  # 2.0e8 in YAML
        if not isinstance(frames, int) or isinstance(frames, bool) or frames <= 0:
            raise ValueError(f"{where}.frames = {frames!r}; expected a positive integer (frames collected)")
        if entries and frames <= entries[-1].frames:
            raise ValueError(
                f"{where}.frames = {frames} is not above the previous entry's {entries[-1].frames}; "
                "entries go in increasing order of frames"
            )
        if not isinstance(scales, dict) or not scales:
            raise ValueError(f"{where}.scales = {scales!r}; expected a mapping of reward term to scale")
        for name, scale in scales.items():
            if not isinstance(name, str):
                raise ValueError(f"{where}.scales: term name {name!r} is not a string")
            if not _is_number(scale) or not math.isfinite(float(scale)):
                raise ValueError(f"{where}.scales.{name} = {scale!r}; expected a finite number")
        entries.append(ScheduleEntry(int(frames), {str(k): float(v) for k, v in scales.items()}))
    return entries


def check_terms(entries: list[ScheduleEntry], in_force: dict[str, float]) -> None:
    """Raise a ValueError naming the entry and the term when a schedule names a term that is not among
    the env's (``in_force``: the env's scales, as ``set_reward_scales(env, {})`` returns them)."""
    for i, entry in enumerate(entries):
        for name in entry.scales:
            if name not in in_force:
                raise ValueError(
                    f"train.reward_schedule[{i}] (frames {entry.frames}): {name!r} is not a reward "
                    f"term of this env; its terms are {sorted(in_force)} (a term that is off at the "
                    "start needs a scale in env.reward_scales to be scheduled)"
                )


def scales_through(entries: list[ScheduleEntry], frames: int) -> dict[str, float]:
    """The scales that the entries up to ``frames`` collected have set, later entries over earlier ones."""
    out: dict[str, float] = {}
    for entry in entries:
        if entry.frames <= frames:
            out.update(entry.scales)
    return out


def describe(scales: dict[str, float], before: dict[str, float] | None = None) -> str:
    """``flat_low_trunk -200 -> -600`` (or ``flat_low_trunk -600`` without ``before``), comma-separated."""

    def fmt(v: float) -> str:
        return f"{v:g}"

    parts = []
    for name, value in scales.items():
        old = (before or {}).get(name)
        parts.append(f"{name} {fmt(old)} -> {fmt(value)}" if old is not None else f"{name} {fmt(value)}")
    return ", ".join(parts)


class RewardScheduler:
    """A schedule applied through a collection's ``set_reward_scales`` (every env worker or collector);
    :attr:`scheduled` is what it has set so far, which checkpoints keep."""

    def __init__(self, schedule: list[ScheduleEntry], collection: Any, log: Callable[[str], None]) -> None:
        self.schedule, self.collection, self.log = schedule, collection, log
        self.scheduled: dict[str, float] = {}
        self._in_force: dict[str, float] = {}
        self._next = 0

    def start(self, frames: int, saved: dict[str, float], env_module: str, resume: str | None) -> None:
        """Check the schedule's terms against the env, then put in force what the run has set so far: the
        scales a resumed checkpoint kept (``saved``), then those of the entries whose frames it has passed."""
        if not self.schedule and not saved:
            return
        if not self.collection.has_reward_scales:
            raise RuntimeError(
                f"train.reward_schedule (or a checkpoint with scheduled reward scales) needs "
                f"set_reward_scales in the environment module {env_module!r}"
            )
        # names first: an error inside an env worker process would end that worker
        in_force = self.collection.set_reward_scales({})
        check_terms(self.schedule, in_force)
        unknown = sorted(set(saved) - set(in_force))
        if unknown:
            from torchloco.checkpoint import CheckpointError

            raise CheckpointError(
                f"checkpoint {resume!r} was trained with scheduled reward scales "
                f"{saved}, but this env has no term {unknown}; its terms are {sorted(in_force)}"
            )
        self._next = sum(1 for e in self.schedule if e.frames <= frames)
        scales = {**saved, **scales_through(self.schedule, frames)}
        if scales:
            self.collection.set_reward_scales(scales)
            self.log(f"reward schedule: resumed at {frames:,} frames with {describe(scales, in_force)}")
        self.scheduled = scales
        self._in_force = {**in_force, **scales}

    def advance(self, frames: int) -> None:
        """Apply the entries whose frames the run has reached and say so."""
        while self._next < len(self.schedule) and frames >= self.schedule[self._next].frames:
            entry = self.schedule[self._next]
            self._next += 1
            self.collection.set_reward_scales(entry.scales)
            self.log(
                f"reward schedule: {describe(entry.scales, self._in_force)} from {frames:,} frames on "
                f"(train.reward_schedule[{self._next - 1}], frames {entry.frames:,})"
            )
            self._in_force.update(entry.scales)
            self.scheduled.update(entry.scales)
