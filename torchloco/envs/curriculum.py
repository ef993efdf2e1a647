"""Terrain curriculum as a function of collected steps, with state that checkpoints and resumes.

Flat ground only for ``flat_steps``; then the configured non-flat kinds (stairs, inclines, rough) with
riser heights from ``min_height`` to ``levels[k]``, the level rising every ``level_steps``, and
``flat_fraction`` of the worlds kept flat against forgetting.
"""

from __future__ import annotations

from torchloco.envs.config import CurriculumConfig


class Curriculum:
    def __init__(self, cfg: CurriculumConfig, final_mix: dict[str, float]):
        self.cfg = cfg
        self.final_mix = dict(final_mix)
        self.frames = 0
        self.level = self._level_for(0)

    def _level_for(self, frames: int) -> int:
        """-1 during the flat phase, else the stair level index."""
        if not self.cfg.enabled:
            return len(self.cfg.levels) - 1
        if frames < self.cfg.flat_steps:
            return -1
        return min((frames - self.cfg.flat_steps) // self.cfg.level_steps, len(self.cfg.levels) - 1)

    def update(self, frames: int) -> bool:
        """Set the number of collected steps; return True when the level changed."""
        if frames < 0:
            raise ValueError(f"collected frames = {frames}; expected >= 0")
        self.frames = int(frames)
        level = self._level_for(self.frames)
        changed = level != self.level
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
        mix = {k: (1 - self.cfg.flat_fraction) * w / total for k, w in others.items()}
        mix["flat"] = self.cfg.flat_fraction
        return mix

    def height_range(self, default: tuple[float, float]) -> tuple[float, float]:
        """Riser height range [m] at the current level."""
        if not self.cfg.enabled:
            return default
        top = self.cfg.levels[max(self.level, 0)]
        return (min(self.cfg.min_height, top), top)

    def state_dict(self) -> dict:
        return {"frames": self.frames, "level": self.level}

    def load_state_dict(self, state: dict) -> None:
        if not {"frames", "level"} <= set(state):
            raise ValueError(f"curriculum state {state!r}; expected keys 'frames' and 'level'")
        self.frames = int(state["frames"])
        self.level = int(state["level"])
