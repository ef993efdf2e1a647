"""The blind stage's GPU goal as a check over evaluation summaries (``recipes/evaluate.py`` JSON).

The goal (issue 4): one policy that succeeds in at least 95% of flat-ground episodes, with a
forward-velocity tracking error under 0.1 m/s, and in at least 60% of episodes on stairs 10-17 cm
high. The flat line is checked at every commanded speed evaluated (0.35, 0.45 and 0.55 m/s: the
command range), the stairs line by climbing success (an up-stairs episode counts only if the robot
climbed: ``success_rate_climbing``), and both on every evaluation seed given: with 100 episodes a
success rate carries about +-5 points of noise, and a policy chosen on one seed must hold on the
others. ``benchmarks/blind_goal.py`` runs the evaluations and prints this verdict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable

FLAT_SUCCESS = 0.95
FLAT_VX_ERROR = 0.1  # [m/s]
STAIRS_SUCCESS = 0.60
FLAT_SPEEDS = (0.35, 0.45, 0.55)  # [m/s]
STAIRS_HEIGHT = (0.10, 0.17)  # [m]
WALK_SUCCESS = 0.95
WALK_VX_ERROR = 0.15  # [m/s] at 0.45 m/s: on average at two-thirds of the command or better
# Success rates arrive as float32 fractions (95 of 100 episodes reads 0.949999988): compare with slack.
_SLACK = 1e-6


def reaches(rate: float, line: float) -> bool:
    """Whether a success rate reaches ``line``, with slack for float32 (95 of 100 episodes reaches 0.95)."""
    return rate >= line - _SLACK


def success_of(summary: dict[str, Any]) -> float:
    """An evaluation's success: its climbing success where it has stairs up, else its success rate."""
    return float(summary.get("success_rate_climbing", summary["success_rate"]))


def walks(success_rate: float, vx_error: float | None) -> bool:
    """Whether a flat-ground evaluation at 0.45 m/s shows a walking policy (``benchmarks/time_to_walk.py``):
    success >= WALK_SUCCESS *and* a tracking error <= WALK_VX_ERROR. Success alone passes a policy that
    stands still: it never falls (its error is the whole command)."""
    return reaches(success_rate, WALK_SUCCESS) and vx_error is not None and vx_error <= WALK_VX_ERROR


@dataclass
class GoalVerdict:
    """Per evaluation: ``flat[(speed, seed)] = (success, vx_error)``, ``stairs[seed] = climbing success``."""

    flat: dict[tuple[float, int], tuple[float, float]] = field(default_factory=dict)
    stairs: dict[int, float] = field(default_factory=dict)

    @property
    def flat_met(self) -> bool:
        """Every flat evaluation over the line, and every seed evaluated at each of FLAT_SPEEDS."""
        return (
            bool(self.flat)
            and not self.speeds_missing()
            and all(reaches(s, FLAT_SUCCESS) and e < FLAT_VX_ERROR for s, e in self.flat.values())
        )

    def speeds_missing(self) -> dict[int, list[float]]:
        """{seed: goal speeds not evaluated on that seed} for the flat seeds that lack some."""
        seeds = sorted({seed for _, seed in self.flat})
        missing = {seed: [v for v in FLAT_SPEEDS if (v, seed) not in self.flat] for seed in seeds}
        return {seed: vs for seed, vs in missing.items() if vs}

    @property
    def stairs_met(self) -> bool:
        return bool(self.stairs) and all(reaches(s, STAIRS_SUCCESS) for s in self.stairs.values())

    @property
    def met(self) -> bool:
        return self.flat_met and self.stairs_met

    def misses(self) -> list[str]:
        """Each evaluation below its line, in words (empty when the goal is met)."""
        out = [
            f"flat {v:.2f} m/s seed {seed}: {100 * s:.0f}% (error {e:.3f} m/s)"
            for (v, seed), (s, e) in sorted(self.flat.items())
            if not reaches(s, FLAT_SUCCESS) or e >= FLAT_VX_ERROR
        ]
        out += [
            f"stairs seed {seed}: {100 * s:.0f}%"
            for seed, s in sorted(self.stairs.items())
            if not reaches(s, STAIRS_SUCCESS)
        ]
        out += [
            f"flat seed {seed}: {', '.join(f'{v:.2f}' for v in vs)} m/s not evaluated"
            for seed, vs in self.speeds_missing().items()
        ]
        if not self.flat:
            out.append("no flat-ground evaluation")
        if not self.stairs:
            out.append("no stairs evaluation")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "met": self.met,
            "flat_met": self.flat_met,
            "stairs_met": self.stairs_met,
            "flat": [
                {"command": v, "seed": seed, "success_rate": s, "vx_error": e}
                for (v, seed), (s, e) in sorted(self.flat.items())
            ],
            "stairs": [{"seed": seed, "success_rate_climbing": s} for seed, s in sorted(self.stairs.items())],
            "misses": self.misses(),
        }


def goal_verdict(summaries: Iterable[dict[str, Any]]) -> GoalVerdict:
    """The verdict over one policy's evaluation summaries: those with a fixed command on flat ground
    count as flat ground, those on the stairs preset (up and down, 10-17 cm) as stairs. Any other
    summary, or two for the same speed and seed, is a ``ValueError``: it belongs to neither line, or
    one of the two would be dropped unseen."""
    verdict = GoalVerdict()
    for row in summaries:
        settings, terrain = row.get("settings", {}), row.get("terrain", {})
        seed, where = settings.get("seed"), f"evaluation of {row.get('checkpoint')!r}"
        if terrain.get("name") == "stairs":
            risers = tuple(round(float(h), 3) for h in terrain.get("step_height", ()))
            if risers != STAIRS_HEIGHT:
                raise ValueError(f"{where}: stairs with risers {risers} m; the goal's are {STAIRS_HEIGHT} m")
            if set(terrain.get("mix", {})) != {"stairs_up", "stairs_down"}:
                raise ValueError(
                    f"{where}: stairs kinds {sorted(terrain.get('mix', {}))}; the goal's evaluation "
                    "has both stairs_up and stairs_down"
                )
            if seed in verdict.stairs:
                raise ValueError(f"{where}: a second stairs evaluation on seed {seed}")
            verdict.stairs[seed] = success_of(row)
        elif settings.get("command") is not None and set(terrain.get("mix", {})) == {"flat"}:
            key = (round(float(settings["command"][0]), 2), seed)
            if key in verdict.flat:
                raise ValueError(f"{where}: a second flat-ground evaluation at {key[0]} m/s on seed {seed}")
            verdict.flat[key] = (float(row["success_rate"]), float(row["vx_error"]))
        else:
            raise ValueError(
                f"{where} (terrain {terrain}, command {settings.get('command')}) is neither "
                "fixed-command flat ground nor the stairs preset"
            )
    return verdict
