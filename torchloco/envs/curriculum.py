"""Terrain curriculum as a function of collected steps, with state that checkpoints and resumes.

Flat ground only for ``flat_steps``; then the configured non-flat kinds (stairs, inclines, rough) with
riser heights from ``min_height`` to ``levels[k]``, the level rising every ``level_steps``, and
``flat_fraction`` of the worlds (by default the flat share of the terrain mix) kept flat against forgetting.

With ``mode="performance"`` the flat phase is the same, but then every world has its own level:
raised when its robot walked far enough in an episode, lowered when it fell well short of its
command, so each world trains at the riser height its robot can nearly manage (a level-up no
longer waits for a frame count that may come too early or too late for the policy).
"""

from __future__ import annotations

import logging

import torch

from torchloco.envs.config import CurriculumConfig, flat_share

log = logging.getLogger(__name__)


class Curriculum:
    def __init__(self, cfg: CurriculumConfig, final_mix: dict[str, float]):
        self.cfg = cfg
        self.final_mix = dict(final_mix)
        self.flat_fraction = flat_share(self.final_mix) if cfg.flat_fraction is None else float(cfg.flat_fraction)
        """Share of flat worlds once stairs begin (``cfg.flat_fraction``, else the mix's flat share)."""
        self.frames = 0
        self.level = self._level_for(0)
        self._generator: torch.Generator | None = None
        self.world_levels: torch.Tensor | None = None
        """Per-world level in ``performance`` mode (``[N]`` long, CPU), set by :meth:`init_worlds`."""

    @property
    def per_world(self) -> bool:
        return self.cfg.enabled and self.cfg.mode == "performance"

    def init_worlds(self, n: int, generator: torch.Generator | None = None) -> None:
        """Per-world levels (``performance`` mode), all 0 until the stairs phase starts them."""
        self._generator = generator
        if self.per_world and self.world_levels is None:
            self.world_levels = torch.zeros(n, dtype=torch.long)
            if self.level >= 0:
                self._start_levels()

    def _start_levels(self) -> None:
        """Each world's first stairs level, drawn from ``0..init_max_level`` (all 0 by default)."""
        top = self.cfg.init_max_level
        if top > 0:
            self.world_levels.copy_(torch.randint(0, top + 1, self.world_levels.shape, generator=self._generator))
        else:
            self.world_levels.zero_()

    def report(self, ids: torch.Tensor, distance: torch.Tensor, commanded: torch.Tensor) -> torch.Tensor:
        """Move worlds ``ids`` (non-flat, finishing an episode) up or down; returns the ids whose level changed.

        ``distance``: how far each robot walked along its heading [m]; ``commanded``: how far its
        commands asked it to walk over the same steps [m].
        """
        if not self.per_world or self.level < 0 or not len(ids):
            return ids[:0]
        top = len(self.cfg.levels) - 1
        old = self.world_levels[ids]
        up = distance >= self.cfg.promote_distance
        down = ~up & (distance < self.cfg.demote_fraction * commanded)
        new = (old + up.long() - down.long()).clamp(0, top)
        self.world_levels[ids] = new
        return ids[new != old]

    def world_height_range(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Riser range [m] per world in ``performance`` mode: the band between its level and the one below."""
        levels = torch.tensor(self.cfg.levels)
        k = self.world_levels[ids]
        hi = levels[k]
        lo = torch.where(k > 0, levels[(k - 1).clamp(min=0)], torch.full_like(hi, self.cfg.min_height)).clamp(max=hi)
        return lo, hi

    def mean_height(self) -> float:
        """Mean top riser over all worlds' levels [m] (``performance`` mode), for progress logs."""
        return (
            float(torch.tensor(self.cfg.levels)[self.world_levels].mean())
            if self.world_levels is not None
            else float("nan")
        )

    def _level_for(self, frames: int) -> int:
        """-1 during the flat phase, else the stair level index."""
        if not self.cfg.enabled:
            return len(self.cfg.levels) - 1
        if frames < self.cfg.flat_steps:
            return -1
        if self.cfg.mode == "performance":
            return 0  # the stairs phase; heights then follow each world's own level
        return min((frames - self.cfg.flat_steps) // self.cfg.level_steps, len(self.cfg.levels) - 1)

    def update(self, frames: int) -> bool:
        """Set the number of collected steps; return True when the level changed."""
        if frames < 0:
            raise ValueError(f"collected frames = {frames}; expected >= 0")
        self.frames = int(frames)
        level = self._level_for(self.frames)
        changed = level != self.level
        if self.per_world and self.world_levels is not None and self.level < 0 <= level:
            self._start_levels()  # the stairs phase begins (also when resuming from a flat-phase checkpoint)
        self.level = level
        return changed

    def mix(self) -> dict[str, float]:
        """Terrain mix at the current level."""
        if not self.cfg.enabled:
            return dict(self.final_mix)
        others = {k: w for k, w in self.final_mix.items() if k != "flat" and w > 0}
        if self.level < 0 or not others:
            return {"flat": 1.0}
        total = sum(others.values())
        mix = {k: (1 - self.flat_fraction) * w / total for k, w in others.items()}
        mix["flat"] = self.flat_fraction
        return mix

    def height_range(self, default: tuple[float, float]) -> tuple[float, float]:
        """Riser height range [m] at the current level."""
        if not self.cfg.enabled:
            return default
        top = self.cfg.levels[max(self.level, 0)]
        return (min(self.cfg.min_height, top), top)

    def state_dict(self) -> dict:
        state = {"frames": self.frames, "level": self.level}
        if self.world_levels is not None:
            state["world_levels"] = self.world_levels.tolist()
        return state

    def load_state_dict(self, state: dict, warn: bool = True) -> None:
        """Restore a saved state. ``warn=False`` keeps quiet about a level that this config would put
        elsewhere (every worker process of one run restores the same state; one of them warns)."""
        if not {"frames", "level"} <= set(state):
            raise ValueError(f"curriculum state {state!r}; expected keys 'frames' and 'level'")
        self.frames = int(state["frames"])
        self.level = int(state["level"])
        expected = self._level_for(self.frames)
        if expected != self.level and warn:
            # A resume with another flat_steps / level_steps rewrites the run's curriculum history
            # without failing: a checkpoint saved on stairs goes back to flat ground (and its worlds'
            # levels start again when the stairs come back), or the reverse.
            log.warning(
                "resumed curriculum was at level %d after %d frames; this config (flat_steps=%d, "
                "level_steps=%d) puts those frames at level %d, where the run continues "
                "(-1: the flat phase)",
                self.level,
                self.frames,
                self.cfg.flat_steps,
                self.cfg.level_steps,
                expected,
            )
        if self.world_levels is not None and "world_levels" in state:
            levels = torch.as_tensor(state["world_levels"], dtype=torch.long)
            if levels.shape != self.world_levels.shape:
                raise ValueError(
                    f"curriculum state has {levels.numel()} world levels; this env has {self.world_levels.numel()} worlds"
                )
            self.world_levels.copy_(levels.clamp(0, len(self.cfg.levels) - 1))
