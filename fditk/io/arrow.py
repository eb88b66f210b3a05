"""Parquet and Feather (Arrow IPC) logs through pyarrow: the CSV log's columns, one numeric
column each (``t`` in seconds, or an Arrow timestamp), and the writer of every log format.

A file may record when its first sample was taken in its schema metadata
(``fditk.start_time``, Unix seconds); :func:`write_robot_log` writes it.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["read_arrow_table", "arrow_column_names", "arrow_schema", "write_robot_log",
           "START_TIME_KEY"]

#: Schema-metadata key of the Unix time of the first sample.
START_TIME_KEY = b"fditk.start_time"

_NAMES = {"parquet": "Parquet", "feather": "Feather (Arrow IPC)"}


def _check_path(path: Path):
    from fditk.io.table import check_file

    check_file(path)


def _read(path: Path, fmt: str, pick=None):
    """The table of a Parquet or Feather file: every column, or those ``pick(schema)``
    names (the file opened, and a Parquet footer parsed, once)."""
    import pyarrow as pa

    _check_path(path)
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            # without pre-buffering: the file is not held whole beside its decoded columns
            if pick is None:
                return pq.read_table(path, pre_buffer=False)
            with pq.ParquetFile(path, pre_buffer=False) as fh:
                return fh.read(columns=pick(fh.schema_arrow))
        import pyarrow.feather as pf

        columns = None
        if pick is not None:
            import pyarrow.ipc as ipc

            with pa.memory_map(str(path)) as src:
                columns = pick(ipc.open_file(src).schema)
        return pf.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as exc:
        raise LogFormatError(f"{path}: not a readable {_NAMES[fmt]} file ({exc})") from None


def arrow_schema(path, fmt: str):
    """The Arrow schema of a Parquet or Feather file, without reading its data."""
    import pyarrow as pa

    path = Path(path)
    _check_path(path)
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            return pq.read_schema(path)
        import pyarrow.ipc as ipc

        with pa.memory_map(str(path)) as src:
            return ipc.open_file(src).schema
    except (pa.ArrowException, OSError) as exc:
        raise LogFormatError(f"{path}: not a readable {_NAMES[fmt]} file ({exc})") from None


def arrow_column_names(path, fmt: str) -> list:
    """The column names of a Parquet or Feather file, without reading its data."""
    return [str(n) for n in arrow_schema(path, fmt).names]


def _not_numbers(path, name, typ):
    return LogFormatError(f"{path}, column {name!r}: values of type {typ}, not numbers; "
                          "a log holds numbers only (time in seconds in 't')")


def _kind(pa, typ) -> str:
    """What a column of type ``typ`` is to a log: ``"int"``, ``"number"`` (float, bool),
    ``"time"`` (a timestamp: ``t`` only) or ``"other"``."""
    if pa.types.is_integer(typ):
        return "int"
    if pa.types.is_floating(typ) or pa.types.is_boolean(typ):
        return "number"
    return "time" if pa.types.is_timestamp(typ) else "other"


def read_arrow_table(path, fmt: str, columns=None):
    """A Parquet or Feather log as a log table (names and float columns).

    Integer, float and boolean columns become float64; an Arrow timestamp ``t`` becomes
    seconds from its first value (and ``start_time`` that value).

    ``columns`` (a set of names, or a function of the file's column names giving one;
    None: all): the columns read (pyarrow's column projection: the others' data are not
    decoded).  Every column's type is checked from
    the schema, and an integer column is read whether selected or not (for the 2^53
    check); the table's ``names`` lists every column.

    Raises
    ------
    LogFormatError
        Not such a file; a column that is not numeric, or holds a missing value (null).
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    from fditk.io.table import Table

    path = Path(path)
    names = None

    def pick(schema):
        """The columns to read: those selected and, for their check, the integer ones;
        every other one's type checked here."""
        nonlocal names, columns
        from fditk.io.table import check_names

        names = [str(n) for n in schema.names]
        check_names(path, names)
        if callable(columns):
            columns = columns(names)
        kinds, out = {}, []
        for name, typ in zip(names, schema.types):
            kind = kinds.get(typ.id)
            if kind is None:
                kind = kinds[typ.id] = _kind(pa, typ)
            if name in columns or kind == "int":
                out.append(name)
            elif kind == "other" or (kind == "time" and name != "t"):
                raise _not_numbers(path, name, typ)
        return out

    table = _read(path, fmt, None if columns is None else pick)
    start = _start_time(path, table.schema.metadata or {})
    header = [str(n) for n in table.column_names]
    cols = []
    for name in header:
        col = table.column(0)
        table = table.remove_column(0)
        typ = col.type
        if pa.types.is_float64(typ) and not col.null_count:
            cols.append(col)                 # kept in Arrow's memory until copied out
            continue
        if col.null_count:
            k = int(np.argmax(pc.is_null(col).to_numpy(zero_copy_only=False)))
            raise LogFormatError(f"{path}, row {k + 1}, column {name!r}: a missing value "
                                 "(null); fill or drop that row")
        if pa.types.is_timestamp(typ) and name == "t":
            try:
                ns = col.cast(pa.timestamp("ns")).cast(pa.int64()).to_numpy()
            except pa.ArrowException as exc:
                raise LogFormatError(f"{path}, column 't': timestamps beyond what nanoseconds "
                                     f"since 1970 hold in 64 bits ({exc}); fix the clock") from None
            a = (ns - ns[0]) * 1e-9 if ns.size else ns.astype(float)
            start = float(ns[0]) * 1e-9 if ns.size else start
        elif pa.types.is_integer(typ):
            a = _exact_floats(path, name, col)
        elif pa.types.is_floating(typ) or pa.types.is_boolean(typ):
            a = col.cast(pa.float64()).to_numpy()
        else:
            raise _not_numbers(path, name, typ)
        cols.append(np.asarray(a, dtype=float))
    if columns is not None:                  # the integer columns read for their check only
        keep = [i for i, h in enumerate(header) if h in columns]
        header, cols = [header[i] for i in keep], [cols[i] for i in keep]
    return Table(path, header, cols, fmt, start, names)


