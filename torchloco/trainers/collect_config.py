"""The collect stage's settings: the ``collect:`` node of ``conf/stage/collect.yaml``
(:mod:`torchloco.trainers.collect`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from torchloco.configutil import dataclass_from


@dataclass
class CollectConfig:
    """The ``collect:`` node of ``conf/stage/collect.yaml``."""

    policy: str | None = None
    """The deployed system: adaptation checkpoint or export (policy + g_0), vision system file, or ``pretrained:NAME``."""
    out_dir: str = "logs"
    """Where the runs go (one folder per robot-episode)."""
    seconds: float = 60.0
    """[s] Simulated time per robot."""
    max_episodes: int | None = None
    """Stop once this many episodes have ended (None: run for ``seconds``)."""
    name_prefix: str | None = None
    """Prefix of the run names (run names key the CMS buffer: keep them unique across collections);
    None: ``sim_<date-time>_s<seed>_``."""
    keep_partial: bool = True
    """Also write the episodes still running when the collection stops."""
    log_privileged: bool = True
    """Log the privileged terrain beside (``keys.PRIV_LOG``, analysis only)."""
    allow_privileged: bool = False
    """Run a policy that reads privileged inputs (analysis only: its latents are then privileged)."""
    authors: bool = False
    """Also write each run in the authors' format (``<out_dir>/authors/<name>``)."""
    deterministic: bool = True
    """Act with the mean action (True) or sample (False)."""
    num_workers: int | str = "auto"
    """Env worker processes (``env.num_envs`` must split over them); ``auto``: one per core on the CPU (the
    camera and the physics of each worker then run on their own core), one on a GPU."""
    kinds: list[str] | None = None
    """Restrict ``env.terrain.mix`` to these kinds (as ``eval.kinds``)."""
    stair_height: list[float] | None = None
    """Riser range ``[low, high]`` [m] (as ``eval.stair_height``)."""
    command: list[float] | None = None
    """Fixed ``[vx [m/s], wz [rad/s]]`` (as ``eval.command``)."""
    chunk_steps: int = 2000
    """Step rows per committed chunk of a run."""

    def __post_init__(self) -> None:
        if not (isinstance(self.seconds, (int, float)) and self.seconds > 0):
            raise ValueError(f"collect.seconds = {self.seconds!r}; expected > 0 [s of simulated time per robot]")
        if self.max_episodes is not None and (not isinstance(self.max_episodes, int) or self.max_episodes < 1):
            raise ValueError(f"collect.max_episodes = {self.max_episodes!r}; expected an integer >= 1 or null")
        if self.num_workers != "auto" and (not isinstance(self.num_workers, int) or self.num_workers < 1):
            raise ValueError(f"collect.num_workers = {self.num_workers!r}; expected an integer >= 1 or 'auto'")


def collect_config(node: Any) -> CollectConfig:
    """A :class:`CollectConfig` from a mapping / OmegaConf node; unknown keys raise, naming them."""
    return dataclass_from(CollectConfig, node, "collect config")
