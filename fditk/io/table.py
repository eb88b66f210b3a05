"""What every log reader shares: a log's format from its name, the checks of its file and
column names, and :class:`Table`, the numbers of a log in any format (CSV in
:mod:`fditk.io.logs`, Parquet/Feather in :mod:`fditk.io.arrow`, ROS bags in
:mod:`fditk.io.bags`)."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["LOG_SUFFIXES", "log_format", "check_file", "check_names", "Table"]

#: File suffixes of the log formats other than CSV (``log_format`` of each).
LOG_SUFFIXES = {".parquet": "parquet", ".pq": "parquet", ".feather": "feather",
                ".arrow": "feather", ".bag": "bag", ".db3": "bag", ".mcap": "bag"}


def log_format(path) -> str:
    """The format of a log by its name: ``"csv"``, ``"parquet"``, ``"feather"`` or ``"bag"``.

    A folder with a ``metadata.yaml`` is a ROS 2 bag; any suffix not in
    :data:`LOG_SUFFIXES` (``.csv``, ``.csv.gz``, ``.txt`` ...) is read as CSV.
    """
    path = Path(path)
    if path.is_dir() and (path / "metadata.yaml").is_file():
        return "bag"
    return LOG_SUFFIXES.get(path.suffix.lower(), "csv")


def check_file(path: Path):
    """A log must be an existing regular file (LogFormatError otherwise)."""
    if path.is_dir():
        raise LogFormatError(f"{path}: is a directory, not a log file; name a CSV file in it")
    if not path.exists():
        raise LogFormatError(f"{path}: no such file")
    if not path.is_file():
        raise LogFormatError(f"{path}: is not a regular file (a FIFO or a device?); fditk reads "
                             "logs from regular files")


def check_names(path, header):
    """Column names: none empty, none twice."""
    if "" in header:
        raise LogFormatError(f"{path}: empty column name in the header (column "
                             f"{[i + 1 for i, h in enumerate(header) if not h]})")
    dup = sorted(h for h, k in Counter(header).items() if k > 1)
    if dup:
        raise LogFormatError(f"{path}: duplicate column(s) {dup} in the header")


@dataclass
class Table:
    """The numbers of a log in any format: names and one ``(n,)`` float array per column."""

    path: Path
    header: list
    columns: list
    fmt: str = "csv"
    start_time: float | None = None
    #: every column name of the file, in file order (``header``: those read), or None
    names: list | None = None

    def __post_init__(self):
        if self.names is None:
            self.names = list(self.header)

    def where(self, k) -> str:
        """How messages name data row ``k`` (0-based): a CSV's file line, else the row."""
        return f"line {k + 2}" if self.fmt == "csv" else f"row {k + 1}"

    def column(self, i) -> np.ndarray:
        """Column ``i`` as a float array (a pyarrow column is copied out of its chunks)."""
        c = self.columns[i]
        if isinstance(c, np.ndarray):
            return c
        return np.concatenate([ch.to_numpy(zero_copy_only=False) for ch in c.chunks]) \
            if c.num_chunks else np.empty(0)

    def pieces(self, i) -> list:
        """Column ``i`` as ``[(first row, (k,) array), ...]`` (Arrow chunks without a copy)."""
        c = self.columns[i]
        if isinstance(c, np.ndarray):
            return [(0, c)]
        out, k = [], 0
        for ch in c.chunks:
            out.append((k, ch.to_numpy(zero_copy_only=False)))
            k += len(ch)
        return out

    def fill_rows(self, out, idx, block=1 << 14):
        """Columns ``idx`` into the columns of ``out`` (``(n, len(idx))``, C order), a block
        of rows at a time: each block of ``out`` is written whole while it is in cache,
        instead of every column sweeping the whole array."""
        cols = [self.pieces(i) for i in idx]
        n = out.shape[0]
        for a in range(0, n, block):
            b = min(a + block, n)
            for c, pieces in enumerate(cols):
                for s, arr in pieces:
                    e = s + arr.shape[0]
                    if e <= a:
                        continue
                    if s >= b:
                        break
                    lo, hi = max(a, s), min(b, e)
                    out[lo:hi, c] = arr[lo - s:hi - s]

    def release(self, i):
        """Drop column ``i`` (its memory goes once copied where it is needed)."""
        self.columns[i] = None

    def all_finite(self, i) -> bool:
        """Whether column ``i`` holds no NaN or infinity: one pass, its sum (a NaN or an
        infinity never leaves a sum finite), and only when that is not finite (a NaN, an
        infinity, or finite values whose sum overflows) the value-by-value check."""
        with np.errstate(over="ignore", invalid="ignore"):
            for _, arr in self.pieces(i):
                if not np.isfinite(np.add.reduce(arr)) and not np.isfinite(arr).all():
                    return False
        return True

    def array(self) -> np.ndarray:
        if not self.columns:
            return np.empty((0, len(self.header)))
        return np.column_stack([self.column(i) for i in range(len(self.header))])
