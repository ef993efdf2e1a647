"""Per-iteration statistics of collected batches: episode returns/lengths/falls, velocity tracking,
reward terms, and the one-line progress report."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase

from torchloco import keys
from torchloco.eval.metrics import cause_bits


@dataclass
class EpisodeStats:
    """Episodes that finished within one batch."""

    returns: list[float] = field(default_factory=list)
    """Undiscounted return of each finished episode (reward units)."""
    lengths: list[int] = field(default_factory=list)
    """Length of each finished episode [control steps]."""
    terminated: list[bool] = field(default_factory=list)
    """True if the episode ended by termination (a fall), False if truncated."""

    @property
    def count(self) -> int:
        return len(self.returns)

    def mean_return(self) -> float:
        return sum(self.returns) / self.count if self.count else math.nan

    def mean_length(self) -> float:
        return sum(self.lengths) / self.count if self.count else math.nan

    def fall_rate(self) -> float:
        """Terminated episodes / finished episodes (NaN when none finished)."""
        return sum(self.terminated) / self.count if self.count else math.nan


class RecentEpisodes:
    """The episodes that ended over the last iterations spanning the longest episode seen, for the progress
    line and the summary.

    Time-outs come in bursts: robots that started together time out together, so between bursts only falls
    end episodes and one iteration's fall share reads 100%. Over as many iterations as the longest episode
    lasts, every robot ends at least one episode, and the shares are the run's."""

    def __init__(self, max_window: int = 200) -> None:
        self._max_window = max(1, int(max_window))
        self._batches: deque[EpisodeStats] = deque()
        self._longest = 0
        self.window = 1
        """Iterations the statistics span now."""

    def add(self, ep: EpisodeStats, steps: int) -> None:
        """Add one iteration's episodes (``steps`` per robot)."""
        self._batches.append(ep)
        if ep.lengths:
            self._longest = max(self._longest, max(ep.lengths))
        self.window = min(self._max_window, max(1, math.ceil(self._longest / max(1, steps))))
        while len(self._batches) > self.window:
            self._batches.popleft()

    def stats(self) -> EpisodeStats:
        """The episodes of the window (none before the first :meth:`add`)."""
        b = self._batches
        return EpisodeStats(
            [r for e in b for r in e.returns], [n for e in b for n in e.lengths], [t for e in b for t in e.terminated]
        )


class EpisodeTracker:
    """Accumulates per-env returns and lengths across batches ``[*B, T]`` (time last)."""

    def __init__(self) -> None:
        self._ret: torch.Tensor | None = None
        self._len: torch.Tensor | None = None
        self.recent = RecentEpisodes()
        """The episodes of the last iterations, which the progress line and the summary report."""

    def state_dict(self) -> dict:
        """The running returns and lengths of the episodes not yet finished (kept for an exact resume)."""
        return {} if self._ret is None else {"ret": self._ret.clone(), "len": self._len.clone()}

    def load_state_dict(self, state: dict) -> None:
        self._ret = state["ret"].clone() if "ret" in state else None
        self._len = state["len"].clone() if "len" in state else None

    @torch.no_grad()
    def update(self, batch: TensorDictBase) -> EpisodeStats:
        """Add ``batch`` (collector output) and return the episodes that finished in it (also added to
        :attr:`recent`)."""
        steps = batch.shape[-1]
        reward = batch.get((keys.NEXT, keys.REWARD)).reshape(*batch.shape, -1).sum(-1).reshape(-1, steps).double()
        done = batch.get((keys.NEXT, keys.DONE)).reshape(-1, steps)
        term = batch.get((keys.NEXT, keys.TERMINATED), None)
        term = done if term is None else term.reshape(-1, steps)
        n = reward.shape[0]
        if self._ret is None or self._ret.shape[0] != n:
            self._ret = torch.zeros(n, dtype=torch.float64, device=reward.device)
            self._len = torch.zeros(n, dtype=torch.long, device=reward.device)
        stats = EpisodeStats()
        rets, lens, terms = [], [], []
        for t in range(steps):
            self._ret += reward[:, t]
            self._len += 1
            d = done[:, t]
            if d.any():
                rets.append(self._ret[d].clone())
                lens.append(self._len[d].clone())
                terms.append(term[d, t].clone())
                self._ret[d] = 0.0
                self._len[d] = 0
        if rets:
            stats.returns = torch.cat(rets).tolist()
            stats.lengths = torch.cat(lens).tolist()
            stats.terminated = torch.cat(terms).bool().tolist()
        self.recent.add(stats, steps)
        return stats


