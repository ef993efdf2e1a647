"""Table I of the paper as one recipe: the lookahead-distance sweep, ``run(cfg) -> dict`` (stage ``table1``).

    python recipes/table1.py +experiment=table1                  # the paper's setting, one GPU
    python recipes/table1.py train.init_from=PATH table1.distances=[0.05,0.15]

For each distance ``d`` in ``table1.distances`` and seed in ``table1.train_seeds`` the PPO trainer
(:func:`torchloco.trainers.ppo.run`, stage ``lookahead``) trains a lookahead policy with ``env.lookahead = d``
from the blind policy ``table1.blind`` (by default ``train.init_from``), every run under the same
``train:`` budget (``max_frames``, ``max_total_minutes``). The blind policy itself is the 0 cm row.
Every policy is then evaluated (:func:`torchloco.eval.run.run`, deterministic actions, curriculum off)
on each test terrain of ``table1.tests`` (stairs 10-17 cm up and down and the mixed terrain by default)
for ``table1.episodes`` episodes with each seed of ``table1.eval_seeds``, a lookahead policy with the
env's lookahead at its own distance.

Table I's columns, per row and test terrain, as the mean and the spread (standard deviation, min, max)
over the seeds' evaluations: **success rate** (the episode lasted 99% of its steps without a fall),
**time to fall** (steps survived over the episode length, 1 without a fall), **distance** [m] walked
along the heading, **smoothness** (mean change of joint torque per step, summed over the joints [N m]).
Written to ``table1.out_dir``: ``table1.json``, ``table1.md`` (the paper's numbers beside ours) and
``table1.png``.

Everything already done there is reused: a run whose last checkpoint has reached the budget is not
trained again, an unfinished one resumes from its last checkpoint (``train.resume``), and an evaluation
whose JSON (``eval/<row>_<test>_seed<k>.json``) names the same policy and settings is read back. A
training segment that stops at ``train.max_minutes`` (a short GPU slice) ends the call before any
evaluation: call again to continue.
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from torchloco.configutil import cfg_get, dataclass_from, strict_json, to_container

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
    tests: dict[str, dict] = field(default_factory=lambda: {
        "stairs": {"kinds": ["stairs_up", "stairs_down"], "stair_height": [0.10, 0.17]}, "mixed": {}})
    """Test terrain name -> ``eval`` restrictions (``kinds``, ``stair_height``, ``command``); the terrain is ``terrains[name]``."""
    terrains: dict[str, dict] = field(default_factory=dict)
    """Test terrain name -> ``TerrainConfig`` fields (composed from ``conf/terrain``)."""
    out_dir: str = "runs/table1"
    """Where runs, evaluations and the table go; a later call with the same folder reuses them."""
    figure: bool = True
    """Draw ``table1.png`` (needs matplotlib)."""

    def __post_init__(self) -> None:
        if not self.blind:
            raise ValueError("table1.blind is not set: pass train.init_from=PATH (the blind policy: a blind checkpoint, "
                             "its export or pretrained:NAME) or table1.blind=PATH")
        self.blind = str(self.blind)
        self.distances = [float(d) for d in ([self.distances] if isinstance(self.distances, (int, float)) else self.distances)]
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
            raise ValueError("table1.tests is empty; expected test terrains, e.g. {stairs: {kinds: [stairs_up, stairs_down]}}")
        missing = [t for t in self.tests if t not in self.terrains]
        if missing:
            raise ValueError(f"table1.tests {missing} have no terrain: add table1.terrains.NAME (e.g. "
                             f"+terrain@table1.terrains.NAME=stairs); terrains given: {sorted(self.terrains)}")
        self.tests = {k: dict(v or {}) for k, v in self.tests.items()}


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


# ----------------------------------------------------------------------------------------------
# training
# ----------------------------------------------------------------------------------------------
def last_checkpoint(run_dir: Path) -> Path | None:
    """The run's checkpoint with the most frames (``checkpoints/ckpt_<frames>.pt``), if any."""
    found = sorted((run_dir / "checkpoints").glob("ckpt_*.pt"))
    return found[-1] if found else None


