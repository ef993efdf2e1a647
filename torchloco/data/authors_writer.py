"""Write one run in the authors' format row by row, as their logger does, for a live recording.

:func:`torchloco.data.authors.write_authors` writes a finished :class:`RolloutLog` at once; a robot
records as it goes, and a crash must not lose what was already written. So, as the released logger:
the header first, then one line per control step, flushed (and fsynced) every ``flush_rows`` rows;
an image is written (to a temp name, then renamed) before the first row that names it. A run cut off
mid-line ends in a partial row, which :func:`~torchloco.data.authors.read_authors` drops with a warning.

Counters follow the logger: a row's ``frame_counter`` is 0 before the first image and the first
image is ``img/frame_00000001.jpg`` (the caller passes 0-based counters, as in a RolloutLog).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from torchloco.data.authors import _COUNTERS, _HEAD, _TAIL, CAMERAS, CSV_NAME, IMG_DIR, released_header


class AuthorsRunWriter:
    """Appends rows (and colour-camera images) to a new authors'-format run folder.

    Args:
        run_dir: the run folder to create (must not hold a ``proprioception.csv`` yet).
        z_dim, n_g1: latent widths of the header (:func:`~torchloco.data.authors.released_header`).
        flush_rows: rows between flushes to disk (100: one second at 100 Hz).
        jpeg_quality: of the images (lossy: a replay of them differs slightly from the live frames).
    """

    def __init__(self, run_dir, z_dim: int = 10, n_g1: int = 1, flush_rows: int = 100, jpeg_quality: int = 95) -> None:
        if not isinstance(flush_rows, int) or flush_rows < 1:
            raise ValueError(f"flush_rows = {flush_rows!r}; expected an integer >= 1")
        self.run_dir = Path(run_dir)
        self.header = released_header(z_dim, n_g1)
        self.groups = _HEAD + [("prop_latent", z_dim), ("control_latent", z_dim + n_g1 - 1)] + _TAIL
        self.flush_rows, self.jpeg_quality = flush_rows, int(jpeg_quality)
        csv_path = self.run_dir / CSV_NAME
        if csv_path.exists():
            raise FileExistsError(f"{str(csv_path)!r} exists; an authors' run folder is written once, pick a new one")
        (self.run_dir / IMG_DIR).mkdir(parents=True, exist_ok=True)
        self._file = open(csv_path, "w", newline="")
        self._file.write(",".join(self.header) + "\n")
        self.rows = self.frames = 0
        self._pending = 0
        self.flush()

    def add_frame(self, image: np.ndarray, counter: int) -> Path:
        """Write colour-camera image ``counter`` (0-based) as ``img/frame_{counter + 1:08d}.jpg``."""
        p = self.run_dir / IMG_DIR / CAMERAS["color"][1].format(int(counter) + 1)
        tmp = p.with_name(f".{p.name}.tmp{p.suffix}")
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(image), [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]):
            raise OSError(f"could not write {tmp}")
        os.replace(tmp, p)
        self.frames += 1
        return p

    def add_row(self, values: dict[str, np.ndarray | float | int], frame_counter: int = -1) -> None:
        """One step: ``values`` maps a column group (``rpy``, ``joint_angles``, ``prop_latent``, ...) to its
        values; a group left out is written as zeros. ``frame_counter`` is the 0-based counter of the
        latest image (-1: none yet)."""
        cells: list[str] = []
        for group, width in self.groups:
            if group == "frame_counter":
                cells.append(str(int(frame_counter) + 1))
                continue
            if group in _COUNTERS:
                cells.append("0")
                continue
            v = np.asarray(values.get(group, np.zeros(width)), np.float64).reshape(-1)
            if v.size != width:
                raise ValueError(f"column group {group!r} has {v.size} values; the header has {width}")
            cells += [repr(float(x)) for x in v]
        self._file.write(",".join(cells) + "\n")
        self.rows += 1
        self._pending += 1
        if self._pending >= self.flush_rows:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())
        self._pending = 0

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()
