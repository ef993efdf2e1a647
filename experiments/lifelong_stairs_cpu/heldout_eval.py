"""A policy on the held-out staircases of +experiment=lifelong_stairs_cpu (the protocol of its lines), camera off.

python experiments/lifelong_stairs_cpu/heldout_eval.py pretrained:lookahead_stairs_15cm_g0 OUT.json [SEED [camera]]

SEED replaces the held-out env's seed (1000); ``camera`` renders the stage's camera although the policy reads no
frames (a check that the camera path changes nothing).
"""

import json
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchloco.trainers.closed_loop import HeldOut, config_from, evaluate_policy

CONF = Path(__file__).resolve().parents[2] / "conf"

if __name__ == "__main__":  # the evaluation's env workers start this file again
    policy, out = sys.argv[1], sys.argv[2]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=lifelong_stairs_cpu"])
    node = OmegaConf.to_container(cfg.lifelong.heldout, resolve=True)
    if len(sys.argv) > 3:
        node["seed"] = int(sys.argv[3])
    heldout = config_from(HeldOut, node, "lifelong.heldout")
    env = OmegaConf.to_container(cfg.env, resolve=True)
    if sys.argv[4:5] != ["camera"]:
        env["camera"] = None
    ev = evaluate_policy(policy, env, heldout, "cpu")
    Path(out).write_text(json.dumps(ev))
    print(policy, ev["success_rate"], {k: v["success_rate"] for k, v in ev["by_kind"].items()})
