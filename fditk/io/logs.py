"""Log files: ``t`` then ``q_<joint>``, ``dq_<joint>``, ``tau_<joint>`` columns.

Formats, chosen by the file's suffix (:func:`log_format`): CSV with a header, plain or
gzip-compressed (the default for any other suffix); Parquet (``.parquet``, ``.pq``) and
Feather / Arrow IPC (``.feather``, ``.arrow``) with the same column names
(:mod:`fditk.io.arrow`); ROS bags (``.bag``, ``.db3``, ``.mcap`` or a ROS 2 bag folder)
with a ``sensor_msgs/JointState`` topic (:mod:`fditk.io.bags`).  Every format goes through
the same checks (names, numbers, time strictly increasing, in seconds, without gaps).

Time along axis 0; arrays ``(n_samples, n_joints)``.  Problems are reported as
:class:`LogFormatError` naming the file, column and row (the line, in a CSV).
"""
from __future__ import annotations

import csv
import gzip
import logging
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError
from fditk.io.table import LOG_SUFFIXES, Table, check_file, check_names, log_format

log = logging.getLogger("fditk")

__all__ = ["LogFormatError", "RobotLog", "read_table", "read_timed_table", "read_robot_log",
           "log_joints", "check_robot_time", "log_format", "LOG_SUFFIXES"]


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
        Other columns by name (``(n,)`` arrays), unused unless a command asks; only those
        read (``read_robot_log(..., extra=...)``).
    path : str
    start_time : float or None, s
        Wall-clock time of the first sample (Unix seconds, UTC) when the log records it
        (a ROS bag's header stamps, a Parquet file's ``fditk.start_time``); ``t`` then
        counts from it.
    columns : list of str
        Every column name of the file, in file order, read or not (empty for a log not
        read from a file).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    joints: list
    extra: dict = field(default_factory=dict)
    path: str = ""
    start_time: float | None = None
    columns: list = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        return self.t.shape[0]

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.n_samples else 0.0

    @property
    def other_columns(self) -> list:
        """The file's columns other than ``t`` and this log's ``q``, ``dq``, ``tau`` ones,
        in file order, whether their values were read (in :attr:`extra`) or not."""
        used = {"t"} | {f"{k}_{j}" for k in ("q", "dq", "tau") for j in self.joints}
        names = self.columns or list(self.extra)
        return [h for h in names if h not in used]

    def select(self, joints) -> "RobotLog":
        """The log restricted to (and ordered by) ``joints``."""
        idx = []
        for j in joints:
            if j not in self.joints:
                raise LogFormatError(f"{self.path}: no columns q_{j}, dq_{j}, tau_{j} for joint "
                                     f"{j!r}; the log has joints {self.joints}")
            idx.append(self.joints.index(j))
        return RobotLog(self.t, self.q[:, idx], self.dq[:, idx], self.tau[:, idx], list(joints),
                        self.extra, self.path, self.start_time, self.columns)


_HEADER_HINT = "expected a CSV header (t, q_<joint>, dq_<joint>, tau_<joint>)"


def _probe_text(path: Path) -> bool:
    """Check that a log is text: plain or gzip-compressed (by content), UTF-8 with or
    without a BOM; returns whether it is gzip-compressed.

    Raises LogFormatError for a missing file, a directory, an empty or a binary file.
    """
    check_file(path)
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if not head:
        raise LogFormatError(f"{path}: empty file; {_HEADER_HINT}")
    gz = head[:2] == b"\x1f\x8b"
    if gz:
        try:
            with gzip.open(path, "rb") as fh:
                head = fh.read(4096)
        except (OSError, EOFError) as exc:
            raise LogFormatError(f"{path}: a damaged gzip file ({exc})") from None
        if not head:
            raise LogFormatError(f"{path}: empty file (inside gzip); {_HEADER_HINT}")
    if b"\x00" in head:
        raise LogFormatError(f"{path}: a binary file, not a CSV text log; {_HEADER_HINT}")
    try:
        head.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:          # not just a character cut at the 4 KiB edge
            raise LogFormatError(f"{path}: not UTF-8 text (byte {exc.start}); save the log "
                                 "as UTF-8 CSV") from None
    return gz


