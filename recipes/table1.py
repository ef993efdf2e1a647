"""Table I of the paper: lookahead policies at 5 / 15 / 25 / 35 cm against the blind policy (0 cm).

    python recipes/table1.py +experiment=table1                    # the paper's setting, one GPU
    python recipes/table1.py +experiment=table1 train.max_minutes=5  # segments of at most 5 min; call again to go on
    python recipes/table1.py train.init_from=PATH table1.distances=[0.05,0.15] table1.out_dir=runs/mine

Arguments are Hydra overrides of ``conf/stage/table1.yaml`` (chosen unless ``+experiment=`` or ``+stage=``
is given); ``torchloco/eval/table1.py`` does the work. It trains what is missing, evaluates what is
missing, reuses everything in ``table1.out_dir``, and writes ``table1.json``, ``table1.md`` and
``table1.png`` there. The last line printed is the JSON summary. Same as ``recipes/train.py +stage=table1``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

CONF = Path(__file__).resolve().parents[1] / "conf"


def overrides_from(argv: list[str]) -> list[str]:
    """``argv`` with ``+stage=table1`` in front unless it composes a stage or experiment itself."""
    if any(a.startswith(("+stage=", "stage=", "+experiment=")) for a in argv):
        return list(argv)
    return ["+stage=table1", *argv]


def main(argv: list[str] | None = None) -> None:
    from hydra import compose, initialize_config_dir

    from torchloco.eval.table1 import run
    from torchloco.checkpoint import CheckpointError

    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=overrides_from(argv))
    if cfg.get("stage") != "table1":
        sys.exit(
            f"table1.py: the composed config is of stage {cfg.get('stage')!r}; expected table1 "
            "(+stage=table1 or +experiment=table1)"
        )
    from torchloco.trainers import interrupt

    interrupt.install()  # one Ctrl-C stops the sweep's trainings even when Python drops its exception
    try:
        summary = run(cfg)
    except (CheckpointError, ValueError, KeyError) as err:
        sys.exit(f"table1.py: {err}")
    print(json.dumps(summary, default=str))


if __name__ == "__main__":
    main()
