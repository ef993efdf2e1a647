"""The CMS stage: train the vision module ``g_i`` on rollout logs (cross-modal supervision).

    python recipes/train.py +stage=cms data.logs=[logs/day1,logs/day2]

1. find the runs under ``data.logs`` (native or the authors' format, detected per run);
2. label them into a :class:`~torchloco.data.CMSBuffer` (optionally persisted in ``data.buffer_dir``
   and extended run by run: the lifelong loop trains on everything collected so far);
3. split by run into train / validation, z-score the targets with the training runs' statistics;
4. Adam + weight decay, MultiStepLR at 30 % / 70 % of the epochs (x0.1), MSE on z-scored targets
   (the "CMS error"); per-epoch train / validation CMS error to a TorchRL CSV logger and stdout;
5. keep the best checkpoint (atomic write) with the target statistics inside it.

Fine-tune mode (``cms.finetune.checkpoint=PATH``): start from a checkpoint, train only its last
``cms.finetune.last_k`` layers (3 for the prism test) for ``cms.finetune.epochs`` epochs, keeping its
target statistics and sample settings.
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from torch.nn import functional as F

from torchloco import keys as K
from torchloco.configutil import resolve_device
from torchloco.data import CMSBuffer, LabelConfig, SampleConfig, find_runs, read_run
from torchloco.data.buffer import recover_dump
from torchloco.modules.vision import VisionPredictor, checkpoint_state, load_vision_checkpoint, make_vision_predictor
from torchloco.checkpoint import save_checkpoint
from torchloco.trainers import interrupt
from torchloco.trainers.loggers import log_scalars, make_loggers

log = logging.getLogger(__name__)

BEST_NAME = "vision_best.pt"


# --- config -> objects -----------------------------------------------------------------------
def sample_config(cfg: DictConfig) -> SampleConfig:
    """The :class:`SampleConfig` of ``cfg.data`` and ``cfg.cms.vision``."""
    d, v = cfg.data, cfg.cms.vision
    return SampleConfig(
        height=int(v.height),
        width=int(v.width),
        frame_spacing=int(d.frame_spacing),
        history=int(d.history),
        targets=tuple(v.targets),
        smooth_window=int(d.smooth_window),
        smooth_order=int(d.smooth_order),
        smooth_shifted=bool(d.smooth_shifted),
        labels=LabelConfig(**OmegaConf.to_container(d.labels, resolve=True)),
    )


def split_runs(names: list[str], val_runs, val_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """Train / validation run names: ``val_runs`` if given, else a seeded ``val_fraction`` of the runs."""
    names = list(names)
    if val_runs:
        unknown = [r for r in val_runs if r not in names]
        if unknown:
            raise ValueError(f"data.val_runs {unknown} are not among the runs {names}")
        val = [r for r in names if r in set(val_runs)]
    elif val_fraction <= 0:
        val = []
    else:
        if not 0 < val_fraction < 1:
            raise ValueError(f"data.val_fraction must be in [0, 1), got {val_fraction}")
        if len(names) < 2:
            raise ValueError(
                f"the validation split is by run and there is only {len(names)} run ({names}); "
                "give more runs or set data.val_fraction=0"
            )
        n_val = min(len(names) - 1, max(1, round(val_fraction * len(names))))
        g = torch.Generator().manual_seed(int(seed))
        pick = torch.randperm(len(names), generator=g)[:n_val].tolist()
        val = [names[i] for i in sorted(pick)]
    train = [r for r in names if r not in set(val)]
    if not train:
        raise ValueError(f"no training runs left after the validation split (val: {val})")
    return train, val


# --- data ------------------------------------------------------------------------------------
def build_buffer(cfg: DictConfig, sample_cfg: SampleConfig, out_dir: Path) -> tuple[CMSBuffer, list[dict]]:
    """Read and label every run of ``cfg.data.logs`` into a buffer (extending ``data.buffer_dir`` if set)."""
    logs = cfg.data.logs
    if logs is None or len(logs) == 0:
        raise ValueError("no logs given: set data.logs=[DIR, ...] (run folders or folders of runs)")
    runs = find_runs(list(logs))
    buffer_dir = cfg.data.get("buffer_dir")
    # The working copy (frames included) lives beside the run's outputs, not in /tmp, and goes with
    # the buffer: data.buffer_dir is the copy that stays (it was left behind as buffer_scratch/).
    made_out_dir = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    scratch = tempfile.mkdtemp(dir=out_dir, prefix="buffer_scratch_")
    try:
        # a dump a crash left aside is put back first: else a fresh buffer would replace it
        if buffer_dir and (recover_dump(buffer_dir) or (Path(buffer_dir) / "cms_runs.json").is_file()):
            buf = CMSBuffer.loads(
                buffer_dir, scratch_dir=scratch, capacity=int(cfg.data.buffer_capacity), remove_scratch=True
            )
            buf.check_config(sample_cfg)
            log.info("CMS buffer %s: %d samples of %d runs", buffer_dir, len(buf), len(buf.runs))
        else:
            buf = CMSBuffer(int(cfg.data.buffer_capacity), sample_cfg, scratch_dir=scratch, remove_scratch=True)
        added = []
        for r in runs:
            if r.name in buf.run_names:
                log.info("run %s already in the CMS buffer, skipped", r.name)
                continue
            info = buf.add_run(read_run(r))
            lab = info["labels"]
            print(
                f"[cms] run {r.name}: {info['samples']} samples, labels by {lab['mode']} ({lab['source']}), "
                f"dropped {info['dropped']}",
                flush=True,
            )
            added.append(info)
    except BaseException:  # a bad log or buffer: leave no working copy (nor an empty output folder) behind
        shutil.rmtree(scratch, ignore_errors=True)
        if made_out_dir and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    if buffer_dir:
        buf.dumps(buffer_dir)
    return buf, added


def _batches(idx: torch.Tensor, batch_size: int, generator: torch.Generator | None):
    order = idx[torch.randperm(len(idx), generator=generator)] if generator is not None else idx
    for start in range(0, len(order), batch_size):
        b = order[start : start + batch_size]
        if generator is not None and len(b) < 2 and len(order) > 1:
            continue  # BatchNorm needs two samples in training mode
        yield b


def _inputs(buf: CMSBuffer, idx: torch.Tensor, model: VisionPredictor, device):
    td = buf.get(idx)
    y = (td.get(K.CMS_LABEL).to(device) - model.target_mean) / model.target_std
    return td.get(K.FRAMES).to(device), td.get(K.IMU_HISTORY).to(device), y


@torch.no_grad()
def cms_error(
    model: VisionPredictor, buf: CMSBuffer, idx: torch.Tensor, batch_size: int, device
) -> tuple[float, list[float]]:
    """Mean squared error on z-scored targets over ``idx`` (overall and per target column)."""
    if idx.numel() == 0:
        return float("nan"), []
    was = model.training
    model.eval()
    total = torch.zeros(model.config["out_dim"], dtype=torch.float64)
    for b in _batches(idx, max(batch_size, 64), None):
        x, h, y = _inputs(buf, b, model, device)
        total += ((model(x, h) - y) ** 2).sum(0).double().cpu()
    model.train(was)
    per = (total / idx.numel()).tolist()
    return float(sum(per) / len(per)), per


def _milestones(epochs: int, fractions) -> list[int]:
    return sorted({max(1, int(math.floor(f * epochs))) for f in fractions})


def check_epochs(epochs: int, key: str = "cms.epochs") -> None:
    """Raises ValueError when ``epochs`` (the setting ``key``) is not an integer >= 0."""
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 0:
        raise ValueError(f"{key} = {epochs!r}; expected an integer >= 0 (0: the untrained model, scored)")


def train(
    model: VisionPredictor,
    buf: CMSBuffer,
    train_idx: torch.Tensor,
    val_idx: torch.Tensor,
    *,
    epochs: int,
    lr: float,
    weight_decay: float,
    batch_size: int,
    milestones=(0.3, 0.7),
    lr_gamma: float = 0.1,
    device=torch.device("cpu"),
    seed: int = 0,
    on_epoch=None,
    on_best=None,
    full_train_eval: bool = False,
) -> dict:
    """The CMS loop on buffer rows; returns the best epoch's errors.

    The training CMS error of an epoch is the mean of its batch losses, or with ``full_train_eval``
    a second pass over the training rows in eval mode. ``on_epoch(epoch, metrics)`` is called after each epoch, ``on_best(epoch, metrics)`` when the
    validation error improved (training error when there is no validation split). ``epochs=0`` scores the
    model as it is (epoch 0, its label statistics set): the untrained ``g_i`` a trained one is compared with.
    """
    check_epochs(epochs)
    if epochs == 0:
        t0 = time.perf_counter()
        val_err, val_per = cms_error(model, buf, val_idx, batch_size, device)
        m = {
            "epoch": 0,
            "train_cms_error": cms_error(model, buf, train_idx, batch_size, device)[0],
            "val_cms_error": val_err,
            "val_cms_error_per_target": val_per,
            "lr": 0.0,
            "epoch_s": time.perf_counter() - t0,
            "samples_per_s": 0.0,
        }
        for call in (on_epoch, on_best):
            if call:
                call(0, m)
        return {k: m[k] for k in ("epoch", "train_cms_error", "val_cms_error", "val_cms_error_per_target")}
    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise ValueError("no trainable parameters")
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, _milestones(epochs, milestones), gamma=lr_gamma)
    g = torch.Generator().manual_seed(int(seed))
    best = {"epoch": -1, "val_cms_error": float("inf"), "train_cms_error": float("inf")}
    for epoch in range(1, epochs + 1):
        interrupt.check()
        t0 = time.perf_counter()
        model.train()
        seen, loss_sum = 0, 0.0
        for b in _batches(train_idx, batch_size, g):
            x, h, y = _inputs(buf, b, model, device)
            loss = F.mse_loss(model(x, h), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            seen += len(b)
            loss_sum += float(loss.detach()) * len(b)
        sched.step()
        # the epoch's mean batch MSE (train mode, weights moving): no second pass over the train set
        train_err = (
            loss_sum / max(seen, 1) if not full_train_eval else cms_error(model, buf, train_idx, batch_size, device)[0]
        )
        val_err, val_per = cms_error(model, buf, val_idx, batch_size, device)
        m = {
            "epoch": epoch,
            "train_cms_error": train_err,
            "val_cms_error": val_err,
            "val_cms_error_per_target": val_per,
            "lr": opt.param_groups[0]["lr"],
            "epoch_s": time.perf_counter() - t0,
            "samples_per_s": seen / max(time.perf_counter() - t0, 1e-9),
        }
        if on_epoch:
            on_epoch(epoch, m)
        score = val_err if val_idx.numel() else train_err
        if score < (best["val_cms_error"] if val_idx.numel() else best["train_cms_error"]):
            best = {k: m[k] for k in ("epoch", "train_cms_error", "val_cms_error", "val_cms_error_per_target")}
            if on_best:
                on_best(epoch, m)
    return best


# --- the stage -------------------------------------------------------------------------------
def run(cfg: DictConfig) -> dict:
    """``+stage=cms``: train (or fine-tune) ``g_i`` on ``data.logs``; returns the JSON summary."""
    c = cfg.cms
    out_dir = Path(str(c.out_dir))  # made by build_buffer once the logs are found: bad input writes nothing
    seed = int(cfg.get("seed", 0))
    torch.manual_seed(seed)
    if c.get("num_threads"):
        torch.set_num_threads(int(c.num_threads))
    device = resolve_device(cfg.get("device", "cpu"))
    ft = c.finetune
    finetune = bool(ft.get("checkpoint"))
    epochs = ft.epochs if finetune else c.epochs  # checked as given: int() would truncate 2.5 silently
    check_epochs(epochs, "cms.finetune.epochs" if finetune else "cms.epochs")  # before anything is written

    if finetune:
        model, sample_cfg, src = load_vision_checkpoint(ft.checkpoint)
        asked = sample_config(cfg)
        if asked.to_dict() != sample_cfg.to_dict():
            log.warning("fine-tuning keeps the checkpoint's sample settings %s", sample_cfg.to_dict())
    else:
        sample_cfg = sample_config(cfg)
        model = make_vision_predictor(
            str(c.vision.width_mult), sample_cfg.height, sample_cfg.width, sample_cfg.history,
            target_names=_names(sample_cfg),
        )  # fmt: skip

    buf, _ = build_buffer(cfg, sample_cfg, out_dir)
    train_runs, val_runs = split_runs(
        buf.run_names, list(cfg.data.get("val_runs") or []), float(cfg.data.val_fraction), seed
    )
    train_idx, val_idx = buf.indices(train_runs), buf.indices(val_runs)
    if train_idx.numel() < 2:
        raise ValueError(
            f"only {train_idx.numel()} training samples in runs {train_runs}: nothing to train on"
            + _why_dropped(buf, train_runs)
        )
    camera_rate = _camera_rate(buf, train_runs, src.get("camera_rate") if finetune else None, sample_cfg.frame_spacing)
    if not (finetune and bool(ft.get("keep_stats", True))):
        mean, std = buf.label_stats(train_runs)
        model.set_target_stats(mean, std)
    model.to(device)

    if finetune:
        trained = model.train_last_layers(int(ft.last_k) if ft.get("last_k") else None)
        print(f"[cms] fine-tuning {trained} of {ft.checkpoint} for {epochs} epochs", flush=True)

    loggers = make_loggers(out_dir, ["csv"], name="cms")
    ckpt_path = out_dir / BEST_NAME
    print(
        f"[cms] {len(train_runs)} train runs ({train_idx.numel()} samples), {len(val_runs)} validation runs "
        f"({val_idx.numel()} samples), targets {_names(sample_cfg)}, device {device}",
        flush=True,
    )

    def on_epoch(epoch, m):
        log_scalars(loggers, {k: m[k] for k in ("train_cms_error", "val_cms_error", "lr", "samples_per_s")}, epoch)
        print(
            f"[cms] epoch {epoch}/{epochs} train {m['train_cms_error']:.4f} val {m['val_cms_error']:.4f} "
            f"lr {m['lr']:.2e} ({m['epoch_s']:.1f} s, {m['samples_per_s']:.0f} samples/s)",
            flush=True,
        )

    def on_best(epoch, m):
        save_checkpoint(
            ckpt_path,
            checkpoint_state(
                model, sample_cfg, epoch=epoch, val_cms_error=m["val_cms_error"], train_cms_error=m["train_cms_error"],
                train_runs=train_runs, val_runs=val_runs, finetuned_from=str(ft.checkpoint) if finetune else None,
                camera_rate=camera_rate,
            ),
        )  # fmt: skip

    best = train(
        model, buf, train_idx, val_idx, epochs=epochs, lr=float(c.optim.lr), weight_decay=float(c.optim.weight_decay),
        batch_size=int(c.optim.batch_size), milestones=tuple(c.optim.milestones), lr_gamma=float(c.optim.gamma),
        device=device, seed=seed, on_epoch=on_epoch, on_best=on_best, full_train_eval=bool(c.get("full_train_eval", False)),
    )  # fmt: skip
    return {
        "stage": "cms",
        "val_cms_error": None if math.isnan(best["val_cms_error"]) else best["val_cms_error"],
        "train_cms_error": best["train_cms_error"],
        "best_epoch": best["epoch"],
        "epochs": epochs,
        "samples": {"train": int(train_idx.numel()), "val": int(val_idx.numel())},
        "runs": {"train": train_runs, "val": val_runs},
        "targets": _names(sample_cfg),
        "label_modes": {r["name"]: f"{r['labels']['mode']}/{r['labels']['source']}" for r in buf.runs},
        "finetune": finetune,
        "camera_rate": camera_rate,
        "checkpoint": str(ckpt_path),
    }


def _camera_rate(buf: CMSBuffer, runs: list[str], inherited: float | None, spacing: int) -> float | None:
    """[Hz] The one camera rate of ``runs`` (their logs' ``meta["camera_rate"]``; None: not recorded): frames
    ``spacing`` apart are a time span only at a given rate, and the deployed camera must run at it."""
    wanted = set(runs)
    rates = {float(r["camera_rate"]) for r in buf.runs if r["name"] in wanted and r.get("camera_rate") is not None}
    if inherited is not None:
        rates.add(float(inherited))
    if len(rates) > 1:
        raise ValueError(
            f"the training runs (and the fine-tuned checkpoint) were recorded at camera rates "
            f"{sorted(rates)} Hz: frames {spacing} apart span different times; train on logs of one rate"
        )
    return rates.pop() if rates else None


def _why_dropped(buf: CMSBuffer, runs: list[str]) -> str:
    """The frames of ``runs`` dropped, by reason, and what a frame without a label usually means."""
    wanted, total = set(runs), {}
    for r in buf.runs:
        if r["name"] in wanted:
            for reason, n in (r.get("dropped") or {}).items():
                if reason != "frames":
                    total[reason] = total.get(reason, 0) + int(n)
    if not total:
        return ""
    hint = (
        (
            " (no label: in distance mode a frame is labelled only once the robot has walked data.labels.distance "
            "within its episode; robots that stand still give none)"
        )
        if total.get("no_label")
        else ""
    )
    return f"; frames dropped: {total}{hint}"


def _names(sample_cfg: SampleConfig) -> list[str]:
    from torchloco.data import target_names

    return target_names(sample_cfg.targets)