def _open_text(path: Path):
    """Open a log as text (see :func:`_probe_text` for the checks)."""
    opener = gzip.open if _probe_text(path) else open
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


def _load(path, topic=None, *, use_c=True, columns=None) -> Table:
    """Read any log format into a :class:`Table` (names checked, every value finite).

    ``columns``: the names to read (a set, or a function of the file's column names giving
    one; None: every column).  The others are not decoded (a Parquet or Feather file's,
    checked by their type in the schema only, integer ones read for the 2^53 check) or,
    in a CSV, stepped over (each field still checked as a number); the table's ``names``
    lists them all.  A ROS bag's columns are all read."""
    path = Path(path)
    fmt = log_format(path)
    if fmt == "bag":
        from fditk.io.bags import read_bag_table

        tab = read_bag_table(path, topic=topic)
    elif topic is not None:
        raise LogFormatError(f"{path}: a topic ({topic!r}) names a stream of a ROS bag, and "
                             f"this is a {fmt} file; leave the topic out")
    elif fmt in ("parquet", "feather"):
        from fditk.io.arrow import read_arrow_table

        tab = read_arrow_table(path, fmt, columns)
    else:
        return _read_csv(path, use_c, columns)
    check_names(path, tab.names)
    for i, name in enumerate(tab.header):
        if not tab.all_finite(i):
            col = tab.column(i)
            k = int(np.argmax(~np.isfinite(col)))
            raise LogFormatError(f"{path}, {tab.where(k)}, column {name!r}: value {col[k]} "
                                 "(NaN or infinite); fill or drop that row")
    return tab


def _read_csv(path: Path, use_c=True, columns=None) -> Table:
    """A CSV log: the C parser (:mod:`fditk.io.fastcsv`), else pyarrow's reader, and for
    any file neither takes as it is, the careful reader that names the first bad line and
    column.  ``columns`` (a set of names or a function giving it, None: all): the columns
    kept; the C parser steps over the others' fields (checking each as a number, without
    converting it)."""
    gz = _probe_text(path)
    header = _parse_header(path, _read_text(path, first_line=True))
    check_names(path, header)
    if callable(columns):
        columns = columns(list(header))
    cols = None
    if len(header) > 1:
        store = []

        def dests(maxrows):
            store.extend(np.empty(maxrows) if columns is None or h in columns else None
                         for h in header)
            return store

        n = _parse_c(path, gz, dests) if use_c else None
        cols = [None if a is None else a[:n] for a in store] if n is not None \
            else _read_csv_fast(path, header, gz)
    if cols is None:
        header, data = _read_csv_careful(path)
        cols = [data[:, i] for i in range(data.shape[1])]
    keep = [i for i, h in enumerate(header) if columns is None or h in columns]
    return Table(path, [header[i] for i in keep], [cols[i] for i in keep], "csv",
                  names=list(header))


def _gunzip(raw: bytes) -> np.ndarray:
    """The decompressed bytes of a gzip file (every member) in one uint8 array, written
    chunk by chunk into an array of the size the trailer records (no list of chunks joined:
    the peak is the compressed plus the decompressed size), with ISA-L's inflate (the
    ``isal`` package: the same data as zlib's, 2-3x faster)."""
    from isal import isal_zlib

    size = int.from_bytes(raw[-4:], "little") if len(raw) >= 4 else 0
    out = np.empty(size + 1, np.uint8)
    k = 0
    view = memoryview(raw)
    while view.nbytes:
        if view[:2].tobytes() != b"\x1f\x8b":
            raise zlib.error("data after the last gzip member")
        d = isal_zlib.decompressobj(31)
        pos = 0
        while not d.eof and pos < view.nbytes:
            chunk = d.decompress(view[pos:pos + (1 << 20)])
            pos += 1 << 20
            if k + len(chunk) > out.size:
                out = np.concatenate([out[:k], np.empty(max(out.size, len(chunk)), np.uint8)])
            out[k:k + len(chunk)] = np.frombuffer(chunk, np.uint8)
            k += len(chunk)
        if not d.eof:
            raise zlib.error("the gzip data end too early (a truncated file?)")
        view = memoryview(d.unused_data)
    return out[:k]


