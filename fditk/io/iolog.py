"""Input/output logs of a plant: ``t``, ``y_<name>`` outputs and ``u_<name>`` inputs.

The observer bank (:mod:`fditk.bank`) learns from and isolates on these logs; a training
set is a folder ``TRAIN_DIR/<mode>/*.csv`` with one column set throughout.  Time along
axis 0: ``y`` is ``(n_samples, n_outputs)``, ``u`` is ``(n_samples, n_inputs)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import BankError, LogFormatError

__all__ = ["IOLog", "read_io_log", "read_training_dir", "check_io_log", "check_same_columns"]


@dataclass
class IOLog:
    """An input/output log.

    Attributes
    ----------
    t : (n,) array, s
    y : (n, p) array
        Measured outputs, in the units of their columns.
    u : (n, m) array
        Inputs (commands), in the units of their columns.
    y_names, u_names : list of str
        Column names without the ``y_`` / ``u_`` prefix, in column order.
    path : str
        The file it was read from (``""`` when built in memory).
    extra : dict
        Other columns by name, ``(n,)`` arrays (unused by the bank); those read
        (``read_io_log(..., extra=...)``).
    columns : list of str
        Every column name of the file, in file order, read or not (empty when built in
        memory).
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    y_names: list
    u_names: list
    path: str = ""
    extra: dict = field(default_factory=dict)
    columns: list = field(default_factory=list)

    @property
    def other_columns(self) -> list:
        """The file's columns other than ``t`` and this log's ``y_*`` and ``u_*``, in file
        order, whether their values were read (in :attr:`extra`) or not."""
        used = {"t"} | {f"y_{n}" for n in self.y_names} | {f"u_{n}" for n in self.u_names}
        return [h for h in (self.columns or list(self.extra)) if h not in used]


def read_io_log(path, y_names=None, u_names=None, *, extra=True) -> IOLog:
    """Read a log with ``t``, ``y_<name>`` and ``u_<name>`` columns.

    Parameters
    ----------
    path : path-like
        CSV file with a header (see :func:`fditk.io.read_timed_table`).
    y_names, u_names : sequence of str, optional
        Outputs / inputs to read, in this order (a missing one is an error); default
        every ``y_*`` / ``u_*`` column in file order.
    extra : bool or list of str, default True
        The other columns to read into ``extra``: all, none (False) or those named; the
        others are not decoded (see :func:`fditk.io.read_robot_log`), their names in
        :attr:`IOLog.columns`.

    Returns
    -------
    IOLog
        Other columns are kept in ``extra``.

    Raises
    ------
    LogFormatError
        No output or input columns, or a named column missing.
    """
    from fditk.io.logs import _check_extra, _extra_filter, _timed

    keep = _extra_filter(extra)

    def wanted(names):
        """The columns to read of a file with these: t, the outputs, inputs, ``extra``."""
        used = {"t"}
        for kind, sel in (("y", y_names), ("u", u_names)):
            used |= {h for h in names if h.startswith(kind + "_")} if sel is None else \
                {f"{kind}_{n}" for n in sel}
        return (used | keep) & set(names)

    tab, t = _timed(path, select=None if keep is None else wanted)
    header, data = tab.header, tab.array()
    ys = [h[2:] for h in header if h.startswith("y_")]
    us = [h[2:] for h in header if h.startswith("u_")]
    if y_names is None:
        y_names = ys
    if u_names is None:
        u_names = us
    if not y_names:
        raise LogFormatError(f"{path}: no output columns; expected y_<name> columns (and "
                             "u_<name> inputs)")
    if not u_names:
        raise LogFormatError(f"{path}: no input columns; expected u_<name> columns")
    for kind, names in (("y", y_names), ("u", u_names)):
        missing = [f"{kind}_{n}" for n in names if f"{kind}_{n}" not in header]
        if missing:
            raise LogFormatError(f"{path}: column(s) {missing} missing; the bank was learned "
                                 f"on {[f'{kind}_{n}' for n in names]}")
    Y = data[:, [header.index(f"y_{n}") for n in y_names]]
    U = data[:, [header.index(f"u_{n}") for n in u_names]]
    used = {"t"} | {f"y_{n}" for n in y_names} | {f"u_{n}" for n in u_names}
    others = {h: data[:, i] for i, h in enumerate(header)
              if h not in used and (keep is None or h in keep)}
    return _check_extra(path, extra, IOLog(t, Y, U, list(y_names), list(u_names), str(path),
                                           others, list(tab.names)))


