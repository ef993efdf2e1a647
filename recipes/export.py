"""Export the policy of any PPO checkpoint as TorchScript for deployment; prints the layout as JSON.

    python recipes/export.py --checkpoint runs/blind/<date>/checkpoints/ckpt_000145489920.pt --output policy.pt
    python recipes/export.py --checkpoint runs/blind/<date>/checkpoints/ckpt_*.pt --output policies/

A training run exports its last policy itself (``export/policy.pt``); this picks another one, e.g.
the checkpoint that evaluated best. Writes ``policy.pt`` and ``policy.json`` (the input layout, the
action and command settings it was trained under and the checkpoint it came from), each atomically;
an existing output is kept unless ``--force``. With several checkpoints ``--output`` is a folder and
``ckpt_<frames>.pt`` becomes ``policy_<frames>.pt`` there (one process: no start-up per file).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def targets(checkpoints: list[str], output: str) -> list[tuple[Path, Path]]:
    """``(checkpoint, export path)`` pairs: ``output`` itself for one checkpoint, a folder for several."""
    if len(checkpoints) == 1 and not output.endswith("/"):
        return [(Path(checkpoints[0]), Path(output))]
    folder = Path(output)
    if folder.exists() and not folder.is_dir():
        raise SystemExit(f"export.py: --output {output!r} is a file; with several checkpoints it must be a folder")
    pairs = [(Path(c), folder / f"policy_{Path(c).stem.removeprefix('ckpt_')}.pt") for c in checkpoints]
    names = [p for _, p in pairs]
    if len(set(names)) != len(names):
        raise SystemExit(f"export.py: two checkpoints would be written to the same file in {output!r}")
    return pairs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, nargs="+", help="PPO checkpoint(s) (ckpt_*.pt)")
    p.add_argument(
        "--output",
        required=True,
        help="TorchScript file to write (its layout goes next to it as .json); a folder for several checkpoints",
    )
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    args = p.parse_args(argv)

    from torchloco.deploy.export import export_checkpoint
    from torchloco.checkpoint import CheckpointError

    for ckpt, out in targets(args.checkpoint, args.output):
        try:
            layout = export_checkpoint(ckpt, out, overwrite=args.force)
        except (CheckpointError, FileExistsError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(json.dumps({"export": str(out), **layout}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
