"""The lifelong stage: collect, learn to see, walk with it, and do it again the next day.

    python recipes/train.py +stage=lifelong lifelong.vision_policy=runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt
    python recipes/train.py +stage=lifelong lifelong.vision_policy=... run_dir=runs/lifelong/<date>   # resume

Day ``d`` (0 .. ``lifelong.days - 1``), under ``<run_dir>/day_<dd>/``:

1. **collect** (``logs/``, ``collect.json``): the deployed system walks ``env.num_envs`` robots on the
   training staircases (``env.terrain`` restricted by ``lifelong.collect``, seed ``seed + d``) with the
   camera on. Day 0 deploys ``lifelong.policy``, a policy behind ``g_0`` with no vision (the shipped
   ``pretrained:blind_stairs_g0``); day ``d > 0`` deploys the vision system of day ``d - 1``.
2. **train** (``vision_best.pt``, ``cms/``, ``cms.json``): ``g_d`` from scratch on everything collected so
   far, the persistent CMS buffer ``<run_dir>/buffer`` extended with the day's runs (``data``, ``cms``).
3. **evaluate** (``system.json``, ``eval.json``): ``lifelong.vision_policy`` (a lookahead policy behind
   ``g_0``) with ``g_d`` on the held-out staircases (``lifelong.heldout``: another seed, other treads,
   risers drawn anew), the eval stage's JSON.
4. ``DONE.json`` last: the day is done only once it exists. Then ``days.json`` and ``success_by_day.png``
   (success by day, the paper's Fig. 4, beside ``lifelong.policy`` evaluated once on the same staircases
   in ``baseline/eval.json``, and the validation CMS error by day).

Each step writes its summary JSON (atomically) after its outputs, so a run started again with the same
``run_dir`` resumes at the day it reached, and within it at the step: a collection cut short is collected
again, a finished one is trained on. The settings are kept in ``lifelong.json``; resuming with other ones
(``lifelong.days`` aside) is an error that names them.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from torchloco import keys
from torchloco.configutil import cfg_get, differences, to_container, write_json
from torchloco.trainers.closed_loop import (
    HeldOut,
    check_heldout,
    collect_logs,
    config_from,
    evaluate_policy,
    in_step,
    num,
    pct,
    read_json,
    run_step,
    success_of,
    system_source,
    train_vision,
)
from torchloco.trainers.lifelong_report import DONE, LINES, days_done, write_report

STAGE = "lifelong"
SYSTEM = "system.json"
SETTINGS = "lifelong.json"
SET_BY_STAGE = ("policy", "out_dir", "name_prefix")
"""``collect`` keys the stage sets itself for each day."""


@dataclass
class LifelongConfig:
    """The ``lifelong:`` node of ``conf/stage/lifelong.yaml``."""

    days: int = 3
    """Days to run (a resumed run may be given more)."""
    policy: str | None = "pretrained:blind_stairs_g0"
    """Day 0's deployed system: a policy behind ``g_0`` (adaptation checkpoint or export, ``pretrained:NAME``)."""
    vision_policy: str | None = None
    """A lookahead policy behind ``g_0`` (adaptation checkpoint or export of a lookahead teacher): each day's
    ``g_i`` feeds its ``gamma_{t+dt}``."""
    collect: dict = field(default_factory=dict)
    """Collect-stage settings of every day's collection (``CollectConfig`` fields but policy, out_dir, name_prefix)."""
    heldout: dict = field(default_factory=dict)
    """Held-out staircases (:class:`~torchloco.trainers.closed_loop.HeldOut` fields)."""
    baseline: bool = True
    """Also evaluate ``policy`` (no vision) on the held-out staircases, once."""
    ceiling: str | None = None
    """The lookahead teacher of ``vision_policy`` (a lookahead checkpoint or export, reading the simulator's
    ``gamma_{t+dt}``), evaluated once on the held-out staircases: the line a perfect ``g_i`` would reach.
    ``None``: no such line."""
    perfect_vision: bool = False
    """Also evaluate ``vision_policy`` fed the simulator's ``gamma_{t+dt}`` instead of a ``g_i``'s, once: the most
    a perfect ``g_i`` could give this policy behind its ``g_0``."""
    untrained: bool = False
    """Also evaluate ``vision_policy`` with an untrained ``g_i`` (random weights, the label statistics of day 0's
    data), once day 0 is collected: the line that shows what training ``g_i`` adds."""

    def __post_init__(self) -> None:
        from torchloco.trainers.collect_config import collect_config

        if not isinstance(self.days, int) or isinstance(self.days, bool) or self.days < 1:
            raise ValueError(f"lifelong.days = {self.days!r}; expected an integer >= 1")
        if not self.policy:
            raise ValueError(
                "lifelong.policy is not set: day 0 deploys a policy behind g_0 without vision, e.g. "
                "lifelong.policy=pretrained:blind_stairs_g0"
            )
        if not self.vision_policy:
            raise ValueError(
                "lifelong.vision_policy is not set: the vision days need a lookahead policy behind g_0 "
                "(an adaptation checkpoint or export of a lookahead teacher), e.g. "
                "lifelong.vision_policy=runs/adaptation/<date>/checkpoints/ckpt_<frames>.pt"
            )
        own = sorted(set(self.collect) & set(SET_BY_STAGE))
        if own:
            raise ValueError(f"lifelong.collect sets {own}, which the stage sets for each day; remove them")
        collect_config({**self.collect, "policy": str(self.policy)})  # its checks, before day 0


