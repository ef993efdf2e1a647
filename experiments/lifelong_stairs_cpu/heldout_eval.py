"""A policy on the lifelong preset's held-out staircases (the same protocol as its lines), camera off."""
import json, sys
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

if __name__ == "__main__":
    sys.path.insert(0, "/work/main")
    from torchloco.configutil import to_container
    from torchloco.trainers.closed_loop import HeldOut, evaluate_policy
    from torchloco.trainers.closed_loop import config_from
    with initialize_config_dir(config_dir="/work/main/conf", version_base=None):
        cfg = compose("config", overrides=["+experiment=lifelong_stairs_cpu"])
    heldout = config_from(HeldOut, OmegaConf.to_container(cfg.lifelong.heldout, resolve=True), "heldout")
    env = dict(OmegaConf.to_container(cfg.env, resolve=True))
    env["camera"] = None
    ev = evaluate_policy(sys.argv[1], env, heldout, "cpu")
    json.dump(ev, open(sys.argv[2], "w"))
    print(sys.argv[1], ev["success_rate"], {k: v["success_rate"] for k, v in ev["by_kind"].items()})
