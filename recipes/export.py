"""Export the policy of any PPO checkpoint as TorchScript for deployment; prints the layout as JSON.

    python recipes/export.py --checkpoint runs/blind/<date>/checkpoints/ckpt_000145489920.pt --output policy.pt

A training run exports its last policy itself (``export/policy.pt``); this picks another one, e.g.
the checkpoint that evaluated best. Writes ``policy.pt`` and ``policy.json`` (the input layout, the
action settings it was trained under and the checkpoint it came from), each atomically; an existing
output is kept unless ``--force``.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="PPO checkpoint (ckpt_*.pt)")
    p.add_argument("--output", required=True, help="TorchScript file to write (its layout goes next to it as .json)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    args = p.parse_args(argv)

    from torchloco.deploy.export import export_checkpoint
    from torchloco.trainers.checkpoint import CheckpointError

    try:
        layout = export_checkpoint(args.checkpoint, args.output, overwrite=args.force)
    except (CheckpointError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps({"export": args.output, **layout}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
