"""Average the network weights of several checkpoints of one run into one checkpoint.

    python recipes/average.py --checkpoint run/checkpoints/ckpt_0002{12,20,28}*.pt --output soup.pt
    python recipes/evaluate.py --checkpoint soup.pt ...      # or recipes/export.py --checkpoint soup.pt

No training: the policy, value network, observation normalisers and encoders are the element-wise
mean of the inputs' (weighted with ``--weights``); the optimiser, curriculum, frames and training
time are the newest input's, and ``averaged_from`` lists the inputs and weights. Written
atomically; an existing output is kept unless ``--force``. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, nargs="+", help="two or more PPO checkpoints of one run")
    p.add_argument(
        "--weights",
        nargs="+",
        type=float,
        default=None,
        help="one positive weight per checkpoint (normalised to sum 1; default equal)",
    )
    p.add_argument("--output", required=True, help="checkpoint file to write")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    args = p.parse_args(argv)

    from torchloco.trainers.averaging import save_average
    from torchloco.checkpoint import CheckpointError

    try:
        state = save_average(args.checkpoint, args.output, args.weights, overwrite=args.force)
    except (CheckpointError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps({"checkpoint": args.output, "frames": state["frames"], "averaged_from": state["averaged_from"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
