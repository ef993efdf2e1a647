"""Table I of the paper as one recipe: the lookahead-distance sweep, ``run(cfg) -> dict`` (stage ``table1``).

    python recipes/table1.py +experiment=table1                  # the paper's setting, one GPU
    python recipes/table1.py train.init_from=PATH table1.distances=[0.05,0.15]

For each distance ``d`` in ``table1.distances`` and seed in ``table1.train_seeds`` the PPO trainer
(:func:`torchloco.trainers.ppo.run`, stage ``lookahead``) trains a lookahead policy with ``env.lookahead = d``
from the blind policy ``table1.blind`` (by default ``train.init_from``), every run under the same
``train:`` budget (``max_frames``, ``max_total_minutes``). The blind policy itself is the 0 cm row.
Every policy is then evaluated (:func:`torchloco.eval.run.run`, deterministic actions, curriculum off)
on each test terrain of ``table1.tests`` (by default stairs 10-17 cm up and down, the mixed terrain, and flat ground at 0.45 m/s)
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
whose JSON (``eval/<row>_<test>_seed<k>.json``) names the same policy and settings is read back. A run
found there trained by another recipe (``train/<row>_seed<k>/table1_run.json``) is refused, naming what differs. A
training segment that stops at ``train.max_minutes`` (a short GPU slice) ends the call before any
evaluation: call again to continue. With ``table1.evaluate=false`` a call only trains (GPU time for the
training, the evaluations on any machine later, from the same folder).

The parts: :mod:`~torchloco.eval.table1_config` (settings, rows, the paper's numbers),
:mod:`~torchloco.eval.table1_runs` (training and evaluating the rows, reuse on disk),
:mod:`~torchloco.eval.table1_report` (aggregates, markdown, figure).
"""

from __future__ import annotations

import sys
from typing import Any, Callable

from torchloco.configutil import cfg_get, to_container
from torchloco.eval.table1_config import check_distances, plan, table1_config
from torchloco.eval.table1_report import write_outputs
from torchloco.eval.table1_runs import evaluate_row, train_row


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


def _start(from_blind: bool, blind: Any, model: dict) -> str:
    """How every lookahead actor of the sweep starts, for the table's header."""
    from torchloco.modules import model_config

    if not from_blind:
        return "fresh"
    theirs = [int(h) for h in model_config(blind.model_cfg).actor_hidden]
    ours = [int(h) for h in model_config(model).lookahead_actor_hidden]
    widened = "" if theirs == ours else f" widened from {theirs} to {ours}"
    return f"the blind actor{widened}, gamma_ahead weights at zero"


def run(
    cfg: Any,
    train_fn: Callable[[dict], dict] | None = None,
    eval_fn: Callable[[dict], dict] | None = None,
    log: Callable[[str], None] = _log,
) -> dict[str, Any]:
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
    settings = {
        "blind": tc.blind,
        "distances": tc.distances,
        "train_seeds": tc.train_seeds,
        "eval_seeds": tc.eval_seeds,
        "episodes": tc.episodes,
        "tests": {t: {"terrain": tc.terrains[t], **tc.tests[t]} for t in tc.tests},
        "max_frames": int(tcfg.max_frames),
        "max_total_minutes": tcfg.max_total_minutes,
        "start": _start(tcfg.init_actor_from_blind, blind, base["model"]),
        "lookahead_actor_hidden": (base["model"] or {}).get("lookahead_actor_hidden"),
    }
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
    run_missing = tc.evaluate and unfinished is None
    for row in rows:
        if row.policy is not None:
            results[row.run_name], n, r = evaluate_row(
                base["env"], base["model"], base["device"], tc, row, log, eval_fn, run_missing=run_missing
            )
            new, reused = new + n, reused + r
    missing = [
        f"{r.run_name} on {t}"
        for r in rows
        for t in tc.tests
        if len(results.get(r.run_name, {}).get(t, [])) < len(tc.eval_seeds)
    ]
    written = write_outputs(rows, results, tc, settings, missing, log)
    summary = {
        "stage": "table1",
        "complete": not missing,
        "out_dir": tc.out_dir,
        "rows": [r.run_name for r in rows],
        "trained": trained,
        "evaluations": new,
        "evaluations_reused": reused,
        "missing": missing,
        "json": written["json"],
        "markdown": written["markdown"],
        "figure": written["figure"],
    }
    if unfinished is not None:
        summary["unfinished"] = {"run": unfinished.run_name, **(unfinished.training or {})}
        log(f"{unfinished.run_name} has not used its budget yet: call again to go on")
    elif missing and not tc.evaluate:
        log(f"table1.evaluate is false: {len(missing)} evaluations left for a later call")
    return summary