class _CsvBody:
    """The bytes after a CSV log's header line as a uint8 array (a plain file mapped, a gzip
    file decompressed), or ``None`` for a header the C parser does not take (quoted)."""

    def __init__(self, path: Path, gz: bool):
        import mmap

        self._mm = None
        if gz:
            from isal import isal_zlib

            try:
                data = _gunzip(path.read_bytes())
            except (OSError, EOFError, zlib.error, isal_zlib.error):
                data = np.empty(0, np.uint8)     # the careful reader names the damage
        else:
            with open(path, "rb") as fh:
                self._mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            data = np.frombuffer(self._mm, dtype=np.uint8)
        self._off = 0
        start = 3 if data[:3].tobytes() == b"\xef\xbb\xbf" else 0
        if data.size <= start:
            self.body = None
            return
        nl = int(np.argmax(data[start:1 << 20] == 10)) + start
        if data.size == 0 or data[nl] != 10 or 34 in data[start:nl]:
            self.body = None                 # no line end in the first MiB, or quotes
        else:
            self.body = data[nl + 1:]
            self._off = nl + 1

    def segment_end(self, a, b):
        """Where a segment of the body from ``a`` should end, at most ``b``: after the
        last line end before ``b`` (the whole rest for a gzip body, or a longer line)."""
        if self._mm is None or b >= self.body.size:
            return self.body.size
        k = self._mm.rfind(b"\n", self._off + a, self._off + b)
        return self.body.size if k < 0 else k + 1 - self._off

    def drop(self, a, b):
        """Let the mapped pages of the body from ``a`` to ``b`` go (read, no longer needed:
        the peak memory is then the arrays and one segment, not the arrays and the file)."""
        if self._mm is None or not hasattr(self._mm, "madvise"):
            return
        import mmap

        page = mmap.PAGESIZE
        lo, hi = (self._off + a) // page * page, (self._off + b) // page * page
        if hi > lo:
            self._mm.madvise(mmap.MADV_DONTNEED, lo, hi - lo)

    def close(self):
        self.body = None
        if self._mm is not None:
            try:
                self._mm.close()
            except BufferError:              # a view still held: unmapped when it goes
                pass


#: Bytes of a CSV log the C parser takes at a time (then lets their pages go).
_SEGMENT = 1 << 25


def _parse_c(path: Path, gz: bool, make_dests):
    """Parse a CSV log's data lines with the C parser (:mod:`fditk.io.fastcsv`):
    ``make_dests(maxrows)`` gives one float64 view per column; returns the number of rows,
    or None when the parser does not take the file (no compiler, or a line it stops at:
    the other readers then name the problem)."""
    from fditk.io import fastcsv

    if fastcsv.library() is None:
        return None
    src = _CsvBody(path, gz)
    try:
        if src.body is None or src.body.size == 0:
            return None
        body, size = src.body, src.body.size
        maxrows = 1
        for a in range(0, size, _SEGMENT):
            b = min(a + _SEGMENT, size)
            maxrows += fastcsv.count_lines(body[a:b])
            src.drop(a, b)
        dests = make_dests(maxrows)
        rows = a = 0
        while a < size:
            b = src.segment_end(a, a + _SEGMENT)
            n = fastcsv.parse_into(body[a:b], [None if d is None else d[rows:] for d in dests],
                                   maxrows - rows)
            if not isinstance(n, int):
                log.debug("%s: the C CSV parser stops at data row %d, column %d; reading "
                          "it with the other readers", path, rows + n[0] + 1, n[1] + 1)
                return None
            rows += n
            src.drop(a, b)
            a = b
        return rows
    finally:
        body = None
        src.close()


