"""A minimal PPO checkpoint of given networks, for tests that load, evaluate or export one."""

from pathlib import Path

from torchloco.checkpoint import FORMAT, VERSION, rng_state, save_checkpoint


def save_small_checkpoint(path: Path, models, model_cfg: dict, frames: int = 123, **extra) -> Path:
    """Write ``models`` (from ``make_models(model_cfg)``) as a blind-stage checkpoint at ``path``."""
    state = {
        "format": FORMAT,
        "version": VERSION,
        "stage": "blind",
        "model": model_cfg,
        "policy": models.policy.state_dict(),
        "value": models.value.state_dict(),
        "encoders": models.encoders_state_dict(),
        "optimizer": {},
        "lr_schedule": {},
        "curriculum": {},
        "frames": frames,
        "iteration": 1,
        "rng": rng_state(),
        **extra,
    }
    return save_checkpoint(path, state)
