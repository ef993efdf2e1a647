"""What Table I is made of (:mod:`torchloco.eval.table1`): the ``table1:`` settings, the paper's numbers and
the rows (the blind policy, then one lookahead run per distance and training seed)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

from torchloco.configutil import dataclass_from

METRICS = ("success_rate", "time_to_fall", "distance", "smoothness")
"""Table I's columns, as :func:`torchloco.eval.run.run` names them."""
EXTRA_METRICS = ("success_rate_climbing", "vx_error", "energy", "fall_rate")
"""Also aggregated into the JSON where an evaluation reports them."""
PAPER: dict[int, dict[str, float]] = {
    0: {"success_rate": 0.58, "time_to_fall": 0.83, "distance": 4.11, "smoothness": 34.19},
    5: {"success_rate": 0.64, "time_to_fall": 0.88, "distance": 4.67, "smoothness": 44.30},
    15: {"success_rate": 0.75, "time_to_fall": 0.95, "distance": 4.73, "smoothness": 30.77},
    25: {"success_rate": 0.74, "time_to_fall": 0.96, "distance": 4.96, "smoothness": 37.19},
    35: {"success_rate": 0.74, "time_to_fall": 0.94, "distance": 4.66, "smoothness": 31.43},
}
"""Table I of Loquercio et al. 2023, by lookahead [cm] (simulation, ground-truth terrain ahead)."""
FINISHED = ("max_frames", "max_total_minutes")
"""``stopped_by`` values of a run that has used its budget (``max_minutes`` only ends a segment)."""


@dataclass
class Table1Config:
    """The ``table1:`` node (``conf/table1/default.yaml``)."""

    blind: str | None = None
    """The blind policy: the 0 cm row and the start of every lookahead run (checkpoint, export, pretrained:NAME)."""
    distances: list[float] = field(default_factory=lambda: [0.05, 0.15, 0.25, 0.35])
    """[m] ``env.lookahead`` of each lookahead row."""
    blind_row: bool = True
    """Evaluate the blind policy as the 0 cm row."""
    train_seeds: list[int] = field(default_factory=lambda: [0])
    """One lookahead run per distance and seed."""
    eval_seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    """Every policy is evaluated on every test terrain with each seed."""
    episodes: int = 100
    """Finished episodes per evaluation."""
    num_envs: int | None = None
    """Robots at once in an evaluation (``eval.num_envs``)."""
    tests: dict[str, dict] = field(
        default_factory=lambda: {
            "stairs": {"kinds": ["stairs_up", "stairs_down"], "stair_height": [0.10, 0.17]},
            "mixed": {},
            "flat": {"command": [0.45, 0.0], "paper": False},
        }
    )
    """Test terrain name -> ``eval`` restrictions (``kinds``, ``stair_height``, ``command``) and ``paper`` (whether
    the paper's numbers are shown beside this terrain's; default true); the terrain is ``terrains[name]``."""
    terrains: dict[str, dict] = field(default_factory=dict)
    """Test terrain name -> ``TerrainConfig`` fields (composed from ``conf/terrain``)."""
    out_dir: str = "runs/table1"
    """Where runs, evaluations and the table go; a later call with the same folder reuses them."""
    figure: bool = True
    """Draw ``table1.png`` (needs matplotlib)."""
    evaluate: bool = True
    """Run the evaluations that are missing; false: train only (a GPU slice trains, a later call on any machine
    evaluates), and the table shows what was evaluated before."""

    def __post_init__(self) -> None:
        if not self.blind:
            raise ValueError(
                "table1.blind is not set: pass train.init_from=PATH (the blind policy: a blind checkpoint, "
                "its export or pretrained:NAME) or table1.blind=PATH"
            )
        self.blind = str(self.blind)
        self.distances = [
            float(d) for d in ([self.distances] if isinstance(self.distances, (int, float)) else self.distances)
        ]
        if not self.distances and not self.blind_row:
            raise ValueError("table1.distances is empty and table1.blind_row is false: nothing to tabulate")
        if len({_cm(d) for d in self.distances}) != len(self.distances):
            raise ValueError(f"table1.distances = {self.distances}: two distances round to the same centimetre")
        for name in ("train_seeds", "eval_seeds"):
            seeds = getattr(self, name)
            if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
                raise ValueError(f"table1.{name} = {seeds!r}; expected a non-empty list of integers")
            if len(set(seeds)) != len(seeds):
                raise ValueError(f"table1.{name} = {seeds}; a seed twice would count one evaluation twice")
        if not isinstance(self.episodes, int) or isinstance(self.episodes, bool) or self.episodes < 1:
            raise ValueError(f"table1.episodes = {self.episodes!r}; expected an integer >= 1")
        if not self.tests:
            raise ValueError(
                "table1.tests is empty; expected test terrains, e.g. {stairs: {kinds: [stairs_up, stairs_down]}}"
            )
        missing = [t for t in self.tests if t not in self.terrains]
        if missing:
            raise ValueError(
                f"table1.tests {missing} have no terrain: add table1.terrains.NAME (e.g. "
                f"+terrain@table1.terrains.NAME=stairs); terrains given: {sorted(self.terrains)}"
            )
        if not isinstance(self.evaluate, bool):
            raise ValueError(f"table1.evaluate = {self.evaluate!r}; expected true or false")
        self.tests = {k: dict(v or {}) for k, v in self.tests.items()}
        for name, restrictions in self.tests.items():
            shown = restrictions.get("paper", True)
            if not isinstance(shown, bool):
                raise ValueError(f"table1.tests.{name}.paper = {shown!r}; expected true or false")

    @property
    def paper_tests(self) -> list[str]:
        """The test terrains whose sections show the paper's numbers beside ours (``tests.NAME.paper``,
        default true): a flat-ground check has nothing in the paper to compare with."""
        return [name for name, r in self.tests.items() if r.get("paper", True)]

    def restrictions(self, test: str) -> dict:
        """The ``eval`` restrictions of test terrain ``test`` (its ``tests`` entry without ``paper``)."""
        return {k: copy.deepcopy(v) for k, v in self.tests[test].items() if k != "paper"}


