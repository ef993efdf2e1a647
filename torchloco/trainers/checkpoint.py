"""Moved to :mod:`torchloco.checkpoint` (deploy, eval and trainers share it). Kept only while
``trainers/ppo.py``'s committed version still imports it from here; delete with that commit."""

from torchloco.checkpoint import (FORMAT, VERSION, CheckpointError, check_actuation, checkpoint_name,  # noqa: F401
                                  load_checkpoint, prune, rng_state, save_checkpoint, set_rng_state)
