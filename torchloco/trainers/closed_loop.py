"""The steps the lifelong and prism stages are made of: collect logs, train ``g_i``, evaluate on held-out
staircases, draw success by round; each step resumable.

A step writes its outputs, then its summary JSON (write, then rename); a step whose summary exists is done
and is not run again (:func:`run_step`). The steps call the collect, cms and eval stages in-process with
configs built from the orchestrating stage's own (``env``, ``data``, ``cms``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import torch

from torchloco.configutil import cfg_get, to_container, write_json


def config_from(cls: type, node: Any, where: str) -> Any:
    """Dataclass ``cls`` from a mapping / OmegaConf node; unknown keys raise, naming them and ``where``."""
    values = dict(to_container(node) or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; expected some of {sorted(names)}")
    return cls(**values)


@dataclass
class HeldOut:
    """Where a vision system is evaluated: staircases the collection never walks (another seed, other risers,
    other treads)."""

    seed: int | list[int] = 1000
    """Seed of the held-out env (terrain draws, randomisation, commands), never a collection's seed; a list
    evaluates ``episodes`` on each and reports their mean (:func:`merge_seeds`)."""
    kinds: list[str] | None = field(default_factory=lambda: ["stairs_up", "stairs_down"])
    stair_height: list[float] | None = field(default_factory=lambda: [0.10, 0.17])
    """[m] Riser range, drawn per robot with ``seed``."""
    step_lengths: list[float] = field(default_factory=lambda: [0.35, 0.45, 0.55])
    """[m] Treads; none may be one of the collection's (``env.terrain.step_lengths``)."""
    episodes: int = 64
    num_envs: int | None = None
    """Robots at once; None: ``min(episodes, 128)`` (each robot keeps its staircase)."""
    num_workers: int | str = 1
    """Env processes (``num_envs`` must split over them); ``auto``: one per core on the CPU."""
    command: list[float] | None = None
    """Fixed ``[vx [m/s], wz [rad/s]]``; None: the env's command rule on stairs."""
    success_fraction: float = 0.99
    terminations: str = "training"
    """What ends an episode as a fall (``eval.terminations``): ``training``, the env's rules, yaw limit included;
    ``released``, the released evaluation's, which Table I and the paper's simulated numbers use."""

    def __post_init__(self) -> None:
        if isinstance(self.seed, tuple):
            self.seed = list(self.seed)
        seeds = self.seeds
        if not seeds or any(type(v) is not int for v in seeds) or len(set(seeds)) < len(seeds):
            raise ValueError(f"heldout.seed = {self.seed!r}; expected an integer or a list of distinct integers")
        self.step_lengths = [float(v) for v in self.step_lengths]
        if not self.step_lengths:
            raise ValueError("heldout.step_lengths is empty; expected tread lengths [m], e.g. [0.35, 0.45, 0.55]")
        self.eval_node()  # the eval stage's own checks, now rather than after a day of collection

    @property
    def seeds(self) -> list[int]:
        """The held-out seeds, one or several."""
        return list(self.seed) if isinstance(self.seed, list) else [self.seed]

    def eval_node(self) -> dict[str, Any]:
        from torchloco.eval.run import eval_config

        node = {
            "episodes": self.episodes,
            "num_envs": self.num_envs,
            "kinds": self.kinds,
            "stair_height": self.stair_height,
            "command": self.command,
            "success_fraction": self.success_fraction,
            "terminations": self.terminations,
            "num_workers": 1 if self.num_workers == "auto" else self.num_workers,
        }
        eval_config(node)
        return node


def heldout_env(env_node: dict, heldout: HeldOut, seed: int | None = None) -> dict:
    """``env_node`` on the held-out staircases: their treads and ``seed`` (default: the first held-out seed;
    kinds and risers go through ``eval``)."""
    node = dict(env_node)
    node["terrain"] = {**dict(node.get("terrain") or {}), "step_lengths": list(heldout.step_lengths)}
    node["seed"] = heldout.seeds[0] if seed is None else seed
    return node