def table1_config(node: Any) -> Table1Config:
    """A :class:`Table1Config` from a mapping / OmegaConf node; unknown keys raise, naming them."""
    return dataclass_from(Table1Config, node, "table1 config")


def _cm(d: float) -> int:
    return int(round(100 * float(d)))


@dataclass
class Row:
    """One row of the table: the blind policy (0 cm) or the lookahead policy of one distance and seed."""

    name: str
    """``blind`` or ``lookahead_15cm``."""
    distance: float | None
    """[m] ``env.lookahead`` of a lookahead row; ``None`` for the blind row."""
    train_seed: int | None = None
    policy: str | None = None
    """What is evaluated: the blind source, or the lookahead run's last checkpoint once trained."""
    training: dict[str, Any] | None = None
    """The lookahead run's state (frames, minutes, finished) once its checkpoint exists."""

    @property
    def cm(self) -> int:
        return 0 if self.distance is None else _cm(self.distance)

    @property
    def run_name(self) -> str:
        return self.name if self.train_seed is None else f"{self.name}_seed{self.train_seed}"


def plan(tc: Table1Config) -> list[Row]:
    """The rows of the table: the blind row (if asked for), then every distance x training seed."""
    rows = [Row("blind", None)] if tc.blind_row else []
    for d in sorted(tc.distances):
        rows += [Row(f"lookahead_{_cm(d)}cm", d, s) for s in tc.train_seeds]
    return rows


def check_distances(distances: list[float]) -> None:
    """Raise a ValueError naming the distance when the env cannot measure the terrain that far ahead
    (:class:`~torchloco.envs.EnvConfig`'s own rule), before any training."""
    from torchloco.envs import EnvConfig

    for d in distances:
        try:
            EnvConfig(lookahead=d)
        except ValueError as err:
            raise ValueError(f"table1.distances: {d} m cannot be a lookahead distance ({err})") from err
