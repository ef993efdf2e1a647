"""The policies of +experiment=lifelong_mixed_cpu's lines on its held-out staircases under another fall rule.

python experiments/lifelong_mixed_cpu/heldout_rules.py released OUT_DIR

Evaluates the day-0 policy, the lookahead teacher (the ceiling) and the lookahead policy behind its g_0 on the
simulator's gamma_{t+dt} (a perfect g_i) exactly as the preset's lines, with lifelong.heldout.terminations set to
the argument, and writes OUT_DIR/<line>_eval.json (the eval stage's JSON, the three seeds merged).
"""

import json
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchloco.trainers.closed_loop import HeldOut, config_from, evaluate_policy

CONF = Path(__file__).resolve().parents[2] / "conf"

if __name__ == "__main__":  # the evaluation's env workers start this file again
    rules, out = sys.argv[1], Path(sys.argv[2])
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=lifelong_mixed_cpu", f"lifelong.heldout.terminations={rules}"])
    heldout = config_from(HeldOut, OmegaConf.to_container(cfg.lifelong.heldout, resolve=True), "lifelong.heldout")
    env = {**OmegaConf.to_container(cfg.env, resolve=True), "camera": None}  # the lines read no frames
    out.mkdir(parents=True, exist_ok=True)
    lines = {
        "baseline": cfg.lifelong.policy,
        "ceiling": cfg.lifelong.ceiling,
        "perfect_vision": cfg.lifelong.vision_policy,
    }
    for name, policy in lines.items():
        ev = evaluate_policy(policy, env, heldout, "cpu")
        (out / f"{name}_eval.json").write_text(json.dumps(ev, indent=1))
        fell = {k: v for k, v in (ev.get("fall_causes") or {}).items()}
        print(
            name, policy, ev["success_rate"], {k: v["success_rate"] for k, v in ev["by_kind"].items()}, fell, flush=True
        )
