"""The terrain side of the curriculum inside one env: which worlds get new terrain, of which kind and
riser range, when the level changes, an episode is graded or a run resumes.

:class:`~torchloco.envs.curriculum.Curriculum` decides levels from frame counts (and, in performance
mode, per world from how far its robot walked); this class turns them into terrain: worlds marked
stale get new terrain at their next reset, a world whose level an episode moved keeps its kind, and
the state saved in checkpoints names each world's kind.

The env is typed by its base class here: naming :class:`~torchloco.envs.locomotion.LocomotionEnv`
would import it back (an import cycle).
"""

from __future__ import annotations

import logging

import torch
from torchrl.envs import EnvBase

from torchloco.envs.curriculum import Curriculum
from torchloco.sim.config import TERRAIN_KINDS
from torchloco.sim.terrain import KIND_INDEX, sample_terrain, split_mix

log = logging.getLogger("torchloco.envs.locomotion")


class TerrainCurriculum:
    """Curriculum bookkeeping of ``env``'s worlds (CPU tensors: no device sync)."""

    def __init__(self, env: EnvBase):
        cfg = env.cfg
        self.env = env
        self.curriculum = Curriculum(cfg.curriculum, cfg.terrain.mix)
        self.curriculum.init_worlds(cfg.num_envs, env._generator)
        self.stale = torch.zeros(cfg.num_envs, dtype=torch.bool)
        """Worlds that get new terrain at their next reset."""
        # The kind a stale world keeps at its next new terrain (-1: drawn from the mix): a performance
        # level is earned on one kind, so a world whose level moved (or a resumed one) keeps its kind.
        self.next_kind = torch.full((cfg.num_envs,), -1, dtype=torch.long)

    @property
    def grading(self) -> bool:
        """Whether finished episodes move per-world levels (performance mode, past the flat phase)."""
        return self.curriculum.per_world and self.curriculum.level >= 0

    def initial_terrain(self):
        """Terrain for every world of a new env."""
        n = self.env.cfg.num_envs
        return sample_terrain(
            self.env.cfg.terrain,
            n,
            self.env._generator,
            kinds=self.kinds(n),
            height_range=self.height_range(torch.arange(n)),
        )

    def kinds(self, n: int) -> list[str]:
        """Kinds for ``n`` worlds: exact proportions for the whole batch, weighted draws for the few
        worlds that reset together after a level change (else a lone reset always got the heaviest kind)."""
        g = self.env._generator
        mix = self.curriculum.mix()
        if n == self.env.cfg.num_envs:
            kinds = split_mix(mix, n)
            perm = torch.randperm(n, generator=g).tolist()
            return [kinds[i] for i in perm]
        names = list(mix)
        weights = torch.tensor([mix[k] for k in names], dtype=torch.float)
        draws = torch.multinomial(weights, n, replacement=True, generator=g)
        return [names[i] for i in draws.tolist()]

    def height_range(self, ids: torch.Tensor):
        """Riser range for worlds ``ids``: their own levels' bands in the performance stairs phase."""
        if self.grading:
            return self.curriculum.world_height_range(ids)
        return self.curriculum.height_range(self.env.cfg.terrain.step_height)

    def update(self, frames: int) -> bool:
        """``frames`` steps collected in all; on a level change every world gets new terrain as it resets."""
        cur = self.curriculum
        changed = cur.update(frames)
        if changed:
            self.renew_all()
            risers = (
                "per world, from %.2f m" % cur.cfg.levels[0]
                if cur.per_world
                else cur.height_range(self.env.cfg.terrain.step_height)
            )
            log.info("curriculum level %d: mix %s, risers %s", cur.level, cur.mix(), risers)
        return changed

    def state_dict(self) -> dict:
        state = self.curriculum.state_dict()
        if "world_levels" in state:  # per-world levels belong to the worlds' kinds (None: terrain not yet renewed)
            state["world_kinds"] = [
                None if stale else k for k, stale in zip(self.env.terrain_kinds(), self.stale.tolist())
            ]
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore the curriculum; per-world levels saved from several workers are sliced by this worker's rank."""
        n = self.env.cfg.num_envs
        levels, kinds = state.get("world_levels"), state.get("world_kinds")
        rank = self.env.cfg.episode_id_offset
        if levels is not None and len(levels) != n:
            state = {**state, "world_levels": list(levels)[rank * n : (rank + 1) * n]}
        if kinds is not None:
            kinds = list(kinds)[rank * n : (rank + 1) * n] if len(kinds) != n else list(kinds)
            unknown = sorted(set(kinds) - set(KIND_INDEX) - {None})
            if len(kinds) != n or unknown:
                raise ValueError(
                    f"curriculum state has {len(kinds)} terrain kinds for this env's {n} worlds"
                    + (f", unknown {unknown}" if unknown else "")
                    + f"; expected some of {TERRAIN_KINDS}"
                )
        cur = self.curriculum
        old = cur.level
        cur.load_state_dict(state, warn=rank == 0)  # one warning per run, not per worker
        if cur.level != old or (levels is not None and cur.per_world):
            self.renew_all(kinds if cur.per_world else None)
            if kinds and rank == 0 and self.grading:
                self._warn_if_mix_differs(kinds)

    def _warn_if_mix_differs(self, kinds: list[str | None]) -> None:
        """A resumed world keeps the kind that earned its level, and kinds are drawn again only when a
        phase changes: a resume under another flat share would otherwise go on with the old one unsaid."""
        known = [k for k in kinds if k is not None]
        if not known:
            return
        saved = sum(k == "flat" for k in known) / len(known)
        wanted = self.curriculum.mix().get("flat", 0.0)
        # the kinds were drawn from the mix a few worlds at a time: allow four standard deviations
        tolerance = 0.02 + 4 * (wanted * (1 - wanted) / len(known)) ** 0.5
        if abs(saved - wanted) > tolerance:
            log.warning(
                "resumed worlds keep their saved terrain kinds: %.0f%% flat, not the %.0f%% that this "
                "config's mix / curriculum.flat_fraction gives (kinds are drawn again only at a new "
                "curriculum phase); start a fresh run for another flat share",
                100 * saved,
                100 * wanted,
            )

    def renew_all(self, kinds: list[str | None] | None = None) -> None:
        """Every world gets new terrain at its next reset: of ``kinds[i]`` (a resumed level keeps the
        kind that earned it), else of a kind drawn from the current mix (``None``: draw)."""
        self.stale[:] = True
        if kinds:
            self.next_kind.copy_(torch.tensor([-1 if k is None else KIND_INDEX[k] for k in kinds]))
        else:
            self.next_kind.fill_(-1)

    def grade(self, ids: torch.Tensor) -> None:
        """Performance curriculum: worlds ``ids`` (CPU, finishing an episode) on stairs or other non-flat
        ground move a level up or down by how far their robot walked; those that moved get new terrain
        as they reset."""
        if not self.grading:
            return
        env = self.env
        kind = env.sim.terrain.kind
        graded = ids[kind[ids] != KIND_INDEX["flat"]]
        if not len(graded):
            return
        dev_ids = graded.to(env.device)
        walked = torch.cat([env._state["odometry"][dev_ids], env._state["cmd_odometry"][dev_ids]], -1).cpu()
        moved = self.curriculum.report(graded, walked[:, 0], walked[:, 1])
        # A world already waiting for a fresh draw (a new phase, a resume without kinds) keeps
        # waiting: were the movers (mostly robots walking down) to keep their kinds while the
        # others drew new ones, the mix would drift towards the kinds whose levels move.
        settled = moved[~self.stale[moved]]
        self.next_kind[settled] = kind[settled]
        self.stale[moved] = True

    def renew_due(self, ids: torch.Tensor) -> torch.Tensor:
        """New terrain on the simulator for those of worlds ``ids`` (CPU, resetting) that are stale;
        returns their ids."""
        env = self.env
        stale = ids[self.stale[ids]]
        if len(stale):
            kinds = self.kinds(len(stale))
            # Walking 2.5 m down stairs promotes a world too: had it drawn a new kind, up-stairs
            # worlds would get the risers won going down.
            kinds = [TERRAIN_KINDS[c] if c >= 0 else k for c, k in zip(self.next_kind[stale].tolist(), kinds)]
            self.next_kind[stale] = -1
            params = sample_terrain(
                env.cfg.terrain, len(stale), env._generator, kinds=kinds, height_range=self.height_range(stale)
            )
            env.sim.set_terrain(stale, params)
            self.stale[stale] = False
        return stale

    def level_summary(self) -> str:
        """The performance curriculum's levels in words: mean top riser of the graded worlds, the share
        at the highest level, and the mean per terrain kind (up and down stairs climb apart)."""
        kind = self.env.sim.terrain.kind
        levels = self.curriculum.cfg.levels
        heights = torch.tensor(levels)[self.curriculum.world_levels]
        graded = kind != KIND_INDEX["flat"]
        if not bool(graded.any()):
            return "no graded worlds"
        top = 100.0 * float((heights[graded] == levels[-1]).float().mean())
        per_kind = ", ".join(
            f"{name} {float(heights[kind == KIND_INDEX[name]].mean()):.3f} m"
            for name in TERRAIN_KINDS
            if name != "flat" and bool((kind == KIND_INDEX[name]).any())
        )
        return (
            f"top riser per world {float(heights[graded].mean()):.3f} m on average "
            f"({top:.0f}% at the highest level; {per_kind})"
        )
