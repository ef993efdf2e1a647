"""The runs behind Table I (:mod:`torchloco.eval.table1`): train (or resume, or reuse) each row's lookahead
policy and evaluate every row on every test terrain and seed, reading back what is already on disk."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Callable

from torchloco.configutil import differences, strict_json, write_json
from torchloco.eval.config import eval_stage_config
from torchloco.eval.table1_config import FINISHED, Row, Table1Config


def last_checkpoint(run_dir: Path) -> Path | None:
    """The run's checkpoint with the most frames (``checkpoints/ckpt_<frames>.pt``), if any."""
    from torchloco.checkpoint import run_checkpoints

    found = run_checkpoints(run_dir)
    return found[-1] if found else None


def training_state(ckpt: Path, train: dict) -> dict[str, Any]:
    """Frames and minutes of the run at ``ckpt`` and whether it has used the budget of ``train``."""
    from torchloco.checkpoint import load_checkpoint

    state = load_checkpoint(ckpt)
    frames, seconds = int(state["frames"]), state.get("train_seconds")
    total = train.get("max_total_minutes")
    done = frames >= int(train["max_frames"]) or bool(total and seconds is not None and seconds >= 60.0 * float(total))
    return {
        "checkpoint": str(ckpt),
        "frames": frames,
        "minutes": None if seconds is None else seconds / 60.0,
        "finished": done,
        "init_from": state.get("init_from"),
        "actor_hidden": [int(h) for h in (state.get("model") or {}).get("lookahead_actor_hidden", [])],
    }


RECIPE_FILE = "table1_run.json"
"""Written in a row's run folder when its training starts: the recipe (:func:`recipe_of`) it was trained by."""

NOT_RECIPE = frozenset(
    {"max_frames", "max_minutes", "max_total_minutes", "checkpoint_every", "keep_last", "resume", "export",
     "export_average", "num_workers", "loggers", "log_every", "collector", "ray"}
)  # fmt: skip
"""``train:`` keys that do not decide which policy a run trains: budgets (a larger one resumes a finished run),
checkpoints and where the robots run."""


def recipe_of(cfg: dict) -> dict:
    """What decides the policy a row's run trains: the seed, ``model``, ``algo``, ``env`` (but its device) and
    the ``train:`` keys outside :data:`NOT_RECIPE`, as its JSON reads back (so that it compares with a record)."""
    recipe = strict_json(
        {
            "seed": cfg["seed"],
            "model": cfg["model"],
            "algo": cfg["algo"],
            "env": {k: v for k, v in cfg["env"].items() if k != "device"},
            "train": {k: v for k, v in cfg["train"].items() if k not in NOT_RECIPE},
        }
    )
    return json.loads(json.dumps(recipe, default=str))


def check_run_fits(training: dict[str, Any], cfg: dict, run_dir: Path) -> None:
    """Raise a ValueError if the run found in ``run_dir`` was trained by another recipe than ``cfg`` (the row's
    training config): reused or resumed, it would stand in a table of other policies. A run without its
    :data:`RECIPE_FILE` (trained before the sweep wrote one) is checked by its actor's sizes alone."""
    from torchloco.modules import model_config

    recorded = read_json(run_dir / RECIPE_FILE)
    if recorded is not None:
        diff = differences(recorded, recipe_of(cfg))
        if diff:
            more = f" and {len(diff) - 5} more" if len(diff) > 5 else ""
            raise ValueError(
                f"table1: {run_dir} holds a run trained with other settings than this sweep's (recorded -> "
                f"now: {'; '.join(diff[:5])}{more}); expected the same recipe (budgets may differ): set table1.out_dir "
                "to another folder for this sweep"
            )
        return
    ours = [int(h) for h in model_config(cfg["model"]).lookahead_actor_hidden]
    if training["actor_hidden"] != ours:
        raise ValueError(
            f"table1: {run_dir} holds a run whose actor has hidden sizes {training['actor_hidden']}, but this "
            f"sweep's model.lookahead_actor_hidden is {ours}; expected the same sizes: set table1.out_dir to "
            "another folder for this sweep"
        )