def _check_camera(cfg: Any, env_node: dict) -> None:
    cam = env_node.get("camera")
    if not cam:
        raise ValueError(
            "env.camera is null: the lifelong loop collects frames and trains g_i on them, e.g. "
            "env.camera={width: 48, height: 36}"
        )
    vision = cfg_get(cfg_get(cfg, "cms"), "vision")
    size = (int(cfg_get(vision, "height")), int(cfg_get(vision, "width")))
    if size != (int(cam["height"]), int(cam["width"])):
        raise ValueError(
            f"cms.vision is {size[0]} x {size[1]} (height x width) but env.camera renders "
            f"{int(cam['height'])} x {int(cam['width'])}: the next day's vision system reads the camera's "
            f"frames, so g_i must be trained at the camera's size (set cms.vision.height={cam['height']} "
            f"cms.vision.width={cam['width']})"
        )


def _settings(cfg: Any, c: LifelongConfig, env_node: dict, seed: int) -> dict:
    """What a day's data and models depend on (a resumed run must keep it)."""
    data = {k: v for k, v in dict(to_container(cfg_get(cfg, "data")) or {}).items() if k not in ("logs", "buffer_dir")}
    cms = {
        k: v for k, v in dict(to_container(cfg_get(cfg, "cms")) or {}).items() if k not in ("out_dir", "num_threads")
    }
    env = {k: v for k, v in env_node.items() if k not in ("device", "seed")}
    # days may grow on a resume; the ceiling, perfect-vision and untrained lines are evaluations beside the days
    beside = ("days", "ceiling", "perfect_vision", "untrained")
    lifelong = {k: v for k, v in dataclasses.asdict(c).items() if k not in beside}
    if lifelong["heldout"].get("terminations") == "training":  # the default: runs recorded before the option resume
        del lifelong["heldout"]["terminations"]
    return {"seed": seed, "lifelong": lifelong, "env": env, "data": data, "cms": cms}


def _check_resume(run_dir: Path, settings: dict) -> None:
    import json

    old = read_json(run_dir / SETTINGS)
    if old is None:
        write_json(run_dir / SETTINGS, settings)
        return
    diff = differences(old, json.loads(json.dumps(settings, default=str)))
    if diff:
        raise ValueError(
            f"run_dir {str(run_dir)!r} was started with other settings ({'; '.join(diff[:6])}"
            f"{'; ...' if len(diff) > 6 else ''}): resume with those, or start another run_dir"
        )


