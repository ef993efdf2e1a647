"""Train (or evaluate) one stage of the CMS pipeline.

    python recipes/train.py +stage=blind                 # PPO, blind policy with mu and delta
    python recipes/train.py +stage=cms data.logs=[DIR]   # vision module from rollout logs

    python recipes/train.py +experiment=blind_flat_cpu   # a preset of conf/experiment/ (what `make train` runs)

The stage config (``conf/stage/<name>.yaml``) pulls in the groups it needs; any key can be
overridden on the command line. A PPO stage says where its policy is and how to evaluate it; the
last line printed is a JSON summary of the run.
"""

from __future__ import annotations

import json
import os
import shlex
import sys

import hydra
from omegaconf import DictConfig, OmegaConf


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from torchloco.configutil import strict_json
    from torchloco.trainers import get_stage, interrupt

    if "stage" not in cfg:
        raise SystemExit("no stage chosen: run e.g. `python recipes/train.py +stage=blind`")
    interrupt.install()  # one Ctrl-C stops the run even when Python drops its exception (trainers/interrupt.py)
    try:
        summary = get_stage(cfg.stage)(cfg)
    except KeyboardInterrupt:
        print(_interrupted(cfg), file=sys.stderr)
        raise SystemExit(130) from None
    for line in _next_steps(cfg, summary):
        print(line)
    print(json.dumps(strict_json(summary), default=str))


def _interrupted(cfg: DictConfig) -> str:
    """What Ctrl-C left: the run's newest checkpoint and the command that continues from it (what was
    learnt since that checkpoint is lost; a checkpoint is only written whole, so none is damaged)."""
    from torchloco.checkpoint import run_checkpoints

    run_dir = OmegaConf.select(cfg, "run_dir")
    found = run_checkpoints(run_dir) if run_dir else []
    if not found:
        return f"[{cfg.stage}] interrupted before its first checkpoint ({run_dir}); nothing to resume"
    return (
        f"[{cfg.stage}] interrupted; the newest checkpoint is {found[-1]}\n"
        f"[{cfg.stage}] continue with the same command and train.resume={found[-1]}"
    )


def _next_steps(cfg: DictConfig, summary: dict) -> list[str]:
    """Where a PPO stage's policy is and the commands that evaluate it (flat ground; stairs too when it
    trained on stairs)."""
    if cfg.stage not in ("blind", "lookahead") or not isinstance(summary, dict):
        return []
    policy = summary.get("export") or summary.get("checkpoint")
    if not policy:
        return []
    here = [_short(sys.executable), _short(os.path.join(os.path.dirname(os.path.abspath(__file__)), "evaluate.py"))]
    evaluate = shlex.join([*here, "--checkpoint", str(policy)])
    lines = [
        f"[{cfg.stage}] policy: {policy}",
        f"[{cfg.stage}] evaluate it on flat ground: {evaluate} --command 0.45 0",
    ]
    mix = OmegaConf.select(cfg, "env.terrain.mix") or {}
    if any(mix.get(kind) for kind in ("stairs_up", "stairs_down")):
        lines.append(
            f"[{cfg.stage}] and on stairs: {evaluate} --terrain stairs --kinds stairs_up stairs_down "
            "--stair-height 0.10 0.17"
        )
    return lines


def _short(path: str) -> str:
    """``path`` relative to the working directory when it lies under it, else absolute."""
    rel = os.path.relpath(path)
    return rel if not rel.startswith("..") else os.path.abspath(path)


if __name__ == "__main__":
    main()