def check_heldout(env_node: dict, heldout: HeldOut, collect_seeds: list[int]) -> None:
    """Raise a ValueError naming the values if the held-out staircases share a seed or a tread with the collection."""
    from torchloco.envs import EnvConfig

    treads = [float(v) for v in EnvConfig.from_mapping(env_node).terrain.step_lengths]
    shared = sorted({round(v, 6) for v in heldout.step_lengths} & {round(v, 6) for v in treads})
    if shared:
        raise ValueError(
            f"heldout.step_lengths {heldout.step_lengths} share {shared} with the collection's treads "
            f"(env.terrain.step_lengths = {treads}); expected tread lengths the collection never walks"
        )
    shared_seeds = sorted(set(heldout.seeds) & set(collect_seeds))
    if shared_seeds:
        raise ValueError(
            f"heldout.seed = {heldout.seed} shares {shared_seeds} with the collections (they use seeds "
            f"{collect_seeds[0]}..{collect_seeds[-1]}); expected other seeds"
        )
    EnvConfig.from_mapping(heldout_env(env_node, heldout))  # its own checks (treads >= 0.15 m ...)


# ----------------------------------------------------------------------------------------------
# resumable steps
# ----------------------------------------------------------------------------------------------
def system_source(value: str) -> str:
    """``value`` as a system file can hold it from any folder: ``pretrained:NAME`` as is, a path made absolute."""
    from torchloco.pretrained import PREFIX

    return value if value.startswith(PREFIX) else os.path.abspath(value)


def read_json(path: Path) -> dict | None:
    """The JSON at ``path``, None when absent."""
    path = Path(path)
    return json.loads(path.read_text()) if path.is_file() else None


def run_step(path: Path, fn: Callable[[], dict]) -> tuple[dict, bool]:
    """``(summary, ran)``: the summary at ``path`` if that step is done, else ``fn()``'s, written there last."""
    done = read_json(path)
    if done is not None:
        return done, False
    write_json(path, fn())
    return read_json(path), True  # as a resumed run reads it (strict JSON: NaN as None)


def in_step(where: str, fn: Callable[[], Any]) -> Any:
    """``fn()``, with a bad-input error (ValueError, FileNotFoundError, RuntimeError such as CheckpointError)
    re-raised as the same type with ``where`` (the round and step) in front of its message."""
    try:
        return fn()
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        try:
            named = type(err)(f"{where}: {err}")
        except Exception:  # an error type that takes other arguments keeps its own message
            raise err from None
        raise named from err


# ----------------------------------------------------------------------------------------------
# collect, train, evaluate
# ----------------------------------------------------------------------------------------------
def collect_logs(
    policy: str | Path, out_dir: Path, env_node: dict, collect_node: dict, *, seed: int, device: str, prefix: str
) -> dict:
    """``+stage=collect`` of ``policy`` into ``out_dir`` (emptied first: a collection without its summary was
    cut short, and nothing has trained on its runs)."""
    from torchloco.trainers.collect import run

    out = Path(out_dir)
    if out.exists():
        shutil.rmtree(out)
    node = {**collect_node, "policy": str(policy), "out_dir": str(out), "name_prefix": prefix}
    return run({"seed": seed, "device": device, "env": {**env_node, "seed": seed}, "collect": node})


def train_vision(
    cfg: Any,
    logs: list[str | Path],
    out_dir: Path,
    *,
    seed: int,
    threads: int,
    buffer_dir: Path | None = None,
    finetune: dict | None = None,
    data: dict | None = None,
    cms: dict | None = None,
) -> dict:
    """``+stage=cms`` on ``logs`` with ``cfg``'s ``data`` and ``cms`` nodes (``data`` and ``cms`` override them);
    ``finetune``: ``{checkpoint, last_k, epochs}``. ``threads``: torch threads when ``cms.num_threads`` is null
    (a collection before set them to one)."""
    from omegaconf import OmegaConf

    from torchloco.trainers.cms import run

    data_node = {
        **dict(to_container(cfg_get(cfg, "data")) or {}),
        **(data or {}),
        "logs": [str(p) for p in logs],
        "buffer_dir": str(buffer_dir) if buffer_dir else None,
    }
    cms_node = {**dict(to_container(cfg_get(cfg, "cms")) or {}), **(cms or {}), "out_dir": str(out_dir)}
    if finetune:
        cms_node["finetune"] = {**dict(cms_node.get("finetune") or {}), **finetune}
    if not cms_node.get("num_threads"):
        torch.set_num_threads(int(threads))
    node = OmegaConf.create(
        {"seed": seed, "device": str(cfg_get(cfg, "device", "cpu")), "data": data_node, "cms": cms_node}
    )
    return run(node)