def run(cfg: Any) -> dict[str, Any]:
    """``+stage=lifelong``: run (or resume) the days and return the summary (the recipe prints it as JSON)."""
    from torchloco.envs.make import resolve_device
    from torchloco.eval.system import lookahead_behind_g0
    from torchloco.trainers.adaptation_start import check_same_terrain_latents
    from torchloco.trainers.collect import load_deployed

    t0 = time.time()
    c = config_from(LifelongConfig, cfg_get(cfg, STAGE), "lifelong config")
    heldout = config_from(HeldOut, c.heldout, "lifelong.heldout")
    run_dir = Path(str(cfg_get(cfg, "run_dir")))
    seed = int(cfg_get(cfg, "seed", 0) or 0)
    device = resolve_device(str(cfg_get(cfg, "device", "auto") or "auto"))
    threads = torch.get_num_threads()  # a collection sets one thread; training gets these back
    env_node = dict(to_container(cfg_get(cfg, "env")) or {})
    # Every check before day 0: a bad value found after a day of collection costs the day.
    _check_camera(cfg, env_node)
    check_heldout(env_node, heldout, [seed + d for d in range(c.days)])
    load_deployed(c.policy, "cpu")
    lookahead_behind_g0(c.vision_policy, "cpu")
    # g_i learns from day 0's labels and the vision days' alike, and feeds the vision policy's gamma_{t+dt}
    check_same_terrain_latents(c.policy, c.vision_policy, ("lifelong.policy", "lifelong.vision_policy"))
    if c.ceiling:
        _check_ceiling(c.ceiling)
    run_dir.mkdir(parents=True, exist_ok=True)
    _check_resume(run_dir, _settings(cfg, c, env_node, seed))
    start = days_done(run_dir)
    if start:
        print(f"[lifelong] {run_dir}: days 0-{start - 1} done, resuming at day {start}", flush=True)

    lines = {}
    no_camera = {**env_node, "camera": None}  # the lines read no frames: no camera to render
    for name, policy, what in (
        ("baseline", c.policy if c.baseline else None, "(no vision)"),
        ("ceiling", c.ceiling, "(the simulator's gamma_{t+dt})"),
        ("perfect_vision", c.vision_policy if c.perfect_vision else None, "(behind g_0, the simulator's gamma_{t+dt})"),
    ):
        if not policy:
            continue
        print(f"[lifelong] {name}: {policy} {what} on the held-out staircases", flush=True)
        lines[name], _ = run_step(
            run_dir / name / "eval.json",
            lambda policy=policy, name=name: in_step(
                f"lifelong {name} (evaluate)", lambda: evaluate_policy(policy, no_camera, heldout, device)
            ),
        )
        ev = lines[name]
        print(f"[lifelong] {name}: success {pct(ev['success_rate'])} over {ev['episodes']} episodes", flush=True)

    for d in range(start, c.days):
        _day(d, cfg, c, run_dir, env_node, heldout, seed, device, threads)
        write_report(run_dir, lines)

    if c.untrained:
        lines["untrained"] = _untrained_line(cfg, c, run_dir, env_node, heldout, seed, device, threads)

    records = [read_json(run_dir / f"day_{d:02d}" / DONE) for d in range(days_done(run_dir))]
    figure = write_report(run_dir, lines)
    return {
        "stage": STAGE,
        "run_dir": str(run_dir),
        "days": len(records),
        "resumed_at": start or None,
        "success_by_day": [r["success_rate"] for r in records],
        "val_cms_error_by_day": [r["val_cms_error"] for r in records],
        **{f"{name}_success": lines[name]["success_rate"] if name in lines else None for name in LINES},
        "policy": c.policy,
        "vision_policy": c.vision_policy,
        "heldout": dataclasses.asdict(heldout),
        "systems": [r["system"] for r in records],
        "report": str(run_dir / "days.json"),
        "figure": str(figure) if figure else None,
        "seconds": time.time() - t0,
    }