def training_state(ckpt: Path, train: dict) -> dict[str, Any]:
    """Frames and minutes of the run at ``ckpt`` and whether it has used the budget of ``train``."""
    from torchloco.checkpoint import load_checkpoint

    state = load_checkpoint(ckpt)
    frames, seconds = int(state["frames"]), state.get("train_seconds")
    total = train.get("max_total_minutes")
    done = frames >= int(train["max_frames"]) or bool(total and seconds is not None and seconds >= 60.0 * float(total))
    return {"checkpoint": str(ckpt), "frames": frames, "minutes": None if seconds is None else seconds / 60.0,
            "finished": done, "init_from": state.get("init_from")}


def train_config_for(base: dict, row: Row, tc: Table1Config, resume: Path | None) -> dict:
    """The lookahead stage's config of ``row``: ``base`` (the sweep's training config) at the row's
    distance and seed, from the blind policy, in the row's own folder."""
    cfg = copy.deepcopy(base)
    run_dir = Path(tc.out_dir) / "train" / row.run_name
    cfg.update(stage="lookahead", seed=row.train_seed, run_dir=str(run_dir))
    cfg["env"].update(lookahead=row.distance, seed=row.train_seed)
    cfg["train"].update(init_from=tc.blind, resume=str(resume) if resume else None)
    return cfg


def train_row(base: dict, row: Row, tc: Table1Config, log: Callable[[str], None],
              train_fn: Callable[[dict], dict] | None = None) -> tuple[bool, bool]:
    """Train (or resume, or reuse) the lookahead run of ``row``; fills ``row.policy`` and ``row.training``.
    Returns ``(finished, trained)``: whether the run has used its budget (False: a segment ended at
    ``train.max_minutes``) and whether this call trained it."""
    run_dir = Path(tc.out_dir) / "train" / row.run_name
    last = last_checkpoint(run_dir)
    if last is not None:
        row.training = training_state(last, base["train"])
        if row.training["finished"]:
            row.policy = str(last)
            log(f"{row.run_name}: trained ({row.training['frames']:,} frames), reused")
            return True, False
        log(f"{row.run_name}: resuming from {last.name} ({row.training['frames']:,} frames)")
    else:
        log(f"{row.run_name}: training from {tc.blind} at d = {row.distance} m")
    if train_fn is None:
        from torchloco.trainers.ppo import run as train_fn
    summary = train_fn(train_config_for(base, row, tc, last))
    row.training = training_state(Path(summary["checkpoint"]), base["train"])
    row.policy = summary["checkpoint"]
    finished = summary["stopped_by"] in FINISHED or row.training["finished"]
    log(f"{row.run_name}: {summary['frames']:,} frames, stopped by {summary['stopped_by']}"
        + ("" if finished else " (the run goes on at the next call)"))
    return finished, True


# ----------------------------------------------------------------------------------------------
# evaluation
# ----------------------------------------------------------------------------------------------
def eval_path(tc: Table1Config, row: Row, test: str, seed: int) -> Path:
    return Path(tc.out_dir) / "eval" / f"{row.run_name}_{test}_seed{seed}.json"


def eval_key(eval_cfg: dict, row: Row, test: str) -> dict[str, Any]:
    """What an evaluation's JSON must record to be reused: the policy and every setting that changes the
    result (the device is left out: a table finished on a CPU reuses the GPU's evaluations)."""
    config = {"seed": eval_cfg["seed"], "eval": eval_cfg["eval"],
              "env": {k: v for k, v in eval_cfg["env"].items() if k != "device"}}
    return {"row": row.name, "distance": row.distance, "train_seed": row.train_seed, "policy": row.policy, "test": test,
            "config": strict_json(config)}


def eval_config_for(base_env: dict, model: Any, device: Any, tc: Table1Config, row: Row, test: str, seed: int) -> dict:
    """The eval stage's config (:func:`torchloco.eval.run.run`) of ``row`` on test terrain ``test``."""
    env = copy.deepcopy(base_env)
    env["terrain"] = copy.deepcopy(tc.terrains[test])
    env["seed"] = seed
    if row.distance is not None:  # a lookahead policy reads h_{t+dt} at its own distance
        env["lookahead"] = row.distance
    ev = {"checkpoint": row.policy, "episodes": tc.episodes, "num_envs": tc.num_envs, "terrain_name": test,
          **copy.deepcopy(tc.tests[test])}
    return {"stage": "eval", "seed": seed, "device": device, "model": model, "env": env, "eval": ev}


