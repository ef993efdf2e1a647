"""The CMS buffer: every labelled sample collected so far, on disk, growing run by run.

A TorchRL ``TensorDictReplayBuffer`` on ``LazyMemmapStorage`` holds the samples of
:func:`torchloco.data.samples.make_samples`; a run table (name, sample range, label report) says
which rows came from which run so that training can split by run. ``dumps(dir)`` / ``loads(dir)``
persist both, so the lifelong loop adds each day's runs to the same buffer::

    buf = CMSBuffer(capacity=100_000, sample_cfg=SampleConfig(height=60, width=80))
    buf.add_run(read_run("logs/rollout_1"))
    buf.dumps("cms_buffer")                      # atomic: a crash keeps the previous dump
    buf = CMSBuffer.loads("cms_buffer")          # later: same config, same rows
    batch = buf.get(buf.indices(["rollout_1"])[:32])

The buffer never overwrites: adding a run beyond ``capacity`` is an error (raise the capacity).
"""

from __future__ import annotations

import json
import shutil
import tempfile
import weakref
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer

from torchloco import keys as K
from torchloco.data.log import RolloutLog
from torchloco.configutil import write_json
from torchloco.data.samples import SampleConfig, make_samples, target_names

RUNS_JSON = "cms_runs.json"


def recover_dump(path) -> bool:
    """Put the previous dump back at ``path`` if a crash between :meth:`CMSBuffer.dumps`' two renames left
    it aside (``.NAME.old``) and ``path`` missing; True if it did. A directory cannot replace another in
    one rename, so ``dumps`` moves the old one aside first."""
    path = Path(path)
    old = path.with_name(f".{path.name}.old")
    if path.exists() or not (old / RUNS_JSON).is_file():
        return False
    old.rename(path)
    return True