def _day(
    d: int,
    cfg: Any,
    c: LifelongConfig,
    run_dir: Path,
    env_node: dict,
    heldout: HeldOut,
    seed: int,
    device: str,
    threads: int,
) -> dict:
    from torchloco.eval.system import write_system

    day = run_dir / f"day_{d:02d}"
    tag = f"[lifelong] day {d}/{c.days - 1}"
    where = f"lifelong day {d}"
    deployed = c.policy if d == 0 else str(run_dir / f"day_{d - 1:02d}" / SYSTEM)
    print(f"{tag}: collecting with {deployed}" + (" (no vision)" if d == 0 else ""), flush=True)
    col, ran = run_step(
        day / "collect.json",
        lambda: in_step(
            f"{where} (collect)",
            lambda: collect_logs(
                deployed, day / "logs", env_node, c.collect, seed=seed + d, device=device, prefix=f"day{d:02d}_"
            ),
        ),
    )
    print(
        f"{tag}: {'collected' if ran else 'collection done before:'} {col['runs']} runs, {col['robot_seconds']:.0f} "
        f"robot-s ({col['rate']:.1f}x real time)",
        flush=True,
    )

    logs = [run_dir / f"day_{k:02d}" / "logs" for k in range(d + 1)]
    print(f"{tag}: training g_{d + 1} on days 0-{d}", flush=True)
    vis, _ = run_step(
        day / "cms.json",
        lambda: in_step(
            f"{where} (train g_i)",
            lambda: train_vision(cfg, logs, day, seed=seed + d, threads=threads, buffer_dir=run_dir / "buffer"),
        ),
    )
    runs = len(vis["runs"]["train"]) + len(vis["runs"]["val"])
    total = vis["samples"]["train"] + vis["samples"]["val"]
    before = (read_json(run_dir / f"day_{d - 1:02d}" / DONE) or {}).get("samples_total", 0) if d else 0
    print(
        f"{tag}: g_{d + 1} on {runs} runs ({vis['samples']['train']} + {vis['samples']['val']} samples): validation "
        f"CMS error {num(vis['val_cms_error'])} (train {num(vis['train_cms_error'])})",
        flush=True,
    )
    if (
        total <= before
    ):  # every frame dropped: no label within the episode (robots that stand never cover the lookahead)
        print(
            f"{tag}: note: the day's runs added no CMS sample (see the [cms] lines: frames dropped without a label)",
            flush=True,
        )

    system = write_system(day / SYSTEM, system_source(c.vision_policy), "vision_best.pt")
    ev, _ = run_step(
        day / "eval.json",
        lambda: in_step(f"{where} (evaluate)", lambda: evaluate_policy(system, env_node, heldout, device)),
    )
    record = {
        "day": d,
        **success_of(ev),
        "val_cms_error": vis["val_cms_error"],
        "train_cms_error": vis["train_cms_error"],
        "samples": vis["samples"],
        "samples_total": total,
        "samples_added": total - before,
        "runs_trained_on": runs,
        "collected": {
            "runs": col["runs"],
            "robot_seconds": col["robot_seconds"],
            "rate": col["rate"],
            "policy": str(deployed),
        },
        "system": str(system),
        "vision": str(day / "vision_best.pt"),
    }
    write_json(day / DONE, record)  # last: the day is done
    print(
        f"{tag}: held-out success {pct(ev['success_rate'])} over {ev['episodes']} episodes ("
        + ", ".join(f"{k} {pct(v)}" for k, v in record["by_kind"].items())
        + f"; climbing counted {pct(ev.get('success_rate_climbing'))}, distance {num(ev.get('distance'), 2)} m)",
        flush=True,
    )
    return record


def _untrained_line(
    cfg: Any, c: LifelongConfig, run_dir: Path, env_node: dict, heldout: HeldOut, seed: int, device: str, threads: int
) -> dict:
    """``vision_policy`` with an untrained ``g_i`` on the held-out staircases (``untrained/``): ``cms.epochs=0``
    on day 0's logs gives the random ``g_i`` with the label statistics a trained one starts from."""
    from torchloco.eval.system import write_system

    out = run_dir / "untrained"
    print("[lifelong] untrained: vision_policy with an untrained g_i on the held-out staircases", flush=True)
    vis, _ = run_step(
        out / "cms.json",
        lambda: in_step(
            "lifelong untrained g_i (score)",
            lambda: train_vision(
                cfg, [run_dir / "day_00" / "logs"], out, seed=seed, threads=threads, cms={"epochs": 0}
            ),
        ),
    )
    system = write_system(out / SYSTEM, system_source(c.vision_policy), "vision_best.pt")
    ev, _ = run_step(
        out / "eval.json",
        lambda: in_step("lifelong untrained (evaluate)", lambda: evaluate_policy(system, env_node, heldout, device)),
    )
    print(
        f"[lifelong] untrained: success {pct(ev['success_rate'])} over {ev['episodes']} episodes, validation CMS "
        f"error {num(vis['val_cms_error'])}",
        flush=True,
    )
    return {**ev, "val_cms_error": vis["val_cms_error"]}


def _check_ceiling(source: str) -> None:
    """``lifelong.ceiling`` must be a policy whose head reads ``gamma_{t+dt}`` from the simulator."""
    from torchloco.eval.system import adaptation_module, tensordict_policy
    from torchloco.modules import find_actor_head

    policy = tensordict_policy(source, "cpu")
    if (
        keys.LATENT_GAMMA_AHEAD not in find_actor_head(policy.module).in_keys
        or adaptation_module(policy.module) is not None
    ):
        raise ValueError(
            f"lifelong.ceiling = {source!r} (stage {policy.stage!r}); expected the lookahead teacher: a lookahead "
            "checkpoint or export that reads the simulator's gamma_{t+dt} and latents, without g_0 or vision"
        )
