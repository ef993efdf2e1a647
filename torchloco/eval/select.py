"""Choose which of a run's newest kept checkpoints it exports, by a screen (the ``select:`` node).

Neighbouring checkpoints of one run can differ by tens of points (docs/blind.md#stairs-on-a-gpu), so a
recipe whose result is its final policy reports one draw from that spread. With ``select`` set, the
run ends by evaluating its newest ``last`` checkpoints on the screen's tests (one evaluation seed, which
the reported evaluations should not use) and exports the best: of the checkpoints whose every ``floor``
test reaches ``line`` with a tracking error under ``vx_error_line`` (the blind goal's flat line,
:mod:`torchloco.eval.goal`), the one with the highest ``score`` test; when none reaches the line, the one
whose lowest ``floor`` success is highest. Ties go to the later checkpoint. A test's success is its
climbing success where it has stairs up, else its success rate (:func:`~torchloco.eval.goal.success_of`).

The screen is written to ``<run_dir>/select.json`` (atomically), and the run's summary names the
chosen checkpoint (``export_selected``), so the choice is part of the recipe and says so.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from torchloco.configutil import dataclass_from, to_container, write_json
from torchloco.eval.goal import reaches, success_of

__all__ = ["SelectConfig", "select_config", "screen", "choose"]


@dataclass
class SelectConfig:
    """The ``select:`` node (``conf/select/goal.yaml``)."""

    last: int = 6
    """The newest kept checkpoints screened (the final one included)."""
    seed: int = 100
    """Evaluation seed of the screen; report the chosen policy on other seeds."""
    episodes: int = 100
    """Finished episodes per evaluation."""
    num_envs: int | None = None
    """Robots at once in an evaluation; ``None``: ``min(episodes, 128)``."""
    tests: dict[str, dict] = field(default_factory=dict)
    """Test name -> ``terrain`` (a name in ``terrains``) and ``eval`` restrictions (``kinds``,
    ``stair_height``, ``command``)."""
    terrains: dict[str, dict] = field(default_factory=dict)
    """Terrain name -> ``TerrainConfig`` fields (composed from ``conf/terrain``)."""
    floor: list[str] = field(default_factory=list)
    """Tests whose success must reach ``line``."""
    line: float = 0.95
    """The floor tests' success line."""
    vx_error_line: float | None = 0.1
    """The floor tests' tracking error must stay under this [m/s] (a robot that stands still never falls);
    ``None``: not checked."""
    score: str | None = None
    """The test whose success ranks the checkpoints that reach the line."""

    def __post_init__(self) -> None:
        if not isinstance(self.last, int) or isinstance(self.last, bool) or self.last < 1:
            raise ValueError(f"select.last = {self.last!r}; expected an integer >= 1 (checkpoints screened)")
        if not isinstance(self.episodes, int) or self.episodes < 1:
            raise ValueError(f"select.episodes = {self.episodes!r}; expected an integer >= 1")
        if not self.tests:
            raise ValueError(
                "select.tests is empty; expected tests, e.g. {flat0.55: {terrain: flat, command: [0.55, 0]}}"
            )
        for name, test in self.tests.items():
            terrain = (test or {}).get("terrain")
            if terrain not in self.terrains:
                raise ValueError(
                    f"select.tests.{name}.terrain = {terrain!r}; expected one of select.terrains {sorted(self.terrains)}"
                )
        self.floor = [str(t) for t in ([self.floor] if isinstance(self.floor, str) else self.floor)]
        unknown = [t for t in [*self.floor, *([self.score] if self.score is not None else [])] if t not in self.tests]
        if unknown or not (self.floor or self.score):
            raise ValueError(
                f"select.floor = {self.floor}, select.score = {self.score!r}: expected names of select.tests "
                f"{sorted(self.tests)} (at least one of the two)"
            )
        if not 0.0 < float(self.line) <= 1.0:
            raise ValueError(f"select.line = {self.line}; expected a success rate in (0, 1]")
        if self.vx_error_line is not None and not float(self.vx_error_line) > 0:
            raise ValueError(
                f"select.vx_error_line = {self.vx_error_line}; expected a tracking error > 0 [m/s] or null"
            )


def select_config(node: Any) -> SelectConfig | None:
    """The ``select:`` node as a :class:`SelectConfig` (``None``: no selection)."""
    return None if node is None else dataclass_from(SelectConfig, to_container(node), "select")


def _eval_cfg(checkpoint: Path, base_env: dict, model: Any, device: Any, sc: SelectConfig, test: str) -> dict:
    """The evaluation of ``checkpoint`` on screen test ``test``."""
    from torchloco.eval.config import eval_stage_config

    env = copy.deepcopy(base_env)
    env["terrain"] = copy.deepcopy(sc.terrains[sc.tests[test]["terrain"]])
    restrictions = {k: v for k, v in sc.tests[test].items() if k != "terrain"}
    return eval_stage_config(
        str(checkpoint), env, seed=sc.seed, device=device, model=model, episodes=sc.episodes, num_envs=sc.num_envs,
        terrain_name=test, **restrictions,
    )  # fmt: skip


def screen(
    checkpoints: list[Path],
    base_env: dict,
    model: Any,
    device: Any,
    sc: SelectConfig,
    say: Callable[[str], None],
) -> list[dict]:
    """Evaluate the newest ``sc.last`` of ``checkpoints`` (oldest first) on every test; one row each."""
    from torchloco.eval.run import run as eval_fn

    rows = []
    for ckpt in checkpoints[-sc.last :]:
        summaries = {test: eval_fn(_eval_cfg(ckpt, base_env, model, device, sc, test)) for test in sc.tests}
        success = {test: success_of(s) for test, s in summaries.items()}
        vx_error = {test: float(s["vx_error"]) for test, s in summaries.items() if s.get("vx_error") is not None}
        rows.append({"checkpoint": str(ckpt), "success": success, "vx_error": vx_error})
        say(f"screen {Path(ckpt).name}: " + ", ".join(f"{t} {100 * v:.0f}%" for t, v in success.items()))
    return rows


def _passes(row: dict, test: str, sc: SelectConfig) -> bool:
    error = row.get("vx_error", {}).get(test)
    tracks = sc.vx_error_line is None or (error is not None and error < sc.vx_error_line)
    return reaches(row["success"][test], sc.line) and tracks


def _rank(row: dict, sc: SelectConfig) -> tuple[bool, float]:
    passed = all(_passes(row, t, sc) for t in sc.floor)
    floor = min((row["success"][t] for t in sc.floor), default=1.0)
    return passed, (row["success"][sc.score] if passed and sc.score is not None else floor)


def choose(rows: list[dict], sc: SelectConfig) -> dict:
    """The chosen row (see the module's rule); ``rows`` oldest first, so ties go to the later."""
    if not rows:
        raise ValueError("select: no checkpoint to choose from")
    return max(reversed(rows), key=lambda r: _rank(r, sc))


def write_screen(path: Path, rows: list[dict], chosen: dict, sc: SelectConfig) -> Path:
    """``select.json``: the rule's settings, every row and the choice; written whole or not at all."""

    value = {
        "rule": {
            "floor": sc.floor,
            "line": sc.line,
            "vx_error_line": sc.vx_error_line,
            "score": sc.score,
            "seed": sc.seed,
            "episodes": sc.episodes,
        },
        "rows": rows,
        "chosen": chosen["checkpoint"],
    }
    return write_json(path, value)