def train_config_for(base: dict, row: Row, tc: Table1Config, resume: Path | None) -> dict:
    """The lookahead stage's config of ``row``: ``base`` (the sweep's training config) at the row's
    distance and seed, from the blind policy, in the row's own folder."""
    cfg = copy.deepcopy(base)
    run_dir = Path(tc.out_dir) / "train" / row.run_name
    cfg.update(stage="lookahead", seed=row.train_seed, run_dir=str(run_dir))
    cfg["env"].update(lookahead=row.distance, seed=row.train_seed)
    cfg["train"].update(init_from=tc.blind, resume=str(resume) if resume else None)
    return cfg


def train_row(
    base: dict, row: Row, tc: Table1Config, log: Callable[[str], None], train_fn: Callable[[dict], dict] | None = None
) -> tuple[bool, bool]:
    """Train (or resume, or reuse) the lookahead run of ``row``; fills ``row.policy`` and ``row.training``.
    Returns ``(finished, trained)``: whether the run has used its budget (False: a segment ended at
    ``train.max_minutes``) and whether this call trained it."""
    run_dir = Path(tc.out_dir) / "train" / row.run_name
    cfg = train_config_for(base, row, tc, None)
    last = last_checkpoint(run_dir)
    if last is not None:
        row.training = training_state(last, base["train"])
        check_run_fits(row.training, cfg, run_dir)
        if row.training["finished"]:
            row.policy = str(last)
            log(f"{row.run_name}: trained ({row.training['frames']:,} frames), reused")
            return True, False
        log(f"{row.run_name}: resuming from {last.name} ({row.training['frames']:,} frames)")
    else:
        log(f"{row.run_name}: training from {tc.blind} at d = {row.distance} m")
        write_json(run_dir / RECIPE_FILE, recipe_of(cfg))
    if train_fn is None:
        from torchloco.trainers.ppo import run as train_fn
    summary = train_fn(train_config_for(base, row, tc, last))
    row.training = training_state(Path(summary["checkpoint"]), base["train"])
    row.policy = summary["checkpoint"]
    finished = summary["stopped_by"] in FINISHED or row.training["finished"]
    log(
        f"{row.run_name}: {summary['frames']:,} frames, stopped by {summary['stopped_by']}"
        + ("" if finished else " (the run goes on at the next call)")
    )
    return finished, True


def eval_path(tc: Table1Config, row: Row, test: str, seed: int) -> Path:
    return Path(tc.out_dir) / "eval" / f"{row.run_name}_{test}_seed{seed}.json"


def eval_key(eval_cfg: dict, row: Row, test: str) -> dict[str, Any]:
    """What an evaluation's JSON must record to be reused: the policy and every setting that changes the
    result (the device is left out: a table finished on a CPU reuses the GPU's evaluations)."""
    config = {
        "seed": eval_cfg["seed"],
        "eval": eval_cfg["eval"],
        "env": {k: v for k, v in eval_cfg["env"].items() if k != "device"},
    }
    return {
        "row": row.name,
        "distance": row.distance,
        "train_seed": row.train_seed,
        "policy": row.policy,
        "test": test,
        "config": strict_json(config),
    }


def eval_config_for(base_env: dict, model: Any, device: Any, tc: Table1Config, row: Row, test: str, seed: int) -> dict:
    """The eval stage's config (:func:`torchloco.eval.run.run`) of ``row`` on test terrain ``test``."""
    env = copy.deepcopy(base_env)
    env["terrain"] = copy.deepcopy(tc.terrains[test])
    env["seed"] = seed
    if row.distance is not None:  # a lookahead policy reads h_{t+dt} at its own distance
        env["lookahead"] = row.distance
    return eval_stage_config(
        row.policy, env, seed=seed, device=device, model=model, episodes=tc.episodes, num_envs=tc.num_envs,
        terrain_name=test, **tc.restrictions(test),
    )  # fmt: skip


def evaluate_row(
    base_env: dict,
    model: Any,
    device: Any,
    tc: Table1Config,
    row: Row,
    log: Callable[[str], None],
    eval_fn: Callable[[dict], dict] | None = None,
    run_missing: bool = True,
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
            summary = read_json(path)
            if summary is not None and summary.get("table1") == key:
                reused += 1
            elif not run_missing:
                continue
            else:
                if eval_fn is None:
                    from torchloco.eval.run import run as eval_fn
                log(f"{row.run_name}: evaluating on {test}, seed {seed} ({tc.episodes} episodes)")
                summary = {**eval_fn(ecfg), "table1": key}
                write_json(path, summary)
                new += 1
            out.setdefault(test, []).append(summary)
    return out, new, reused


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None
