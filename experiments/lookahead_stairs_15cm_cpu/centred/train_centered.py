"""The lookahead CPU preset with gamma_{t+dt} centred at the actor's input (minus delta(0), its value where no step
is ahead). The actor starts the same (that column is zero); only what the column's gradient sees changes."""

import runpy
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))
from torchloco.modules import policy as P  # noqa: E402
from torchloco.pretrained import resolve  # noqa: E402

blind = torch.jit.load(str(resolve("pretrained:blind_stairs")))
with torch.no_grad():
    C = float(getattr(blind.nets, "1")(torch.zeros(1, 2)).flatten()[0])
print(f"centering gamma_ahead by delta(0) = {C:.4f}", flush=True)
orig = P.ActorNet.forward


def forward(self, *xs):
    if len(xs) == 4:
        xs = (*xs[:3], xs[3] - C)
    return orig(self, *xs)


P.ActorNet.forward = forward
sys.argv = ["recipes/train.py", *sys.argv[1:]]
runpy.run_path(str(ROOT / "recipes" / "train.py"), run_name="__main__")
