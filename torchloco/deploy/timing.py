"""Timing of a periodic loop (the control loop, the vision loop): latency, missed deadlines, real-time priority."""

from __future__ import annotations

import os
import warnings
from typing import Callable

import numpy as np


def cpu_steal_s() -> float | None:
    """CPU time [s], all cores together, that the hypervisor has given to others so far (the ``steal``
    column of Linux's ``/proc/stat``); None where the system does not report it.

    On a virtual machine a loop can miss deadlines that no priority prevents: for tens of ms the
    host runs something else (measured on a 2-core VM: a bare 4 ms busy loop at ``SCHED_FIFO`` ran at
    12-32% speed in 3-7 of 2000 periods). The difference of two readings says whether that happened.
    """
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def percentiles(values_s: list[float]) -> dict[str, float]:
    """``p50``, ``p90``, ``p99``, ``max`` [ms] of durations given in seconds (empty: all NaN)."""
    if not values_s:
        return {k: float("nan") for k in ("p50", "p90", "p99", "max")}
    a = np.asarray(values_s) * 1e3
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {
        "p50": round(float(p50), 4),
        "p90": round(float(p90), 4),
        "p99": round(float(p99), 4),
        "max": round(float(a.max()), 4),
    }


class LoopTimer:
    """Collects one entry per iteration of a loop of period ``period`` [s].

    ``work`` is the loop's own computation (the control loop: without the robot's ``read_state`` and
    ``send_joint_targets``, which a simulator spends its physics in), ``total`` the whole iteration,
    ``late`` how long after its scheduled start the iteration began. An iteration misses its deadline
    when it ends more than one period after its scheduled start (in a loop paced as fast as possible:
    when it takes longer than one period).
    """

    def __init__(self, name: str, period: float) -> None:
        if not period > 0:
            raise ValueError(f"{name}: period = {period!r} s; expected > 0")
        self.name, self.period = name, float(period)
        self.work: list[float] = []
        self.total: list[float] = []
        self.late: list[float] = []
        self.missed = 0
        self.skipped = 0
        self.first_missed: int | None = None

    def add(self, work: float, total: float, late: float = 0.0) -> bool:
        """Record one iteration; returns whether it missed its deadline."""
        self.work.append(work)
        self.total.append(total)
        self.late.append(late)
        missed = late + total > self.period
        if missed:
            self.missed += 1
            if self.first_missed is None:
                self.first_missed = len(self.total) - 1
        return missed

    def skip(self, n: int) -> None:
        """``n`` scheduled iterations never ran (the loop fell a whole period or more behind)."""
        self.skipped += int(n)

    def summary(self) -> dict:
        return {
            "iterations": len(self.total),
            "period_ms": round(self.period * 1e3, 4),
            "missed_deadlines": self.missed,
            "skipped": self.skipped,
            "first_missed": self.first_missed,
            "work_ms": percentiles(self.work),
            "total_ms": percentiles(self.total),
            "late_ms": percentiles(self.late),
        }


def set_priority(priority: int | None, warn: bool = True) -> Callable[[], None]:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority``; returns a function that undoes it.

    Linux applies a scheduling policy set for thread id 0 to the calling thread alone.
    """
    noop = lambda: None  # noqa: E731
    if priority is None:
        return noop
    if not isinstance(priority, int) or not 1 <= priority <= 99:
        raise ValueError(f"priority = {priority!r}; expected an integer in [1, 99] (SCHED_FIFO) or None")
    if not hasattr(os, "sched_setscheduler"):
        if warn:
            warnings.warn(
                "real-time priority is not available on this system; running at normal priority", stacklevel=3
            )
        return noop
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        if warn:
            warnings.warn(
                f"no right to real-time priority {priority} (SCHED_FIFO needs root or CAP_SYS_NICE); running "
                "at normal priority",
                stacklevel=3,
            )
        return noop
    return lambda: os.sched_setscheduler(0, policy, param)