def check_same_columns(log: IOLog, ref: IOLog, what: str = "") -> None:
    """Raise :class:`BankError` unless ``log`` has the outputs and inputs of ``ref``
    (all training logs need the columns of the first one); ``what`` names ``log``."""
    if (log.y_names, log.u_names) != (ref.y_names, ref.u_names):
        raise BankError(
            f"{log.path or what or 'a log'}: columns y={['y_' + n for n in log.y_names]} "
            f"u={['u_' + n for n in log.u_names]} differ from {ref.path or 'the first log'}'s "
            f"y={['y_' + n for n in ref.y_names]} u={['u_' + n for n in ref.u_names]}; "
            "all training logs need the same outputs and inputs")


def check_io_log(log: IOLog, what: str) -> None:
    """Shapes, finiteness and time order of an :class:`IOLog`.

    ``t`` 1-D, ``y`` and ``u`` 2-D with as many rows, at least 3 samples, finite values,
    ``t`` strictly increasing.  ``what`` names the log in errors when it has no path.

    Raises
    ------
    BankError
    """
    name = log.path or what
    t = np.asarray(log.t, float)
    y = np.asarray(log.y, float)
    u = np.asarray(log.u, float)
    if t.ndim != 1 or y.ndim != 2 or u.ndim != 2:
        raise BankError(f"{name}: t must be 1-D and y, u 2-D (n_samples, n_signals); got "
                        f"shapes {t.shape}, {y.shape}, {u.shape}")
    if not (len(t) == len(y) == len(u)):
        raise BankError(f"{name}: t, y and u have {len(t)}, {len(y)} and {len(u)} rows; they "
                        "must be equal")
    if len(t) < 3:
        raise BankError(f"{name}: needs at least 3 samples, has {len(t)}")
    for nm, arr in (("t", t), ("y", y), ("u", u)):
        if not np.all(np.isfinite(arr)):
            row = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise BankError(f"{name}: {nm} has a NaN or infinite value at row {row}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise BankError(f"{name}: t must be strictly increasing (row {k}: {t[k]} after "
                        f"{t[k - 1]})")


def read_training_dir(root) -> dict:
    """Read a training set ``root/<mode>/*.csv``.

    Parameters
    ----------
    root : path-like
        One folder per mode (``nominal`` is the fault-free one and comes first, the
        others in name order), each with at least one ``.csv`` log.

    Returns
    -------
    dict
        ``{mode: [IOLog, ...]}``, every log with the columns of the first.

    Raises
    ------
    BankError
        No such folder, no mode folders, an empty mode folder, differing columns.
    """
    root = Path(root)
    if not root.is_dir():
        raise BankError(f"{root}: no such folder; expected TRAIN_DIR/<mode>/*.csv")
    dirs = sorted((d for d in root.iterdir() if d.is_dir()),
                  key=lambda d: (d.name != "nominal", d.name))
    if not dirs:
        raise BankError(f"{root}: no mode folders; expected TRAIN_DIR/<mode>/*.csv, e.g. "
                        f"{root}/nominal/run_00.csv")
    out = {}
    ref = None
    for d in dirs:
        files = sorted(d.glob("*.csv"))
        if not files:
            raise BankError(f"{d}: mode folder {d.name!r} holds no .csv logs; add its logs "
                            "or remove the folder")
        logs = []
        for f in files:
            lg = read_io_log(f)
            if ref is None:
                ref = lg
            check_same_columns(lg, ref)
            logs.append(lg)
        out[d.name] = logs
    return out