class CMSBuffer:
    """Labelled CMS samples of many runs, memory-mapped on disk.

    Args:
        capacity: the most samples it will hold.
        sample_cfg: how samples are cut (resolution, spacing, history, targets, label rule); every
            run of a buffer uses the same one.
        scratch_dir: where the memmap files live. By default a temp dir that the buffer owns and
            removes when it is garbage-collected or the interpreter exits (persist with :meth:`dumps`);
            a given ``scratch_dir`` is left in place unless ``remove_scratch``.
        batch_size: default batch of :meth:`sample`.
        remove_scratch: remove the scratch dir with the buffer (default: only the temp dir it made
            itself). For a working copy next to other outputs, e.g. a dir the caller just created.
    """

    def __init__(
        self,
        capacity: int,
        sample_cfg: SampleConfig | None = None,
        scratch_dir=None,
        batch_size: int = 32,
        remove_scratch: bool | None = None,
    ):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.sample_cfg = sample_cfg or SampleConfig()
        if remove_scratch is None:
            remove_scratch = scratch_dir is None
        if scratch_dir is None:
            scratch_dir = tempfile.mkdtemp(prefix="cms_buffer_")
        if remove_scratch:
            # Without this every default buffer (and every re-homing in ``loads``) left a copy of
            # its samples, frames included, in /tmp for good.
            self._cleanup = weakref.finalize(self, shutil.rmtree, scratch_dir, ignore_errors=True)
        self._scratch = scratch_dir
        self.rb = TensorDictReplayBuffer(
            storage=LazyMemmapStorage(self.capacity, scratch_dir=self._scratch), batch_size=batch_size
        )
        self.runs: list[dict] = []

    # --- filling -------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.rb)

    @property
    def run_names(self) -> list[str]:
        return [r["name"] for r in self.runs]

    @property
    def target_names(self) -> list[str]:
        return target_names(self.sample_cfg.targets)

    def add_run(self, log: RolloutLog, name: str | None = None) -> dict:
        """Label ``log``, append its samples and return its report (samples, drops, label mode).

        Raises:
            ValueError: the run is already in the buffer, or it would not fit.
        """
        name = name or log.name
        if name in self.run_names:
            raise ValueError(f"run {name!r} is already in the CMS buffer (runs are added once)")
        samples, info = make_samples(log, self.sample_cfg, run_index=len(self.runs))
        n = samples.batch_size[0]
        if len(self) + n > self.capacity:
            raise ValueError(
                f"run {name!r} adds {n} samples to {len(self)}: over the buffer capacity {self.capacity}; "
                "raise data.buffer_capacity"
            )
        start = len(self)
        if n:
            self.rb.extend(samples)
        # the camera rate gives the frame spacing its time span: g_i is tied to it (trainers/cms.py)
        info = {**info, "name": name, "start": start, "stop": start + n, "camera_rate": log.meta.get("camera_rate")}
        self.runs.append(info)
        return info

    # --- reading -------------------------------------------------------------------------------
    def indices(self, runs=None) -> torch.Tensor:
        """Row indices (int64) of the given run names (all runs when None)."""
        names = self.run_names if runs is None else list(runs)
        table = {r["name"]: r for r in self.runs}
        unknown = [r for r in names if r not in table]
        if unknown:
            raise KeyError(f"runs {unknown} are not in the CMS buffer; it has {self.run_names}")
        parts = [torch.arange(table[r]["start"], table[r]["stop"]) for r in names]
        return torch.cat(parts) if parts else torch.zeros(0, dtype=torch.int64)

    def get(self, idx: torch.Tensor) -> TensorDict:
        """Samples at row indices ``idx`` (a TensorDict ``[len(idx)]``, in memory)."""
        return self.rb[idx]

    def sample(self, batch_size: int | None = None) -> TensorDict:
        """A random batch over all runs (TorchRL's sampler)."""
        return self.rb.sample(batch_size)

    def label_stats(self, runs=None, eps: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of ``CMS_LABEL`` over the given runs (for z-scoring); a constant column gets std 1."""
        idx = self.indices(runs)
        if idx.numel() == 0:
            raise ValueError(f"no samples in runs {runs}: cannot compute target statistics")
        labels = self.rb.storage[idx].get(K.CMS_LABEL).to(torch.float64)
        mean = labels.mean(0)
        std = labels.std(0, unbiased=False) if idx.numel() > 1 else torch.ones_like(mean)
        std = torch.where(std > eps, std, torch.ones_like(std))
        return mean.float(), std.float()

    # --- persistence ---------------------------------------------------------------------------
    def dumps(self, path) -> Path:
        """Persist samples and run table to ``path`` (written aside, then swapped in)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        recover_dump(path)  # else the previous dump, left aside by a crash, would be deleted below
        tmp = path.with_name(f".{path.name}.tmp")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        if len(self):
            self.rb.dumps(tmp / "rb")
        write_json(
            tmp / RUNS_JSON,
            {"capacity": self.capacity, "sample_cfg": self.sample_cfg.to_dict(), "runs": self.runs, "size": len(self)},
            indent=1,
            strict=False,
        )
        old = path.with_name(f".{path.name}.old")
        if old.exists():
            shutil.rmtree(old)
        if path.exists():
            path.rename(old)
        tmp.rename(path)
        if old.exists():
            shutil.rmtree(old)
        return path

    @classmethod
    def loads(
        cls,
        path,
        scratch_dir=None,
        capacity: int | None = None,
        batch_size: int = 32,
        remove_scratch: bool | None = None,
    ) -> "CMSBuffer":
        """Load a buffer written by :meth:`dumps` (optionally with a larger capacity); ``scratch_dir`` and
        ``remove_scratch`` as in the constructor."""
        path = Path(path)
        recover_dump(path)
        meta_path = path / RUNS_JSON
        if not meta_path.is_file():
            raise FileNotFoundError(f"{path} is not a CMS buffer dump (no {RUNS_JSON})")
        meta = json.loads(meta_path.read_text())
        cap = max(int(capacity or 0), int(meta["capacity"]))
        buf = cls(
            cap,
            SampleConfig(**meta["sample_cfg"]),
            scratch_dir=scratch_dir,
            batch_size=batch_size,
            remove_scratch=remove_scratch,
        )
        if meta["size"]:
            if cap == int(meta["capacity"]):
                buf.rb.loads(path / "rb")
            else:  # re-home into the larger storage
                small = cls(int(meta["capacity"]), buf.sample_cfg, batch_size=batch_size)
                small.rb.loads(path / "rb")
                buf.rb.extend(small.rb.storage[torch.arange(meta["size"])])
                del small  # its temp scratch goes with it
        if len(buf) != meta["size"]:
            raise ValueError(f"{path}: holds {len(buf)} samples, its run table says {meta['size']}")
        buf.runs = meta["runs"]
        return buf

    def check_config(self, sample_cfg: SampleConfig) -> None:
        """Raise when ``sample_cfg`` differs from the buffer's (a buffer mixes one labelling only)."""
        mine, theirs = self.sample_cfg.to_dict(), sample_cfg.to_dict()
        if mine != theirs:
            diff = {k: (mine[k], theirs[k]) for k in mine if mine[k] != theirs.get(k)}
            raise ValueError(f"CMS buffer was built with other sample settings (buffer, asked): {diff}")
