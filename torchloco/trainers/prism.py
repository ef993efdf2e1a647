"""The prism stage: turn the camera, and let the vision module adapt trial by trial; then turn it back.

    python recipes/train.py +stage=prism prism.system=runs/lifelong/<date>/day_02/system.json

From a trained vision system (``prism.system``: a lookahead policy behind ``g_0`` + a CMS ``g_i``), under
``<run_dir>/``:

* ``reference/eval.json``: the system with the camera as trained, on the held-out staircases;
* ``rotated/``: the camera turned by ``prism.yaw`` [rad] of yaw (``env.camera.yaw``, which the simulator's
  camera applies through ``EgocentricCamera.set_mount`` when it is built); ``trial_00/eval.json`` before
  any adaptation, then for each trial ``t = 1 .. prism.trials`` in ``trial_<tt>/``: one trial's collection
  with the turned camera and the current system (``logs/``, ``collect.json``), a fine-tune of only the
  last ``prism.finetune.last_k`` layers of ``g_i`` for ``prism.finetune.epochs`` epochs from the previous
  trial's checkpoint (``vision_best.pt``, ``cms.json``; on every trial of the phase so far with
  ``prism.accumulate``), the system with it (``system.json``) evaluated (``eval.json``), ``DONE.json`` last;
* ``restored/``: the camera turned back, the same from the last rotated ``g_i``;
* ``prism.json`` (success per trial of each phase, the layers each fine-tune changed) and ``prism_success.png``.

A run started again with the same ``run_dir`` skips the trials whose marker exists.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from torchloco.configutil import cfg_get, to_container, write_json
from torchloco.trainers.closed_loop import (
    HeldOut,
    check_heldout,
    collect_logs,
    config_from,
    evaluate_policy,
    in_step,
    num,
    pct,
    plot_rounds,
    read_json,
    run_step,
    system_source,
    success_of,
    train_vision,
)

STAGE = "prism"
DONE = "DONE.json"
SET_BY_STAGE = ("policy", "out_dir", "name_prefix")


@dataclass
class PrismConfig:
    """The ``prism:`` node of ``conf/stage/prism.yaml``."""

    system: str | None = None
    """The trained vision system file (e.g. a lifelong day's ``system.json``)."""
    yaw: float = 0.52
    """[rad] How far the camera is turned (about 30 degrees)."""
    trials: int = 3
    """Trials of adaptation per phase (turned, then turned back)."""
    accumulate: bool = True
    """Fine-tune on every trial of the phase so far (False: on the trial's own data only)."""
    collect: dict = field(default_factory=dict)
    """One trial's collection (``CollectConfig`` fields but policy, out_dir, name_prefix)."""
    finetune: dict = field(default_factory=lambda: {"last_k": 3, "epochs": 10})
    """``last_k`` layers trained, for ``epochs`` epochs."""
    heldout: dict = field(default_factory=dict)
    """Held-out staircases (:class:`~torchloco.trainers.closed_loop.HeldOut` fields)."""

    def __post_init__(self) -> None:
        from torchloco.eval.system import is_system_file
        from torchloco.trainers.collect_config import collect_config

        if not self.system:
            raise ValueError(
                "prism.system is not set: pass a vision system file, e.g. "
                "prism.system=runs/lifelong/<date>/day_02/system.json"
            )
        if not is_system_file(self.system):
            raise ValueError(
                f"prism.system = {self.system!r} is not a vision system file (JSON with format "
                "'torchloco.vision_system': a lookahead policy behind g_0 and a CMS checkpoint); "
                "write one with torchloco.eval.system.write_system, or take a lifelong day's system.json"
            )
        if not (isinstance(self.yaw, (int, float)) and 0 < abs(float(self.yaw)) < 3.15):
            raise ValueError(f"prism.yaw = {self.yaw!r}; expected a camera turn in (0, pi) [rad], e.g. 0.52")
        if not isinstance(self.trials, int) or isinstance(self.trials, bool) or self.trials < 1:
            raise ValueError(f"prism.trials = {self.trials!r}; expected an integer >= 1")
        unknown = sorted(set(self.finetune) - {"last_k", "epochs"})
        k, epochs = self.finetune.get("last_k", 3), self.finetune.get("epochs", 10)
        if unknown or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in (k, epochs)):
            raise ValueError(f"prism.finetune = {self.finetune}; expected {{last_k: int >= 1, epochs: int >= 1}}")
        self.finetune = {"last_k": k, "epochs": epochs}
        own = sorted(set(self.collect) & set(SET_BY_STAGE))
        if own:
            raise ValueError(f"prism.collect sets {own}, which the stage sets for each trial; remove them")
        collect_config({**self.collect, "policy": str(self.system)})


PHASES = ("rotated", "restored")