#: The largest integer every float64 holds exactly (2^53).
_EXACT = 1 << 53
#: Unix times (s) a log's ``start_time`` may hold: 1900 to 2200.
_UNIX_RANGE = (-2.3e9, 7.3e9)


def _start_time(path, meta) -> float | None:
    """The ``fditk.start_time`` of a schema's metadata: a finite Unix time in seconds."""
    if START_TIME_KEY not in meta:
        return None
    raw = meta[START_TIME_KEY]
    try:
        start = float(raw)
    except ValueError:
        start = math.nan
    if not (_UNIX_RANGE[0] <= start <= _UNIX_RANGE[1]):
        raise LogFormatError(f"{path}: schema metadata {START_TIME_KEY.decode()} = "
                             f"{raw[:40]!r} is not a Unix time in seconds (a finite number "
                             "between the years 1900 and 2200); fix it or remove the key")
    return start


def _exact_floats(path, name, col) -> np.ndarray:
    """An integer column as float64, refused where a value is beyond 2^53 (a float64 would
    round it: epoch nanoseconds, a uint64 counter)."""
    import pyarrow as pa

    ints = col.to_numpy(zero_copy_only=False)
    big = ints > _EXACT
    if ints.dtype.kind == "i":
        big |= ints < -_EXACT
    if big.any():
        k = int(np.argmax(big))
        hint = ("an integer clock (epoch nanoseconds?): store t in seconds as float, or as "
                "an Arrow timestamp") if name == "t" else \
            "store the column as float, in its physical unit"
        raise LogFormatError(f"{path}, row {k + 1}, column {name!r}: the integer {int(ints[k])} "
                             "is beyond 2^53, which a float64 cannot hold exactly; " + hint)
    return col.cast(pa.float64()).to_numpy()


def write_robot_log(path, log, fmt: str | None = None, *, force=True) -> Path:
    """Write a :class:`~fditk.io.RobotLog` (or a simulation's result) as CSV (``.csv``, gzip for ``.csv.gz``), Parquet
    or Feather (by the suffix, or ``fmt``), atomically.

    Columns ``t, q_<joint>..., dq_<joint>..., tau_<joint>...`` then the log's other
    columns; a Parquet or Feather file keeps ``start_time`` in its metadata.  A ``path``
    of ``-`` (standard output, :func:`fditk.io.files.is_stdout`) is CSV unless ``fmt``
    says otherwise.
    """
    from fditk.io.files import atomic_write_with, is_stdout, write_csv
    from fditk.io.table import log_format

    if fmt is None and is_stdout(path):
        fmt = "csv"
    path = Path(path)
    if fmt is None:
        name = path.name.lower()
        fmt = "csv" if name.endswith((".csv", ".csv.gz")) else log_format(path)
        if fmt == "csv" and not name.endswith((".csv", ".csv.gz")):
            fmt = path.suffix or "file without a suffix"
    cols = {"t": log.t}
    for kind, arr in (("q", log.q), ("dq", log.dq), ("tau", log.tau)):
        for i, j in enumerate(log.joints):
            cols[f"{kind}_{j}"] = arr[:, i]
    for k, v in (getattr(log, "extra", None) or {}).items():   # a SimulationResult has none
        if k not in cols:
            cols[k] = v
    if fmt == "csv":
        return write_csv(path, cols, force=force)
    if fmt not in ("parquet", "feather"):
        raise LogFormatError(f"{path}: fditk writes logs as .csv, .csv.gz, .parquet or "
                             f".feather, not as a {fmt}; choose one of those suffixes")
    import pyarrow as pa

    meta = {START_TIME_KEY: repr(float(log.start_time)).encode()} \
        if log.start_time is not None else None
    table = pa.table({k: np.asarray(v, dtype=float) for k, v in cols.items()}, metadata=meta)

    def fill(tmp):
        if fmt == "parquet":
            import pyarrow.parquet as pq

            pq.write_table(table, tmp)
        else:
            import pyarrow.feather as pf

            pf.write_feather(table, tmp)
    return atomic_write_with(path, fill, force=force)
