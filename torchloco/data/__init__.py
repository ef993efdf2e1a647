"""Rollout logs (native memmap and the authors' CSV + JPEG format) and the CMS buffer.

Nothing here imports the simulator: logs written on a real robot are read the same way.
"""

from torchloco.data.authors import read_authors, write_authors
from torchloco.data.buffer import CMSBuffer
from torchloco.data.io import detect_format, find_runs, read_run
from torchloco.data.labels import LabelConfig, label_indices, travelled_distance
from torchloco.data.log import LogFormatError, RolloutLog, validate_log
from torchloco.data.native import RolloutWriter, read_native, write_native
from torchloco.data.samples import TARGETS, SampleConfig, make_samples, target_names
from torchloco.data.savgol import savgol_filter

__all__ = [
    "CMSBuffer",
    "LabelConfig",
    "LogFormatError",
    "RolloutLog",
    "RolloutWriter",
    "SampleConfig",
    "TARGETS",
    "detect_format",
    "find_runs",
    "label_indices",
    "make_samples",
    "read_authors",
    "read_native",
    "read_run",
    "savgol_filter",
    "target_names",
    "travelled_distance",
    "validate_log",
    "write_authors",
    "write_native",
]