def _camera(env_node: dict, loaded: Any) -> dict:
    """The camera the system sees, checked against its ``g_i`` (size, and the rate its frame spacing assumes)."""
    from torchloco.eval.system import with_policy_camera
    from torchloco.sim.config import CameraConfig

    cam = dict(with_policy_camera(env_node, loaded)["camera"])
    cam.setdefault("yaw", CameraConfig.yaw)
    return cam


def changed_layers(before: str | Path, after: str | Path) -> list[str]:
    """Layers (module names) whose weights or BatchNorm statistics differ between two CMS checkpoints."""
    a = torch.load(before, map_location="cpu", weights_only=True)["state_dict"]
    b = torch.load(after, map_location="cpu", weights_only=True)["state_dict"]
    return sorted({k.rsplit(".", 1)[0] for k in a if not torch.equal(a[k], b[k])})


def run(cfg: Any) -> dict[str, Any]:
    """``+stage=prism``: the reference, the turned camera's trials and the turned-back camera's; returns the summary."""
    from torchloco.envs.make import resolve_device
    from torchloco.eval.system import load_system, system_parts

    t0 = time.time()
    c = config_from(PrismConfig, cfg_get(cfg, STAGE), "prism config")
    heldout = config_from(HeldOut, c.heldout, "prism.heldout")
    run_dir = Path(str(cfg_get(cfg, "run_dir")))
    seed = int(cfg_get(cfg, "seed", 0) or 0)
    device = resolve_device(str(cfg_get(cfg, "device", "auto") or "auto"))
    threads = torch.get_num_threads()  # a collection sets one thread; fine-tuning gets these back
    env_node = dict(to_container(cfg_get(cfg, "env")) or {})
    policy, vision = (system_source(v) for v in system_parts(c.system))  # the trials' system files live elsewhere
    cam = _camera(env_node, load_system(c.system, "cpu"))  # a camera g_i cannot read is an error now, not after a trial
    check_heldout(env_node, heldout, [_seed(seed, p, t) for p in range(len(PHASES)) for t in range(1, c.trials + 1)])
    yaws = {"reference": cam["yaw"], "rotated": cam["yaw"] + float(c.yaw), "restored": cam["yaw"]}

    print(f"[prism] reference: {c.system}, camera yaw {yaws['reference']:.2f} rad", flush=True)
    ref, _ = run_step(
        run_dir / "reference" / "eval.json",
        lambda: in_step(
            "prism reference (evaluate)",
            lambda: evaluate_policy(c.system, _turned(env_node, cam, yaws["reference"]), heldout, device),
        ),
    )
    reference = ref["success_rate"]
    print(f"[prism] reference: held-out success {pct(reference)}", flush=True)

    results: dict[str, list[dict]] = {}
    current = vision
    for p, phase in enumerate(PHASES):
        env_phase = _turned(env_node, cam, yaws[phase])
        records, current = _phase(
            p,
            phase,
            c,
            cfg,
            run_dir,
            env_phase,
            policy,
            current,
            heldout,
            seed,
            device,
            threads,
            reference,
            yaws[phase],
        )
        results[phase] = records

    report = _report(run_dir, c, results, reference, yaws)
    return {
        "stage": STAGE,
        "run_dir": str(run_dir),
        "system": c.system,
        **report,
        "heldout": dataclasses.asdict(heldout),
        "final_vision": current,
        "seconds": time.time() - t0,
    }


def _seed(seed: int, phase: int, trial: int) -> int:
    return seed + 100 * (phase + 1) + trial


def _turned(env_node: dict, cam: dict, yaw: float) -> dict:
    return {**env_node, "camera": {**cam, "yaw": float(yaw)}}


def _phase(
    p: int,
    phase: str,
    c: PrismConfig,
    cfg: Any,
    run_dir: Path,
    env_phase: dict,
    policy: str,
    vision: str,
    heldout: HeldOut,
    seed: int,
    device: str,
    threads: int,
    reference: float | None,
    yaw: float,
) -> tuple[list[dict], str]:
    """The trials of one phase; returns their records and the last ``g_i``."""
    from torchloco.eval.system import write_system

    base = run_dir / phase
    tag = f"[prism] {phase} (camera yaw {yaw:.2f} rad)"
    first = base / "trial_00"
    write_system(first / "system.json", policy, vision)
    ev, _ = run_step(
        first / "eval.json",
        lambda: in_step(
            f"prism {phase} trial 0 (evaluate)",
            lambda: evaluate_policy(first / "system.json", env_phase, heldout, device),
        ),
    )
    records = [{"trial": 0, **success_of(ev), "vision": vision}]
    print(
        f"{tag} trial 0/{c.trials}: held-out success {pct(ev['success_rate'])} before adapting "
        f"(reference {pct(reference)})",
        flush=True,
    )
    for t in range(1, c.trials + 1):
        trial = base / f"trial_{t:02d}"
        done = read_json(trial / DONE)
        if done is None:
            done = _trial(p, phase, t, c, cfg, base, trial, env_phase, policy, vision, heldout, seed, device, threads)
        records.append(done)
        vision = done["vision"]
        print(
            f"{tag} trial {t}/{c.trials}: {done['collected']['runs']} runs ({done['collected']['robot_seconds']:.0f} "
            f"robot-s), fine-tuned {', '.join(done['trained_layers'])} for {c.finetune['epochs']} epochs (train CMS "
            f"error {num(done['train_cms_error'])}): held-out success {pct(done['success_rate'])} "
            f"(before adapting {pct(records[0]['success_rate'])}, reference {pct(reference)})",
            flush=True,
        )
    return records, vision


