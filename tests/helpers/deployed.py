"""Tiny deployed systems for tests: a blind and a lookahead policy behind a briefly trained g_0 (the real
adaptation trainer, a few iterations on a 16-robot env), and an untrained g_i checkpoint."""

from pathlib import Path

import torch

from helpers.checkpoints import save_small_checkpoint

ACTUATION = {"action_scale": [0.45, 0.8, 0.8], "action_clip": 1.0, "action_delay": 2}
ENV = {"num_envs": 16, "episode_length": 200, "terrain": {"mix": {"flat": 1.0}}, "action_scale": [0.45, 0.8, 0.8]}


def train_g0(run_dir: Path, teacher: str = "pretrained:blind_stairs", iterations: int = 2) -> dict:
    """The summary of an adaptation run (``checkpoint``, ``export``) of ``iterations`` DAgger iterations."""
    from torchloco.trainers.adaptation import AdaptationTrainer

    cfg = {
        "stage": "adaptation",
        "seed": 0,
        "device": "cpu",
        "run_dir": str(run_dir),
        "env": dict(ENV),
        "adaptation": {"steps_per_env": 8, "minibatches": 2, "heldout_steps": 0},
        "train": {
            "init_from": teacher,
            "max_frames": 16 * 8 * iterations,
            "checkpoint_every": 0,
            "keep_last": 1,
            "num_workers": 1,
            "loggers": ["csv"],
        },
    }
    trainer = AdaptationTrainer(cfg, log_fn=lambda _: None)
    try:
        return trainer.train()
    finally:
        trainer.close()


def lookahead_teacher(path: Path, encoders_from: str | None = "pretrained:blind_stairs") -> Path:
    """A lookahead checkpoint with an untrained head (it reads gamma_ahead) on the frozen mu and delta of
    ``encoders_from``, as the lookahead stage starts from a blind policy, so that its g_0's labels share
    blind_stairs_g0's latent space (None: random encoders)."""
    from dataclasses import asdict

    from torchloco.modules import ModelConfig, make_models
    from torchloco.trainers.teacher import load_teacher

    torch.manual_seed(0)
    cfg = asdict(ModelConfig())
    models = make_models(cfg, lookahead=True)
    if encoders_from is not None:
        models.load_encoders_state_dict(load_teacher(encoders_from).models.encoders_state_dict())
    return save_small_checkpoint(path, models, cfg, stage="lookahead", actuation=ACTUATION)


def vision_checkpoint(
    path: Path,
    height: int,
    width: int,
    targets=("gamma_ahead",),
    frame_spacing: int = 4,
    camera_rate: float | None = 15.0,
    mean: float = 0.0,
    std: float = 1.0,
) -> Path:
    """An untrained ShuffleNetV2 x0.5 g_i checkpoint as ``+stage=cms`` writes it."""
    from torchloco.data import SampleConfig, target_names
    from torchloco.modules.vision import make_vision_predictor
    from torchloco.checkpoint import save_checkpoint
    from torchloco.trainers.cms import checkpoint_state

    torch.manual_seed(0)
    cfg = SampleConfig(height=height, width=width, frame_spacing=frame_spacing, targets=tuple(targets))
    model = make_vision_predictor("0.5", height, width, 50, target_names=target_names(cfg.targets))
    d = model.config["out_dim"]
    model.set_target_stats(torch.full((d,), float(mean)), torch.full((d,), float(std)))
    extra = {} if camera_rate is None else {"camera_rate": camera_rate}
    return save_checkpoint(path, checkpoint_state(model, cfg, **extra))
