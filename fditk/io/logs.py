"""Log files: CSV with a header, ``t`` then ``q_<joint>``, ``dq_<joint>``, ``tau_<joint>``.

Time along axis 0; arrays ``(n_samples, n_joints)``.  Problems are reported as
:class:`LogFormatError` naming the file, column and row.
"""
from __future__ import annotations

import csv
import gzip
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["LogFormatError", "RobotLog", "read_table", "read_timed_table", "read_robot_log",
           "log_joints", "check_robot_time"]



@dataclass
class RobotLog:
    """A robot log.

    Attributes
    ----------
    t : (n,) array, s
    q, dq, tau : (n, nv) arrays
        Positions [rad or m], velocities [rad/s or m/s], torques [N m or N].
    joints : list of str
        Joint names, column order of ``q``, ``dq``, ``tau``.
    extra : dict
        Other columns by name (``(n,)`` arrays), unused unless a command asks.
    path : str
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    joints: list
    extra: dict = field(default_factory=dict)
    path: str = ""

    @property
    def n_samples(self) -> int:
        return self.t.shape[0]

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.n_samples else 0.0

    def select(self, joints) -> "RobotLog":
        """The log restricted to (and ordered by) ``joints``."""
        idx = []
        for j in joints:
            if j not in self.joints:
                raise LogFormatError(f"{self.path}: no columns q_{j}, dq_{j}, tau_{j} for joint "
                                     f"{j!r}; the log has joints {self.joints}")
            idx.append(self.joints.index(j))
        return RobotLog(self.t, self.q[:, idx], self.dq[:, idx], self.tau[:, idx], list(joints),
                        self.extra, self.path)


_HEADER_HINT = "expected a CSV header (t, q_<joint>, dq_<joint>, tau_<joint>)"


def _open_text(path: Path):
    """Open a log as text: plain or gzip-compressed (by content), UTF-8 with or without a BOM.

    Raises LogFormatError for a missing file, a directory, an empty or a binary file.
    """
    if path.is_dir():
        raise LogFormatError(f"{path}: is a directory, not a log file; name a CSV file in it")
    if not path.exists():
        raise LogFormatError(f"{path}: no such file")
    if not path.is_file():
        raise LogFormatError(f"{path}: is not a regular file (a FIFO or a device?); fditk reads "
                             "logs from regular files")
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if not head:
        raise LogFormatError(f"{path}: empty file; {_HEADER_HINT}")
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as fh:
                head = fh.read(4096)
        except (OSError, EOFError) as exc:
            raise LogFormatError(f"{path}: a damaged gzip file ({exc})") from None
        if not head:
            raise LogFormatError(f"{path}: empty file (inside gzip); {_HEADER_HINT}")
        opener = gzip.open
    else:
        opener = open
    if b"\x00" in head:
        raise LogFormatError(f"{path}: a binary file, not a CSV text log; {_HEADER_HINT}")
    try:
        head.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:          # not just a character cut at the 4 KiB edge
            raise LogFormatError(f"{path}: not UTF-8 text (byte {exc.start}); save the log "
                                 "as UTF-8 CSV") from None
    return opener(path, "rt", encoding="utf-8-sig", newline="")


def _read_text(path: Path, first_line=False) -> str:
    """The whole text of a log (or its first line), decoded; LogFormatError on failure."""
    with _open_text(path) as fh:
        try:
            return fh.readline() if first_line else fh.read()
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); "
                                 "save the log as UTF-8 CSV") from None
        except (OSError, EOFError) as exc:
            raise LogFormatError(f"{path}: cannot be read ({exc})") from None


def _parse_header(path, line):
    """The column names of a header line; a clear error for another separator than ','."""
    header = [h.strip() for h in next(csv.reader([line]))] if line.strip() else []
    if not header or all(not h for h in header):
        raise LogFormatError(f"{path}: the header line is empty; {_HEADER_HINT}")
    if len(header) == 1:
        for sep, name in ((";", "';'"), ("\t", "tab"), ("|", "'|'")):
            if sep in header[0]:
                raise LogFormatError(f"{path}: the columns are separated by {name}; fditk reads "
                                     "comma-separated files (header t,q_<joint>,...): convert "
                                     "the separator to ','")
    return header


def read_table(path) -> tuple[list, np.ndarray]:
    """Read a numeric CSV with a header: ``(column names, (n, m) array)``.

    Plain or gzip-compressed (``log.csv.gz``) files, UTF-8 with or without a byte-order
    mark.

    Raises
    ------
    LogFormatError
        Missing file, directory, empty or binary file, another separator than ``,``,
        duplicate or empty column names, rows of the wrong length, non-numeric or
        non-finite values (naming column and row).
    """
    path = Path(path)
    text = _read_text(path)
    lines = text.splitlines()
    if not lines:
        raise LogFormatError(f"{path}: empty file; {_HEADER_HINT}")
    header = _parse_header(path, lines[0])
    if any(not h for h in header):
        raise LogFormatError(f"{path}: empty column name in the header (column "
                             f"{[i + 1 for i, h in enumerate(header) if not h]})")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise LogFormatError(f"{path}: duplicate column(s) {dup} in the header")
    data = None
    body = lines[1:]
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=2, dtype=float, comments=None)
    except ValueError:
        data = None
    if data is None or (data.size and data.shape[1] != len(header)):
        data = _parse_rows(path, header, body)
    data = data.reshape(-1, len(header))
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        lineno = _line_of_row(body, row)
        raise LogFormatError(f"{path}, line {lineno}, column {header[col]!r}: value "
                             f"{data[row, col]} (NaN or infinite); fill or drop that row")
    return header, data


def _line_of_row(body, row):
    """File line number (1-based, header = 1) of data row ``row`` (blank lines skipped)."""
    k = -1
    for i, line in enumerate(body):
        if line.strip() and line.strip(", \t"):
            k += 1
            if k == row:
                return i + 2
    return row + 2


def _parse_rows(path, header, body):
    """Row-by-row parse that names the first bad line and column."""
    rows = []
    for lineno, row in enumerate(csv.reader(body), start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            hint = ""
            if len(row) == 1 and ";" in row[0]:
                hint = "; the values are separated by ';': convert the separator to ','"
            raise LogFormatError(f"{path}, line {lineno}: {len(row)} values but the header "
                                 f"has {len(header)} columns{hint}")
        try:
            rows.append([float(c) for c in row])
        except ValueError:
            for c, name in zip(row, header):
                try:
                    float(c)
                except ValueError:
                    raise LogFormatError(f"{path}, line {lineno}, column {name!r}: "
                                         f"{c!r} is not a number") from None
    return np.array(rows, dtype=float)


def _check_time(path, t):
    if t.size < 2:
        raise LogFormatError(f"{path}: needs at least 2 samples, has {t.size}")
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        raise LogFormatError(f"{path}, line {k + 2}, column 't': time must be strictly "
                             f"increasing, but t={float(t[k])!r} follows t={float(t[k - 1])!r}")


def read_timed_table(path):
    """``(header, data, t)`` of a log: :func:`read_table` plus a checked ``t`` column."""
    header, data = read_table(path)
    if "t" not in header:
        raise LogFormatError(f"{path}: no column 't' (time in seconds); the header is {header}")
    t = data[:, header.index("t")]
    _check_time(path, t)
    return header, data, t


#: A robot log whose median sample interval is this long has its time in other units.
MAX_ROBOT_STEP = 0.5
#: A step this many times the median interval is a gap in the recording.
GAP_FACTOR = 50.0


def check_robot_time(path, t):
    """Refuse robot-log times in the wrong unit or with gaps (the residual integrates over
    every step: a gap or a millisecond clock ruins everything after it).

    Raises
    ------
    LogFormatError
        Median step >= :data:`MAX_ROBOT_STEP` s (time in milliseconds?), or a step more than
        :data:`GAP_FACTOR` times the median (names the line; split the log there).
    """
    d = np.diff(t)
    med = float(np.median(d))
    if med >= MAX_ROBOT_STEP:
        guess = " (the numbers look like milliseconds: divide t by 1000)" if med < 100 else ""
        raise LogFormatError(f"{path}, column 't': the median sample interval is {med:g} s, "
                             f"implausible for a robot log{guess}; t must be in seconds")
    k = int(np.argmax(d))
    if d[k] > GAP_FACTOR * med:
        raise LogFormatError(f"{path}, line {k + 3}: a gap of {d[k]:g} s in the recording "
                             f"(t={float(t[k]):g} s to {float(t[k + 1]):g} s; the median "
                             f"interval is {med:g} s); split the log at that line and run "
                             "each part on its own")


def read_robot_log(path, joints=None) -> RobotLog:
    """Read a robot log ``t, q_<joint>, dq_<joint>, tau_<joint>[, other columns]``.

    Parameters
    ----------
    path : path
    joints : sequence of str, optional
        Joint names to read, in this order; default: every ``q_<joint>`` column
        in file order.

    Returns
    -------
    RobotLog
    """
    header, data, t = read_timed_table(path)
    check_robot_time(path, t)
    found = [h[2:] for h in header if h.startswith("q_")]
    if joints is None:
        joints = found
    if not joints:
        raise LogFormatError(f"{path}: no joint columns; expected q_<joint>, dq_<joint>, "
                             "tau_<joint> for each joint")
    cols = {}
    for kind in ("q", "dq", "tau"):
        idx = []
        for j in joints:
            name = f"{kind}_{j}"
            if name not in header:
                raise LogFormatError(f"{path}: column {name!r} is missing (joint {j!r} needs "
                                     f"q_{j}, dq_{j} and tau_{j})")
            idx.append(header.index(name))
        cols[kind] = np.ascontiguousarray(data[:, idx])
    used = {"t"} | {f"{k}_{j}" for k in ("q", "dq", "tau") for j in joints}
    extra = {h: data[:, i] for i, h in enumerate(header) if h not in used}
    return RobotLog(t, cols["q"], cols["dq"], cols["tau"], list(joints), extra, str(path))


def log_joints(path) -> list:
    """Joint names that have a ``q_<joint>`` column in a log's header."""
    path = Path(path)
    header = _parse_header(path, _read_text(path, first_line=True))
    return [h[2:] for h in header if h.startswith("q_")]