def _trial(
    p: int,
    phase: str,
    t: int,
    c: PrismConfig,
    cfg: Any,
    base: Path,
    trial: Path,
    env_phase: dict,
    policy: str,
    vision: str,
    heldout: HeldOut,
    seed: int,
    device: str,
    threads: int,
) -> dict:
    from torchloco.eval.system import write_system

    where = f"prism {phase} trial {t}"
    system = trial / "system_before.json"
    write_system(system, policy, vision)
    col, _ = run_step(
        trial / "collect.json",
        lambda: in_step(
            f"{where} (collect)",
            lambda: collect_logs(
                system,
                trial / "logs",
                env_phase,
                c.collect,
                seed=_seed(seed, p, t),
                device=device,
                prefix=f"{phase}_t{t:02d}_",
            ),
        ),
    )
    logs = [base / f"trial_{k:02d}" / "logs" for k in (range(1, t + 1) if c.accumulate else [t])]
    ft = {"checkpoint": vision, **c.finetune}
    vis, _ = run_step(
        trial / "cms.json",
        lambda: in_step(
            f"{where} (fine-tune)",
            lambda: train_vision(
                cfg,
                logs,
                trial,
                seed=_seed(seed, p, t),
                threads=threads,
                finetune=ft,
                buffer_dir=base / "buffer" if c.accumulate else None,
            ),
        ),
    )
    tuned = system_source(str(trial / "vision_best.pt"))  # absolute: a system file reads relative paths from its folder
    adapted = write_system(trial / "system.json", policy, tuned)
    ev, _ = run_step(
        trial / "eval.json",
        lambda: in_step(f"{where} (evaluate)", lambda: evaluate_policy(adapted, env_phase, heldout, device)),
    )
    record = {
        "trial": t,
        **success_of(ev),
        "train_cms_error": vis["train_cms_error"],
        "samples": vis["samples"],
        "trained_layers": changed_layers(vision, tuned),
        "finetuned_from": vision,
        "vision": tuned,
        "system": str(adapted),
        "collected": {"runs": col["runs"], "robot_seconds": col["robot_seconds"], "rate": col["rate"]},
    }
    write_json(trial / DONE, record)  # last: the trial is done
    return record


def _report(
    run_dir: Path, c: PrismConfig, results: dict[str, list[dict]], reference: float | None, yaws: dict[str, float]
) -> dict:
    """``prism.json`` and ``prism_success.png``; returns the headline numbers."""
    success = {phase: [r["success_rate"] for r in recs] for phase, recs in results.items()}
    rotated = success["rotated"]
    drop = None if reference is None or rotated[0] is None else reference - rotated[0]
    # the first trial back within 10 points of the camera-straight success (the recovery target)
    recovered = next(
        (t for t, s in enumerate(rotated) if t and s is not None and reference is not None and s >= reference - 0.10),
        None,
    )
    report = {
        "yaw": float(c.yaw),
        "camera_yaw": yaws,
        "trials": c.trials,
        "accumulate": c.accumulate,
        "finetune": c.finetune,
        "reference_success": reference,
        "success": success,
        "drop_when_turned": drop,
        "recovered_at_trial": recovered,
        "trained_layers": sorted(
            {layer for recs in results.values() for r in recs[1:] for layer in r["trained_layers"]}
        ),
    }
    write_json(run_dir / "prism.json", {**report, "trials_detail": results})
    figure = draw(run_dir / "prism_success.png", report)
    return {**report, "report": str(run_dir / "prism.json"), "figure": str(figure) if figure else None}


def draw(path: Path, report: dict) -> Path | None:
    """The success-per-trial figure of a ``prism.json`` (``report``); None without matplotlib."""
    success, turns = report["success"], report["trials"]
    return plot_rounds(
        Path(path),
        list(range(turns + 1)),
        {f"camera turned {report['yaw']:.2f} rad": success["rotated"], "camera turned back": success["restored"]},
        xlabel=f"trial (0: before adapting; then fine-tune of the last {report['finetune']['last_k']} layers)",
        title="Prism test: held-out success per trial",
        lines={"camera as trained": report["reference_success"]},
    )
