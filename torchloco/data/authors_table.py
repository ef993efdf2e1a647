"""The CSV table of the authors' logger: a header of column names, then one row of numbers per step.

The released logger writes plain comma-separated numbers (no quoting) and flushes after every row,
so a run cut off by a crash or a power loss ends in a partial row: fewer values than the header,
an empty last value, or no line end. Only that last row is dropped (with a warning naming it);
anything wrong before it is an error naming the file and line.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchloco.data.log import LogFormatError

_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$|^\s*[-+]?(nan|inf)\s*$", re.IGNORECASE)


@dataclass
class Table:
    """A parsed CSV table.

    Attributes:
        header: the column names (stripped), in file order.
        data: float64 ``[rows, len(header)]``.
        lines: the 1-based file line of each data row (for error messages).
        dropped: ``"line N (...)"`` of a truncated last row that was dropped, else None.
        has_header: False when the file starts with numbers and took the default header.
    """

    header: list[str]
    data: np.ndarray
    lines: np.ndarray
    dropped: str | None = None
    has_header: bool = True


def _is_numeric_row(cells: list[str]) -> bool:
    return all(_NUMBER.match(c) for c in cells)


def read_table(path: Path, default_header: list[str]) -> Table:
    """Read ``path``; a file whose first row is numbers takes ``default_header`` (must match its width).

    Raises:
        LogFormatError: empty or undecodable file, a row of another width or with a value that is not
            a number anywhere but in the last row, a header-less file of another width.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise LogFormatError(f"{path}: not a text file ({err})") from None
    raw = text.splitlines()
    terminated = text.endswith(("\n", "\r"))
    entries = [(i + 1, line) for i, line in enumerate(raw) if line.strip()]
    if not entries:
        raise LogFormatError(f"{path}: empty file")
    first_line, first = entries[0]
    cells = [c.strip() for c in first.split(",")]
    if _is_numeric_row(cells):
        if len(cells) != len(default_header):
            raise LogFormatError(
                f"{path}: no header row and {len(cells)} columns on line {first_line}; expected a header or exactly "
                f"{len(default_header)} columns in the logger's order ({default_header[0]}, ..., {default_header[-1]})"
            )
        header, has_header = list(default_header), False
    else:
        header, has_header = cells, True
        entries = entries[1:]
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise LogFormatError(f"{path}: header line {first_line} repeats columns {dup}")
    width = len(header)
    rows = [line.split(",") for _, line in entries]
    lines = np.array([n for n, _ in entries], dtype=np.int64)

    dropped = None
    if rows:
        last, n_last = rows[-1], int(lines[-1])
        why = None
        if len(last) < width:
            why = f"{len(last)} of {width} values"
        elif len(last) == width and not _is_numeric_row(last):
            why = "a value that is not a number"
        elif len(last) == width and not terminated and n_last == len(raw):
            # the logger ends every row with a line end: without it the last value may be cut short
            why = "no line end"
        if why:
            dropped = f"line {n_last} ({why})"
            warnings.warn(f"{path}: dropping the truncated last row, {dropped}", stacklevel=3)
            rows, lines = rows[:-1], lines[:-1]
    for n, r in zip(lines.tolist(), rows):
        if len(r) != width:
            raise LogFormatError(f"{path}: line {n} has {len(r)} values, the header has {width}")
    try:
        data = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    except ValueError:
        for n, r in zip(lines.tolist(), rows):
            bad = [(header[j], c) for j, c in enumerate(r) if not _NUMBER.match(c)]
            if bad:
                raise LogFormatError(f"{path}: line {n}, column {bad[0][0]!r}: {bad[0][1]!r} is not a number") from None
        raise LogFormatError(f"{path}: values that are not numbers") from None
    return Table(header=header, data=data, lines=lines, dropped=dropped, has_header=has_header)