def evaluate_row(base_env: dict, model: Any, device: Any, tc: Table1Config, row: Row, log: Callable[[str], None],
                 eval_fn: Callable[[dict], dict] | None = None, run_missing: bool = True,
                 ) -> tuple[dict[str, list[dict]], int, int]:
    """Every evaluation of ``row`` (test terrain x seed), read back where done, else run (or, without
    ``run_missing``, left out); returns ``({test: [summary]}, new, reused)``."""
    out: dict[str, list[dict]] = {}
    new = reused = 0
    for test in tc.tests:
        for seed in tc.eval_seeds:
            path = eval_path(tc, row, test, seed)
            ecfg = eval_config_for(base_env, model, device, tc, row, test, seed)
            key = eval_key(ecfg, row, test)
            summary = _read_json(path)
            if summary is not None and summary.get("table1") == key:
                reused += 1
            elif not run_missing:
                continue
            else:
                if eval_fn is None:
                    from torchloco.eval.run import run as eval_fn
                log(f"{row.run_name}: evaluating on {test}, seed {seed} ({tc.episodes} episodes)")
                summary = {**eval_fn(ecfg), "table1": key}
                _write_json(path, summary)
                new += 1
            out.setdefault(test, []).append(summary)
    return out, new, reused


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_json(path: Path, value: Any) -> None:
    """Write atomically: an interrupted call leaves no half-written evaluation to be reused."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(strict_json(value), indent=2, default=str))
    os.replace(tmp, path)




# ----------------------------------------------------------------------------------------------
# the table
# ----------------------------------------------------------------------------------------------
def spread(values: list[float]) -> dict[str, Any]:
    """Mean, standard deviation (with n - 1; 0 for one value), min, max and the values themselves."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0, "values": []}
    n = len(vals)
    mean = sum(vals) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in vals) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "std": std, "min": min(vals), "max": max(vals), "n": n, "values": vals}


def aggregate(evaluations: list[dict]) -> dict[str, dict[str, Any]]:
    """Each metric over ``evaluations`` (the summaries of one row on one test terrain)."""
    out = {m: spread([e.get(m) for e in evaluations]) for m in METRICS}
    for m in EXTRA_METRICS:
        if any(m in e for e in evaluations):
            out[m] = spread([e.get(m) for e in evaluations])
    out["episodes"] = sum(int(e.get("episodes", 0)) for e in evaluations)
    return out


def merge_rows(rows: list[Row], results: dict[str, dict[str, list[dict]]], tc: Table1Config) -> list[dict[str, Any]]:
    """One entry per distance: the training seeds of a distance are pooled (their evaluations together)."""
    out = []
    for cm in sorted({r.cm for r in rows}):
        mine = [r for r in rows if r.cm == cm]
        per_test = {}
        for test in tc.tests:
            evals = [e for r in mine for e in results.get(r.run_name, {}).get(test, [])]
            if evals:
                per_test[test] = aggregate(evals)
        out.append({"lookahead_cm": cm, "name": mine[0].name, "policies": [r.policy for r in mine],
                    "training": [r.training for r in mine if r.training is not None],
                    "results": per_test, "paper": PAPER.get(cm)})
    return out


def _cell(stat: dict[str, Any] | None, scale: float = 1.0, digits: int = 2) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    return f"{scale * stat['mean']:.{digits}f} ± {scale * stat['std']:.{digits}f}"


def _paper(cm: int, metric: str) -> str:
    p = PAPER.get(cm)
    if p is None:
        return "—"
    return f"{100 * p[metric]:.0f}" if metric == "success_rate" else f"{p[metric]:.2f}"


def test_description(tc: Table1Config, test: str) -> str:
    r = tc.tests[test]
    kinds = r.get("kinds") or list(tc.terrains[test].get("mix", {}))
    text = ", ".join(kinds)
    if r.get("stair_height"):
        lo, hi = r["stair_height"]
        text += f"; risers {lo:.2f}-{hi:.2f} m"
    return text