@torch.no_grad()
def batch_metrics(batch: TensorDictBase) -> dict[str, float]:
    """Means over a batch: reward per step, forward velocity and command [m/s], tracking error
    ``|vx - vx_cmd|`` [m/s], and each reward term under ``("next", *keys.REWARD_TERMS)``.
    Entries whose keys the batch lacks are left out."""
    out: dict[str, float] = {"reward_per_step": batch.get((keys.NEXT, keys.REWARD)).float().mean().item()}
    nxt = batch.get(keys.NEXT)
    vel = nxt.get(keys.BASE_LIN_VEL, None)
    cmd = batch.get(keys.COMMAND, None)
    if vel is not None:
        out["vx"] = vel[..., 0].float().mean().item()
    if cmd is not None:
        out["vx_cmd"] = cmd[..., 0].float().mean().item()
    if vel is not None and cmd is not None:
        out["vx_error"] = (vel[..., 0] - cmd[..., 0]).abs().float().mean().item()
    terms = nxt.get(keys.REWARD_TERMS, None)
    if terms is not None:
        for name, value in terms.items(include_nested=True, leaves_only=True):
            name = name if isinstance(name, str) else "/".join(name)
            out[f"reward_terms/{name}"] = value.float().mean().item()
    out.update(fall_causes(batch))
    return out


@torch.no_grad()
def fall_causes(batch: TensorDictBase) -> dict[str, float]:
    """``fall_causes/<rule>``: share of the episodes that ended in ``batch`` which that termination rule
    ended (``keys.TERMINATION_CAUSES``; truncated episodes count in the total). Empty without the key
    or when no episode ended."""
    nxt = batch.get(keys.NEXT)
    cause, done = nxt.get(keys.TERMINATION_CAUSE, None), nxt.get(keys.DONE, None)
    if cause is None or done is None:
        return {}
    bits = cause_bits(cause.reshape(-1))
    counts = torch.cat([done.reshape(-1).sum()[None], bits.sum(-1)]).tolist()  # one host sync
    if counts[0] == 0:
        return {}
    return {f"fall_causes/{name}": c / counts[0] for name, c in zip(keys.TERMINATION_CAUSES, counts[1:])}


def format_duration(seconds: float) -> str:
    """``3h05m``, ``4m12s`` or ``37s``."""
    if not math.isfinite(seconds):
        return "?"
    s = int(max(seconds, 0))
    if s >= 3600:
        return f"{s // 3600}h{(s % 3600) // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


def _fmt(x: float, spec: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def format_progress(
    stage: str, iteration: int, frames: int, steps_per_s: float, ep: EpisodeStats, m: dict[str, float], eta_s: float
) -> str:
    """The one-line progress report printed every iteration (``ep``: :meth:`RecentEpisodes.stats`)."""
    return (
        f"[{stage}] it {iteration} | {frames / 1e6:.3f}M frames | {steps_per_s:,.0f} steps/s"
        f" | return {_fmt(ep.mean_return(), '.2f')} | ep len {_fmt(ep.mean_length(), '.0f')}"
        f" | vx {_fmt(m.get('vx', math.nan), '.2f')}/{_fmt(m.get('vx_cmd', math.nan), '.2f')} m/s"
        f" | fall {_fmt(100 * ep.fall_rate(), '.0f')}% ({ep.count} ep) | ETA {format_duration(eta_s)}"
    )


def curriculum_metrics(state: dict) -> dict[str, float]:
    """What a curriculum state logs per iteration: ``curriculum_level`` (-1: flat phase) and, with
    per-world levels, their mean over all worlds and per graded terrain kind
    (``curriculum_mean_world_level_stairs_up``: up and down stairs climb their levels apart)."""
    out = {}
    if "level" in state:
        out["curriculum_level"] = float(state["level"])
    levels = state.get("world_levels")
    if levels:
        out["curriculum_mean_world_level"] = sum(levels) / len(levels)
        kinds = state.get("world_kinds") or []
        for kind in sorted({k for k in kinds if k not in (None, "flat")}):
            mine = [lv for lv, k in zip(levels, kinds) if k == kind]
            out[f"curriculum_mean_world_level_{kind}"] = sum(mine) / len(mine)
    return out


def note_physics_overflow(collection, last: dict, warned: bool, say) -> bool:
    """Add the simulator's dropped-contact share since the last log line to ``last`` (a host sync per log
    line); say so once per run (``warned``: already said) when it is above 0.1% (the physics is then not as
    configured). Returns whether it has been said."""
    if not collection.has_physics_overflow:
        return warned
    share = collection.physics_overflow()
    last["physics_overflow"] = share
    if share > 1e-3 and not warned:
        say(
            f"warning: the simulator dropped contacts or constraint rows in {100 * share:.2f}% "
            "of robot-substeps since the last line; raise +env.njmax / +env.nconmax (docs/simulation.md)"
        )
        return True
    return warned
