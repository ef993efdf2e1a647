"""The adaptation stage's held-out measure: ``g_0``'s latent errors with the student in control, on an env of
other seeds than training's, accumulated step by step (nothing stored, so any number of steps fits)."""

from __future__ import annotations

from typing import Any

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchloco import keys


@torch.no_grad()
def heldout_latent_errors(env: Any, acting: Any, mix: Any, dagger: Any, steps: int, device: Any) -> dict[str, float]:
    """Roll ``acting`` (the frozen head behind ``mix``, set here to the student on every robot) for ``steps``
    control steps of ``env`` and return the mean squared errors of ``g_0``'s latents against the teacher's
    (``dagger.targets`` / ``dagger.errors``), with the episodes that ended and fell on the way."""
    se_z = se_g = 0.0
    ended = fell = 0
    mix.use_teacher = torch.zeros(tuple(env.batch_size), dtype=torch.bool, device=device)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(steps):
            flat = td.reshape(-1)
            targets = dagger.targets(flat)
            ez, eg = dagger.errors(
                flat.get(keys.PROPRIO_HISTORY), targets.get(keys.LATENT_Z), targets.get(keys.LATENT_GAMMA_NOW)
            )
            se_z, se_g = se_z + ez, se_g + eg
            td = acting(td)
            td, nxt = env.step_and_maybe_reset(td)
            ended += int(td.get((keys.NEXT, keys.DONE)).sum())
            fell += int(td.get((keys.NEXT, keys.TERMINATED)).sum())
            td = nxt
    return {
        "heldout_mse_z": se_z / steps,
        "heldout_mse_gamma": se_g / steps,
        "heldout_steps": steps * int(env.batch_size.numel()),
        "heldout_episodes_ended": ended,
        "heldout_falls": fell,
    }