def markdown(table: dict[str, Any], tc: Table1Config) -> str:
    """Table I as markdown: one section per test terrain, our mean ± std beside the paper's number."""
    s = table["settings"]
    budget = f"{s['max_frames']:,} frames" + (f" or {s['max_total_minutes']} minutes" if s.get("max_total_minutes") else "")
    lines = [
        "# Table I: the lookahead distance",
        "",
        f"The blind policy `{tc.blind}` is the 0 cm row; every lookahead policy started from it "
        f"(actor: {s['start']}) and trained for {budget} (training seeds {tc.train_seeds}). Each policy was evaluated "
        f"with deterministic actions over {tc.episodes} episodes per seed, seeds {tc.eval_seeds}; a cell is the mean ± "
        "standard deviation over those evaluations. *paper*: Table I of Loquercio et al. 2023 (its own simulator and "
        "test terrain). Success: the episode lasted 99% of its steps without a fall; time to fall: the share of the "
        "episode survived (1 without a fall); distance: walked along the heading [m]; smoothness: mean change of "
        "joint torque per step, summed over the joints [N m] (lower is smoother; the paper does not give its unit).",
        "",
    ]
    for test in tc.tests:
        lines += [f"## {test} ({test_description(tc, test)})", "",
                  "| lookahead | success [%] | paper | time to fall | paper | distance [m] | paper | smoothness | paper |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in table["rows"]:
            res = r["results"].get(test, {})
            label = f"{r['lookahead_cm']} cm" + (" (blind)" if r["lookahead_cm"] == 0 else "")
            cells = [label]
            for m, scale, digits in (("success_rate", 100.0, 1), ("time_to_fall", 1.0, 3), ("distance", 1.0, 2),
                                     ("smoothness", 1.0, 2)):
                cells += [_cell(res.get(m), scale, digits), _paper(r["lookahead_cm"], m)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if table["missing"]:
        lines += ["Not yet done: " + ", ".join(table["missing"]) + " (call the recipe again).", ""]
    return "\n".join(lines)


def figure(table: dict[str, Any], tc: Table1Config, path: Path) -> Path:
    """The four columns against the lookahead distance: one line per test terrain (error bars: std over
    seeds), the paper's numbers dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("success_rate", "success [%]", 100.0), ("time_to_fall", "time to fall", 1.0),
              ("distance", "distance [m]", 1.0), ("smoothness", "smoothness [N m]", 1.0))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.2))
    for ax, (metric, label, scale) in zip(axes, panels):
        for i, test in enumerate(tc.tests):
            pts = [(r["lookahead_cm"], r["results"][test][metric]) for r in table["rows"]
                   if test in r["results"] and r["results"][test][metric]["mean"] is not None]
            if pts:
                x = [p[0] for p in pts]
                y = [scale * p[1]["mean"] for p in pts]
                e = [scale * p[1]["std"] for p in pts]
                ax.errorbar(x, y, yerr=e, fmt="o-", ms=4, capsize=3, color=f"C{i}", label=test)
        paper = sorted(PAPER.items())
        ax.plot([cm for cm, _ in paper], [scale * v[metric] for _, v in paper], "x--", color="0.45", label="paper")
        ax.set_xlabel("lookahead [cm]")
        ax.set_title(label, fontsize=10)
        ax.set_xticks(sorted({0, *PAPER, *(r["lookahead_cm"] for r in table["rows"])}))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Table I: {tc.episodes} episodes x seeds {tc.eval_seeds} per point", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_outputs(rows: list[Row], results: dict[str, dict[str, list[dict]]], tc: Table1Config, settings: dict,
                  missing: list[str], log: Callable[[str], None]) -> dict[str, Any]:
    """``table1.json``, ``table1.md`` and ``table1.png`` in ``out_dir`` from what is done so far."""
    out = Path(tc.out_dir)
    table = {"settings": settings, "rows": merge_rows(rows, results, tc), "paper": {str(k): v for k, v in PAPER.items()},
             "complete": not missing, "missing": missing}
    paths = {"json": out / "table1.json", "markdown": out / "table1.md", "figure": None}
    _write_json(paths["json"], table)
    paths["markdown"].write_text(markdown(table, tc))
    if tc.figure:
        try:
            paths["figure"] = figure(table, tc, out / "table1.png")
        except ImportError as err:  # the table does not need the figure
            log(f"no figure: {err} (pip install -e '.[figures]')")
    return {"table": table, **{k: str(v) if v else None for k, v in paths.items()}}


# ----------------------------------------------------------------------------------------------
# the stage
# ----------------------------------------------------------------------------------------------
def _log(text: str) -> None:
    print(f"[table1] {text}", file=sys.stderr, flush=True)


def base_training_config(cfg: Any) -> dict:
    """The lookahead stage's config shared by every run: ``seed``, ``device``, ``model``, ``algo``, ``env``,
    ``train`` of ``cfg``, resolved (``run_dir`` is the sweep's, per run)."""
    out = {k: to_container(cfg_get(cfg, k)) for k in ("model", "algo", "env", "train")}
    missing = [k for k, v in out.items() if v is None]
    if missing:
        raise ValueError(f"the table1 config lacks {missing}: compose it with +stage=table1 or +experiment=table1")
    out["seed"] = int(cfg_get(cfg, "seed", 0) or 0)
    out["device"] = cfg_get(cfg, "device", "auto")
    return out


def run(cfg: Any, train_fn: Callable[[dict], dict] | None = None, eval_fn: Callable[[dict], dict] | None = None,
        log: Callable[[str], None] = _log) -> dict[str, Any]:
    """Train what is missing, evaluate what is missing, write the table; returns the summary."""
    from torchloco.trainers.ppo import check_blind_actor_fits, load_blind_policy, train_config

    base = base_training_config(cfg)
    node = dict(to_container(cfg_get(cfg, "table1")) or {})
    node.setdefault("blind", base["train"].get("init_from"))
    tc = table1_config(node)
    tcfg = train_config(base["train"])  # a bad train: node fails here, before anything runs
    check_distances(tc.distances)
    blind = load_blind_policy(tc.blind)  # not a blind policy: refused before any training
    if tc.distances and tcfg.init_actor_from_blind:
        check_blind_actor_fits(blind, base["model"], tc.blind)
    rows = plan(tc)
    settings = {"blind": tc.blind, "distances": tc.distances, "train_seeds": tc.train_seeds, "eval_seeds": tc.eval_seeds,
                "episodes": tc.episodes, "tests": {t: {"terrain": tc.terrains[t], **tc.tests[t]} for t in tc.tests},
                "max_frames": int(tcfg.max_frames), "max_total_minutes": tcfg.max_total_minutes,
                "start": "the blind actor, gamma_ahead weights at zero" if tcfg.init_actor_from_blind else "fresh",
                "lookahead_actor_hidden": (base["model"] or {}).get("lookahead_actor_hidden")}
    trained, unfinished = [], None
    for row in rows:
        if row.distance is None:
            row.policy = tc.blind
            continue
        done, now = train_row(base, row, tc, log, train_fn)
        if now:
            trained.append(row.run_name)
        if not done:
            unfinished = row
            break
    # with a run unfinished the time slice is spent: the table shows what was evaluated before
    results: dict[str, dict[str, list[dict]]] = {}
    new = reused = 0
    for row in rows:
        if row.policy is not None:
            results[row.run_name], n, r = evaluate_row(base["env"], base["model"], base["device"], tc, row, log, eval_fn,
                                                       run_missing=unfinished is None)
            new, reused = new + n, reused + r
    missing = [f"{r.run_name} on {t}" for r in rows for t in tc.tests
               if len(results.get(r.run_name, {}).get(t, [])) < len(tc.eval_seeds)]
    written = write_outputs(rows, results, tc, settings, missing, log)
    summary = {"stage": "table1", "complete": not missing, "out_dir": tc.out_dir,
               "rows": [r.run_name for r in rows], "trained": trained, "evaluations": new, "evaluations_reused": reused,
               "missing": missing, "json": written["json"], "markdown": written["markdown"], "figure": written["figure"]}
    if unfinished is not None:
        summary["unfinished"] = {"run": unfinished.run_name, **(unfinished.training or {})}
        log(f"{unfinished.run_name} has not used its budget yet: call again to go on")
    return summary
