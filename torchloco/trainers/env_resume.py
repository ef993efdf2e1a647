"""Resuming the robots with the learner: a PPO checkpoint's optional ``env_state``.

A checkpoint always holds the learner. Where the robots can be restored exactly (one in-process CPU env
behind a local collector) it also holds ``env_state``: the env's robots (``EnvFns.env_state``), the
observation the collector carries into its next batch, and the episode tracker's running returns.
A run resumed from it, with the same env config and robot count, builds its env with the saved seed
and continues every robot where it was: N iterations + resume + N iterations are the bits of 2N
(docs/reliability.md#determinism). Otherwise (no ``env_state``, another layout, several workers, Ray)
the robots start afresh with the env seed ``seed + iteration``, as before.
"""

from __future__ import annotations

from typing import Any

from torchloco.trainers.env_contract import EnvFns

__all__ = ["plan_env_resume", "robots_state"]

AFRESH = "starting the robots afresh"


def plan_env_resume(
    resume: dict | None,
    collector: str,
    env_fns: EnvFns | None,
    env_module: str,
    env_cfg: Any,
    device: Any,
    num_workers: int,
) -> tuple[dict | None, str | None]:
    """``(env_state to load or None, the log line saying which)``; ``(None, None)`` for a fresh run.

    Decided before the env is built: a restored env must be built with the seed it was saved with.
    """
    if resume is None:
        return None, None
    state = resume.get("env_state")
    if state is None:
        return None, f"resume: the checkpoint holds the learner only (no env_state): {AFRESH}"
    if collector != "local":
        return None, f"resume: checkpoint env_state restores a local collection; this run uses {collector!r}: {AFRESH}"
    fns = env_fns or EnvFns.from_module(env_module)
    if fns.env_state_mismatch is None or fns.load_env_state is None:
        return None, f"resume: the env module {env_module!r} cannot restore an env_state: {AFRESH}"
    try:
        reason = fns.env_state_mismatch(env_cfg, state["env"], device=str(device), num_workers=num_workers)
    except (KeyError, TypeError, ValueError) as err:
        reason = f"checkpoint env_state is unreadable ({type(err).__name__}: {err})"
    if reason is not None:
        return None, f"resume: {reason}: {AFRESH}"
    return state, "resume: the robots continue where the checkpoint left them (env_state)"


def robots_state(collection: Any, tracker: Any) -> dict | None:
    """What a checkpoint's ``env_state`` holds now (``None``: this run's robots do not restore exactly)."""
    if getattr(collection, "kind", None) != "local":
        return None
    state = collection.robots_state()
    if state is None:
        return None
    return {**state, "episodes": tracker.state_dict()}