def _read_robot_csv_c(path, joints, keep=None):
    """A robot log from a CSV through the C parser, each value written once into its final
    array (the other columns not in ``keep``, a set, stepped over, each field still
    checked); None when it does not apply (the general path then reads or refuses
    the file)."""
    path = Path(path)
    if log_format(path) != "csv":
        return None
    gz = _probe_text(path)
    header = _parse_header(path, _read_text(path, first_line=True))
    check_names(path, header)
    if "t" not in header:
        return None
    found = [h[2:] for h in header if h.startswith("q_")]
    joints = found if joints is None else list(joints)
    names = [f"{k}_{j}" for k in ("q", "dq", "tau") for j in joints]
    if not joints or len(set(joints)) < len(joints) or any(h not in header for h in names):
        return None
    arrays, extra = {}, {}

    def dests(maxrows):
        nv = len(joints)
        for kind in ("q", "dq", "tau"):
            arrays[kind] = np.empty((maxrows, nv))
        out = []
        for h in header:
            kind, _, j = h.partition("_")
            if h in names:
                out.append(arrays[kind][:, joints.index(j)])
            elif h != "t" and keep is not None and h not in keep:
                out.append(None)
            else:
                extra[h] = np.empty(maxrows)
                out.append(extra[h])
        return out

    n = _parse_c(path, gz, dests)
    if n is None:
        return None
    t = extra.pop("t")[:n]
    _check_time(path, t)
    check_robot_time(path, t)
    return RobotLog(t, arrays["q"][:n], arrays["dq"][:n], arrays["tau"][:n], joints,
                    {h: a[:n] for h, a in extra.items()}, str(path), None, list(header))


