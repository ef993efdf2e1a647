"""Train (or evaluate) one stage of the CMS pipeline.

    python recipes/train.py +stage=blind                 # PPO, blind policy with mu and delta
    python recipes/train.py +stage=cms data.logs=[DIR]   # vision module from rollout logs

The stage config (``conf/stage/<name>.yaml``) pulls in the groups it needs; any key can be
overridden on the command line. The last line printed is a JSON summary of the run.
"""

from __future__ import annotations

import json
import math

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from torchloco.trainers import get_stage

    if "stage" not in cfg:
        raise SystemExit("no stage chosen: run e.g. `python recipes/train.py +stage=blind`")
    summary = get_stage(cfg.stage)(cfg)
    print(json.dumps(_strict(summary), default=str))


def _strict(value):
    """NaN / inf (e.g. no episode finished yet) become null: the line stays strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


if __name__ == "__main__":
    main()
