"""Shared by the trace tools (contact_capacity.py, yaw_trace.py): a policy and the env node its evaluation would use."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

CONF = Path(__file__).resolve().parents[1] / "conf"


def policy_and_env_node(policy_path: str, overrides: Sequence[str] = (), terrain: str = "stairs") -> tuple[Any, dict]:
    """``(LoadedPolicy, env node)``: ``conf/`` composed as for ``+stage=eval`` on the ``terrain`` preset with
    the Hydra ``overrides``, the policy's actuation adopted (as ``recipes/evaluate.py`` does)."""
    from hydra import compose, initialize_config_dir

    from torchloco.configutil import to_container
    from torchloco.eval.config import with_policy_actuation
    from torchloco.eval.system import load_policy

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["+stage=eval", f"terrain@env.terrain={terrain}", *overrides])
    policy = load_policy(policy_path)
    return policy, with_policy_actuation(to_container(cfg.env), policy)
