"""How long one PPO update of a GPU run takes (GAE, ``epochs x minibatches`` steps, normalisers),
without the simulator.

    # once, on any machine with Newton: one real batch of 16 robots x 24 steps from the blind env
    python benchmarks/ppo_update_bench.py --save-batch runs/bench/batch16.pt
    # then, where the update runs (a GPU needs only PyTorch, TorchRL and torchloco):
    python benchmarks/ppo_update_bench.py --batch runs/bench/batch16.pt --device cuda --envs 8192 --minibatches 8

The saved batch is tiled to ``--envs`` robots (every key of a real batch, so the minibatch
indexing costs what it costs in training) and the update of ``algo=ppo_gpu`` runs ``--repeats``
times after one warm-up. ``--baseline`` also times the update as it was before
:class:`~torchloco.trainers.ppo_update.PPOUpdate` (every key indexed, every diagnostic read on
the host per minibatch), for the comparison. Prints one JSON line.

At 8192 robots on an H100 the update is bound by the host, not by its arithmetic: before
:class:`~torchloco.trainers.ppo_update.PPOUpdate` it took 0.70 s of every 1.10 s iteration (the
collection 0.40 s). Measured figures: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import defaultdict
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDictBase

from torchloco.modules import make_models, update_normalizers
from torchloco.objectives.ppo import compute_advantages, policy_kl, ppo_config, total_loss
from torchloco.trainers.ppo_update import PPOUpdate

CONF = Path(__file__).resolve().parents[1] / "conf"
RUN = ["+stage=blind", "algo=ppo_gpu", "env.action_scale=[0.45,0.8,0.8]"]


def config(overrides: list[str]):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose("config", overrides=RUN + overrides)


def save_batch(path: Path, robots: int) -> None:
    """Collect one batch of ``robots x steps_per_env`` frames with the real env, on the CPU."""
    from torchloco.trainers.ppo import PPOTrainer

    cfg = config([f"algo.num_envs={robots}", "device=cpu", "train.num_workers=1", f"run_dir={path.parent / 'run'}"])
    trainer = PPOTrainer(cfg, log_fn=lambda s: None)
    batch = next(iter(trainer.collector)).cpu()
    trainer.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(batch, tmp)
    tmp.replace(path)
    print(json.dumps({"saved": str(path), "shape": list(batch.shape), "keys": len(batch.keys(True, True))}))


def legacy_update(u: PPOUpdate, batch: TensorDictBase) -> dict[str, float]:
    """The update of commit c6084e6: all keys indexed, diagnostics read per minibatch."""
    a = u.algo
    compute_advantages(u.gae, batch, normalize=a.normalize_advantage == "batch")
    flat = batch.reshape(-1)
    n = flat.shape[0]
    mb_size = n // a.minibatches
    sums: dict[str, float] = defaultdict(float)
    for _ in range(a.epochs):
        perm = torch.randperm(n, device=flat.device)
        for i in range(a.minibatches):
            mb = flat[perm[i * mb_size : (i + 1) * mb_size]]
            if u.lr_schedule.needs_kl:
                u.lr_schedule.step_minibatch(policy_kl(u.policy, mb).item())
            out = u.loss(mb)
            loss = total_loss(out)
            u.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(u.params, a.max_grad_norm)
            u.optimizer.step()
            for head in u.std_heads:
                head.project_()
            sums["loss"] += loss.item()
            sums["grad_norm"] += float(grad_norm)
            for k, v in out.items():
                if isinstance(k, str) and v.numel() == 1:
                    sums[k] += float(v.detach())
    update_normalizers(u.policy, flat)
    update_normalizers(u.value, flat)
    return dict(sums)


def time_update(fn, u: PPOUpdate, batch: TensorDictBase, repeats: int, device: torch.device) -> list[float]:
    times = []
    for r in range(repeats + 1):  # the first is a warm-up (allocator, cuBLAS handles)
        b = batch.clone()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        t = time.perf_counter()
        fn(u, b)
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        if r:
            times.append(time.perf_counter() - t)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--save-batch", type=Path, help="collect a real batch with Newton and save it here, then stop")
    p.add_argument("--batch-robots", type=int, default=16, help="robots in the saved batch")
    p.add_argument("--batch", type=Path, help="a batch written by --save-batch")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--envs", type=int, default=8192, help="robots to tile the batch to")
    p.add_argument("--minibatches", type=int, default=8)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--baseline", action="store_true", help="also time the update before PPOUpdate")
    a = p.parse_args()
    if a.save_batch:
        save_batch(a.save_batch, a.batch_robots)
        return
    if a.batch is None or not a.batch.is_file():
        raise SystemExit(f"--batch {a.batch}: expected a file written by --save-batch")
    small = torch.load(a.batch, weights_only=False)
    if a.envs % small.shape[0]:
        raise SystemExit(f"--envs {a.envs}: expected a multiple of the saved batch's {small.shape[0]} robots")
    device = torch.device(a.device)
    batch = torch.cat([small] * (a.envs // small.shape[0]), 0).to(device)
    cfg = config([f"algo.num_envs={a.envs}", f"algo.minibatches={a.minibatches}"])
    from torchloco.trainers.ppo import _model_cfg_dict  # the trainer's own model config

    result = {
        "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
        "frames": batch.numel(),
        "minibatches": a.minibatches,
        "epochs": int(cfg.algo.epochs),
    }
    variants = {"ppo_update": lambda u, b: u(b)}
    if a.baseline:
        variants["before"] = legacy_update
    for name, fn in variants.items():
        torch.manual_seed(0)
        models = make_models(_model_cfg_dict(cfg))
        models.policy.to(device)
        models.value.to(device)
        u = PPOUpdate.build(ppo_config(cfg.algo), models.policy, models.value, device)
        times = time_update(fn, u, batch, a.repeats, device)
        result[f"{name}_s"] = round(statistics.median(times), 4)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