def evaluate_policy(policy: str | Path, env_node: dict, heldout: HeldOut, device: str) -> dict:
    """The eval stage's summary of ``policy`` on the held-out staircases."""
    from torchloco.envs.make import resolve_workers
    from torchloco.eval.run import run

    ev = {**heldout.eval_node(), "checkpoint": str(policy), "num_workers": resolve_workers(heldout.num_workers, device)}
    summaries = [
        run({"seed": seed, "device": device, "env": heldout_env(env_node, heldout, seed), "eval": ev})
        for seed in heldout.seeds
    ]
    return summaries[0] if len(summaries) == 1 else merge_seeds(summaries, heldout.seeds)


SUMMED = ("episodes", "steps", "seconds")
"""Fields of an eval summary that :func:`merge_seeds` adds up over seeds."""


def merge_seeds(summaries: list[dict], seeds: list[int]) -> dict:
    """One eval summary for several held-out seeds of as many episodes each: the counts and times in
    :data:`SUMMED` added up, every other number that differs between seeds (a measurement) averaged, what
    they share (the settings) kept as it is, ``settings.seed`` the list of seeds, and each seed's own
    success in ``per_seed``."""

    def merged(items: list, key: str | None = None) -> Any:
        if all(isinstance(i, dict) for i in items):
            return {
                k: merged([i[k] for i in items], k) if all(k in i for i in items) else v for k, v in items[0].items()
            }
        if all(isinstance(i, (int, float)) and not isinstance(i, bool) for i in items):
            if key in SUMMED:
                return sum(items)
            return items[0] if all(i == items[0] for i in items) else sum(items) / len(items)
        return items[0]

    out = merged(summaries)
    if isinstance(out.get("settings"), dict):
        out["settings"] = {**out["settings"], "seed": list(seeds)}
    return {**out, "seeds": list(seeds), "per_seed": [{"seed": k, **success_of(s)} for k, s in zip(seeds, summaries)]}


def success_of(summary: dict) -> dict[str, Any]:
    """The success numbers of an eval summary: overall, climbing (up-hill episodes that gained height), per kind."""
    return {
        "success_rate": summary.get("success_rate"),
        "success_rate_climbing": summary.get("success_rate_climbing"),
        "by_kind": {k: v.get("success_rate") for k, v in (summary.get("by_kind") or {}).items()},
        "episodes": summary.get("episodes"),
        "distance": summary.get("distance"),
    }


# ----------------------------------------------------------------------------------------------
# figures
# ----------------------------------------------------------------------------------------------
def plot_rounds(
    path: Path,
    x: list,
    series: dict[str, list],
    *,
    xlabel: str,
    title: str,
    lines: dict[str, float] | None = None,
    lower: tuple[str, list] | None = None,
) -> Path | None:
    """Success by round: ``series`` (label -> values per ``x``), dashed reference ``lines``, and an optional
    lower panel (label, values). Written to a temp file, then renamed; None (with a note) without matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        print(f"note: no figure {path}: matplotlib is missing (pip install -e '.[figures]')", flush=True)
        return None
    # the legend goes beside the axes, where it hides no point; equal values stay visible: each series has its
    # own marker, the first (the headline) thick and large beneath the others, each reference line its own dash
    # and its value
    fig = Figure(figsize=(8.6, 5.0 if lower else 3.6), layout="constrained")
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1]) if lower else [fig.subplots()]
    ax = axes[0]
    markers = "osv^Dp"
    for i, (label, ys) in enumerate(series.items()):
        pts = [(a, b) for a, b in zip(x, ys) if b is not None]
        if pts:
            first = i == 0
            ax.plot(*zip(*pts), marker=markers[i % len(markers)], ms=8 if first else 5, lw=2.4 if first else 1.2,
                    zorder=2 if first else 3, label=label)  # fmt: skip
    dashes = ["--", ":", "-.", (0, (6, 2, 1, 2, 1, 2))]
    for j, (label, y) in enumerate((lines or {}).items()):
        if y is not None:
            ax.axhline(y, ls=dashes[j % len(dashes)], lw=1.3, color=f"C{len(series) + j}", label=f"{label}: {pct(y)}")
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("success rate")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if lower:
        label, ys = lower
        pts = [(a, b) for a, b in zip(x, ys) if b is not None]
        if pts:
            axes[1].plot(*zip(*pts), marker="s", color="0.3")
        axes[1].set_ylabel(label, fontsize=9)
        axes[1].grid(alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    axes[-1].set_xticks(list(x))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    canvas.print_figure(str(tmp), dpi=120)
    os.replace(tmp, path)
    return path


def pct(v: float | None) -> str:
    """A rate as a whole percentage for the progress lines (``n/a`` when unknown)."""
    return "n/a" if v is None else f"{100 * v:.0f}%"


def num(v: float | None, digits: int = 4) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"
