"""Log files: CSV with a header, ``t`` then ``q_<joint>``, ``dq_<joint>``, ``tau_<joint>``.

Time along axis 0; arrays ``(n_samples, n_joints)``.  Problems are reported as
:class:`LogFormatError` naming the file, column and row.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["LogFormatError", "RobotLog", "read_table", "read_timed_table", "read_robot_log",
           "log_joints"]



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


def read_table(path) -> tuple[list, np.ndarray]:
    """Read a numeric CSV with a header: ``(column names, (n, m) array)``.

    Raises
    ------
    LogFormatError
        Missing file, empty file, duplicate or empty column names, rows of the
        wrong length, non-numeric or non-finite values (naming column and row).
    """
    path = Path(path)
    if not path.is_file():
        raise LogFormatError(f"{path}: no such file")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise LogFormatError(f"{path}: the file is empty; expected a CSV header "
                                 "(t, q_<joint>, dq_<joint>, tau_<joint>)") from None
        header = [h.strip() for h in header]
        if not header or all(not h for h in header):
            raise LogFormatError(f"{path}: the header line is empty; expected a CSV header "
                                 "(t, q_<joint>, dq_<joint>, tau_<joint>)")
        if any(not h for h in header):
            raise LogFormatError(f"{path}: empty column name in the header (column "
                                 f"{[i + 1 for i, h in enumerate(header) if not h]})")
        dup = sorted({h for h in header if header.count(h) > 1})
        if dup:
            raise LogFormatError(f"{path}: duplicate column(s) {dup} in the header")
        rows = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise LogFormatError(f"{path}, line {lineno}: {len(row)} values but the header "
                                     f"has {len(header)} columns")
            try:
                rows.append([float(c) for c in row])
            except ValueError:
                for c, name in zip(row, header):
                    try:
                        float(c)
                    except ValueError:
                        raise LogFormatError(f"{path}, line {lineno}, column {name!r}: "
                                             f"{c!r} is not a number") from None
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise LogFormatError(f"{path}, line {row + 2}, column {header[col]!r}: value "
                             f"{data[row, col]} (NaN or infinite); fill or drop that row")
    return header, data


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
    if not path.is_file():
        raise LogFormatError(f"{path}: no such file")
    with open(path, newline="") as fh:
        header = next(csv.reader(fh), [])
    return [h.strip()[2:] for h in header if h.strip().startswith("q_")]