def _read_csv_fast(path, header, gz):
    """The columns of a well-formed numeric CSV through pyarrow's reader, or None when the
    file is not (then the careful reader says what is wrong)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    read = pacsv.ReadOptions(column_names=header, skip_rows=1, use_threads=True,
                             block_size=1 << 22)
    convert = pacsv.ConvertOptions(column_types={h: pa.float64() for h in header},
                                   null_values=[], strings_can_be_null=False,
                                   quoted_strings_can_be_null=False)
    try:
        with pa.input_stream(str(path), compression="gzip" if gz else None) as fh:
            table = pacsv.read_csv(fh, read_options=read, convert_options=convert,
                                   parse_options=pacsv.ParseOptions(delimiter=","))
    except (pa.ArrowException, OSError, EOFError, ValueError):
        return None
    cols = [table.column(i) for i in range(len(header))]
    del table
    tab = Table(path, header, cols, "csv")
    if not all(tab.all_finite(i) for i in range(len(header))):
        return None                          # the careful reader names the line
    return cols


def read_table(path) -> tuple[list, np.ndarray]:
    """Read a numeric log table with a header: ``(column names, (n, m) array)``.

    CSV plain or gzip-compressed (``log.csv.gz``), UTF-8 with or without a byte-order
    mark; Parquet, Feather and ROS bags by their suffix (:func:`log_format`).

    Raises
    ------
    LogFormatError
        Missing file, directory, empty or binary file, another separator than ``,``,
        duplicate or empty column names, rows of the wrong length, non-numeric or
        non-finite values (naming column and row).
    """
    tab = _load(path)
    return tab.header, tab.array()


def _read_csv_careful(path) -> tuple[list, np.ndarray]:
    """The CSV reader that checks line by line (slow): names the first bad line."""
    path = Path(path)
    text = _read_text(path)
    lines = text.splitlines()
    if not lines:
        raise LogFormatError(f"{path}: empty file; {_HEADER_HINT}")
    header = _parse_header(path, lines[0])
    check_names(path, header)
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


def _check_time(path, t, where=None):
    where = where or (lambda k: f"line {k + 2}")
    if t.size < 2:
        raise LogFormatError(f"{path}: needs at least 2 samples, has {t.size}")
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        raise LogFormatError(f"{path}, {where(k)}, column 't': time must be strictly "
                             f"increasing, but t={float(t[k])!r} follows t={float(t[k - 1])!r}")


def _timed(path, topic=None, use_c=True, select=None, columns=None):
    """The table of ``path`` (``select``: a function of the file's column names giving
    those to decode, or None for all) with its columns renamed by ``columns`` (then every
    column is read), and its checked time column."""
    tab = _load(path, topic, use_c=use_c, columns=None if columns else select)
    if columns:
        from fditk.io.columns import rename_columns

        tab.header = rename_columns(tab.header, columns, str(path))
        tab.names = list(tab.header)
    if "t" not in tab.header:
        raise LogFormatError(f"{path}: no column 't' (time in seconds); the header is "
                             f"{tab.names}")
    t = tab.column(tab.header.index("t"))
    _check_time(path, t, tab.where)
    return tab, t


def read_timed_table(path):
    """``(header, data, t)`` of a log: :func:`read_table` plus a checked ``t`` column."""
    tab, t = _timed(path)
    return tab.header, tab.array(), t


#: A robot log whose median sample interval is this long has its time in other units.
MAX_ROBOT_STEP = 0.5
#: A step this many times the median interval is a gap in the recording.
GAP_FACTOR = 50.0


def check_robot_time(path, t, where=None):
    """Refuse robot-log times in the wrong unit or with gaps (the residual integrates over
    every step: a gap or a millisecond clock ruins everything after it).

    ``where(k)`` names data row ``k`` in messages (default: the CSV file line).

    Raises
    ------
    LogFormatError
        Median step >= :data:`MAX_ROBOT_STEP` s (time in milliseconds?), or a step more than
        :data:`GAP_FACTOR` times the median (names the line; split the log there).
    """
    where = where or (lambda k: f"line {k + 2}")
    d = np.diff(t)
    med = float(np.median(d))
    if med >= MAX_ROBOT_STEP:
        guess = " (the numbers look like milliseconds: divide t by 1000)" if med < 100 else ""
        raise LogFormatError(f"{path}, column 't': the median sample interval is {med:g} s, "
                             f"implausible for a robot log{guess}; t must be in seconds")
    k = int(np.argmax(d))
    if d[k] > GAP_FACTOR * med:
        raise LogFormatError(f"{path}, {where(k + 1)}: a gap of {d[k]:g} s in the recording "
                             f"(t={float(t[k]):g} s to {float(t[k + 1]):g} s; the median "
                             f"interval is {med:g} s); split the log at that line and run "
                             "each part on its own")


def _extra_filter(extra):
    """``extra`` of :func:`read_robot_log` as the set of the other columns to read (None:
    every one)."""
    if extra is True:
        return None
    if extra is False or extra is None:
        return frozenset()
    if isinstance(extra, str) or not all(isinstance(h, str) for h in extra):
        raise TypeError(f"extra={extra!r}: True, False or a list of column names")
    return frozenset(extra)


def _check_extra(path, extra, log):
    """``log``, unless a column named in ``extra`` (a list) is not in the file."""
    if not isinstance(extra, bool) and extra is not None:
        missing = [h for h in extra if h not in log.columns]
        if missing:
            raise LogFormatError(f"{path}: column(s) {missing} missing; the log has columns "
                                 f"{log.columns}")
    return log


def read_robot_log(path, joints=None, *, topic=None, extra=True, columns=None,
                   velocity_from_position=False) -> RobotLog:
    """Read a robot log ``t, q_<joint>, dq_<joint>, tau_<joint>[, other columns]``.

    Any format :func:`log_format` knows: CSV (plain or gzip), Parquet, Feather, a ROS bag
    (``sensor_msgs/JointState`` messages; time from their header stamps).

    Parameters
    ----------
    path : path
    joints : sequence of str, optional
        Joint names to read, in this order; default: every ``q_<joint>`` column
        in file order.
    topic : str, optional
        The JointState topic of a ROS bag (default: its only one).
    extra : bool or list of str, default True
        The other columns to read into :attr:`RobotLog.extra`: all (True), none (False: a
        command that only names them), or those named.  The others are not decoded (a
        Parquet or Feather file's columns are projected away, checked by their type in the
        schema; an integer column is still read for the 2^53 check) or, in a CSV, stepped
        over (each field still checked as a number); their names are in
        :attr:`RobotLog.columns` and :attr:`RobotLog.other_columns`.
    columns : str, dict or ColumnMap, optional
        Renaming of the log's columns, applied right after reading
        (:func:`fditk.io.columns.parse_columns`), e.g.
        ``"time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*"``.
    velocity_from_position : bool or float
        Derive ``dq_<joint>`` from ``q_<joint>`` for the joints whose velocity column is
        missing (:func:`fditk.io.columns.velocity_from_position`, Savitzky–Golay, -3 dB at
        10 Hz; a number: that cut-off in Hz).  The log's own velocity columns are kept.

    Returns
    -------
    RobotLog
    """
    keep = _extra_filter(extra)
    if topic is None and not columns and not velocity_from_position:
        fast = _read_robot_csv_c(path, joints, keep)
        if fast is not None:
            return _check_extra(path, extra, fast)
    wanted = None
    if keep is not None and log_format(path) != "bag":
        def wanted(names):
            """The columns to read of a file with these: t, the joints' and ``extra``."""
            js = [h[2:] for h in names if h.startswith("q_")] if joints is None else joints
            used = {"t"} | {f"{k}_{j}" for k in ("q", "dq", "tau") for j in js}
            return (used | keep) & set(names)
    # the C parser (if any) did not take it
    tab, t = _timed(path, topic, use_c=False, select=wanted, columns=columns)
    check_robot_time(path, t, tab.where)
    header = tab.header
    found = [h[2:] for h in tab.names if h.startswith("q_")]
    if joints is None:
        joints = found
    if not joints:
        hint = ("" if columns else "; if the log names them otherwise (position_*, q1..q6), "
                "map them with columns='position_*=q_*,...'")
        raise LogFormatError(f"{path}: no joint columns; expected q_<joint>, dq_<joint>, "
                             f"tau_<joint> for each joint (the columns are {header[:12]}"
                             f"{' ...' if len(header) > 12 else ''}){hint}",
                             parameter="columns")
    cols, derived = {}, []
    for kind in ("q", "dq", "tau"):
        idx = []
        for j in joints:
            name = f"{kind}_{j}"
            if name not in header:
                if kind == "dq" and velocity_from_position:
                    derived.append(j)
                    idx.append(None)
                    continue
                hint = (" or, for a log without velocities, derive them from the positions "
                        "with velocity_from_position=True" if kind == "dq" else "")
                raise LogFormatError(f"{path}: column {name!r} is missing (joint {j!r} needs "
                                     f"q_{j}, dq_{j} and tau_{j}); rename the log's columns "
                                     f"with columns='SOURCE=TARGET,...'{hint}",
                                     parameter=("columns", "velocity_from_position"))
            idx.append(header.index(name))
        out = np.empty((t.shape[0], len(idx)))
        have = [c for c, i in enumerate(idx) if i is not None]
        if have:
            tmp = np.empty((t.shape[0], len(have)))
            tab.fill_rows(tmp, [idx[c] for c in have])
            out[:, have] = tmp
        cols[kind] = out
        for i in idx:
            if i is not None:
                tab.release(i)               # its memory goes once copied
    if derived:
        from fditk.io.columns import DEFAULT_VELOCITY_CUTOFF
        from fditk.io.columns import velocity_from_position as differentiate

        cutoff = DEFAULT_VELOCITY_CUTOFF if velocity_from_position is True \
            else float(velocity_from_position)
        c = [joints.index(j) for j in derived]
        cols["dq"][:, c] = differentiate(t, cols["q"][:, c], cutoff)
        log.info("%s: velocities of %s derived from the positions (Savitzky-Golay, -3 dB "
                 "at %g Hz)", path, derived, cutoff)
    used = {"t"} | {f"{k}_{j}" for k in ("q", "dq", "tau") for j in joints}
    for i, h in enumerate(header):
        if h in used:
            tab.release(i)
    others = {h: tab.column(i) for i, h in enumerate(header)
              if h not in used and (keep is None or h in keep)}
    return _check_extra(path, extra, RobotLog(
        np.ascontiguousarray(t), cols["q"], cols["dq"], cols["tau"], list(joints), others,
        str(path), tab.start_time, list(tab.names)))


def log_joints(path, *, topic=None, columns=None) -> list:
    """Joint names that have a ``q_<joint>`` column in a log's header (any format), after
    the renaming ``columns`` (see :func:`read_robot_log`)."""
    path = Path(path)
    fmt = log_format(path)
    if fmt == "csv":
        header = _parse_header(path, _read_text(path, first_line=True))
    elif fmt == "bag":
        from fditk.io.bags import bag_joint_names

        names = bag_joint_names(path, topic=topic)
        if not columns:
            return names
        header = ["t"] + [f"{k}_{j}" for k in ("q", "dq", "tau") for j in names]
    else:
        from fditk.io.arrow import arrow_column_names

        header = arrow_column_names(path, fmt)
    if columns:
        from fditk.io.columns import rename_columns

        header = rename_columns(header, columns, str(path))
    return [h[2:] for h in header if h.startswith("q_")]
