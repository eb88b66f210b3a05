"""Log formats: Parquet and Feather read like the CSV (same columns, same checks, messages
naming row and column), the fast CSV reader giving the careful reader's numbers and, on a
bad file, its messages; write_csv exact and streamed (plain or gzip)."""
import gzip

import numpy as np
import pytest

from fditk.errors import LogFormatError
from fditk.io import RobotLog, log_joints, read_robot_log, read_table, write_csv
from fditk.io.arrow import write_robot_log
from fditk.io.logs import _read_csv_careful, log_format


def _log(n=500, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    return RobotLog(t, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                    rng.normal(size=(n, 2)), ["a", "b"], {"temp": rng.normal(size=n)})


def _table(tmp_path, name, cols, fmt="parquet"):
    import pyarrow as pa
    import pyarrow.feather as pf
    import pyarrow.parquet as pq

    path = tmp_path / name
    table = pa.table(cols)
    pq.write_table(table, path) if fmt == "parquet" else pf.write_feather(table, path)
    return path


@pytest.mark.parametrize("suffix", ["parquet", "feather", "csv", "csv.gz"])
def test_round_trip_every_format(tmp_path, suffix):
    log = _log()
    log.start_time = 1.7e9 + 0.25
    path = write_robot_log(tmp_path / f"log.{suffix}", log)
    back = read_robot_log(path)
    assert back.joints == ["a", "b"] and list(back.extra) == ["temp"]
    for k in ("t", "q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(back, k), getattr(log, k))   # exact: no rounding
    np.testing.assert_array_equal(back.extra["temp"], log.extra["temp"])
    assert back.start_time == (log.start_time if "csv" not in suffix else None)
    assert log_joints(path) == ["a", "b"]
    if suffix == "csv.gz":
        assert path.read_bytes()[:2] == b"\x1f\x8b"
    assert read_robot_log(path, ["b"]).q[:, 0].tolist() == log.q[:, 1].tolist()


def test_arrow_types_and_timestamps(tmp_path):
    import pyarrow as pa

    n = 100
    ts = pa.array(1_700_000_000_000_000 + np.arange(n) * 1000, pa.timestamp("us"))
    path = _table(tmp_path, "ts.feather", {"t": ts, "q_a": np.arange(n, dtype=np.int32),
                                           "dq_a": np.ones(n, bool), "tau_a": np.zeros(n)},
                  fmt="feather")
    log = read_robot_log(path)
    np.testing.assert_allclose(log.t, np.arange(n) * 1e-3, atol=1e-12)
    assert log.start_time == pytest.approx(1.7e9)
    np.testing.assert_array_equal(log.q[:, 0], np.arange(n))
    assert log_format(path) == "feather" and log_format(tmp_path / "x.csv.gz") == "csv"


def test_arrow_logs_get_the_csv_checks(tmp_path):
    t = np.arange(10) * 1e-3
    z = np.zeros(10)

    def bad(name, match, **cols):
        base = {"t": t, "q_a": z, "dq_a": z, "tau_a": z}
        base.update(cols)
        path = _table(tmp_path, name, base)
        with pytest.raises(LogFormatError, match=match):
            read_robot_log(path)

    import pyarrow as pa
    bad("null.parquet", r"null.parquet, row 4, column 'q_a': a missing value \(null\)",
        q_a=pa.array([0.0, 0, 0, None, 0, 0, 0, 0, 0, 0]))
    bad("str.parquet", r"column 'tau_a': values of type string, not numbers",
        tau_a=pa.array(["x"] * 10))
    bad("nan.parquet", r"nan.parquet, row 3, column 'dq_a': value nan \(NaN or infinite\)",
        dq_a=np.where(np.arange(10) == 2, np.nan, 0.0))
    bad("inf.parquet", r"inf.parquet, row 9, column 'tau_a': value -inf \(NaN or infinite\)",
        tau_a=np.where(np.arange(10) == 8, -np.inf, 0.0))
    huge = np.full(10, 1e308)                     # finite, though their sum overflows
    log = read_robot_log(_table(tmp_path, "huge.parquet", {"t": t, "q_a": z, "dq_a": z,
                                                           "tau_a": huge}))
    assert np.array_equal(log.tau[:, 0], huge)
    back = t.copy()
    back[5] = back[3]
    bad("back.parquet", r"back.parquet, row 6, column 't': time must be strictly increasing, "
        r"but t=0.003 follows t=0.004", t=back)
    bad("ms.parquet", r"median sample interval is 1 s.*t must be in seconds", t=t * 1000)
    gap = t.copy()
    gap[7:] += 5.0
    bad("gap.parquet", r"gap.parquet, row 8: a gap of 5.001 s in the recording", t=gap)
    path = _table(tmp_path, "not.parquet", {"x": z, "q_a": z, "dq_a": z, "tau_a": z})
    with pytest.raises(LogFormatError, match=r"no column 't' \(time in seconds\)"):
        read_robot_log(path)
    with pytest.raises(LogFormatError, match=r"column 'dq_b' is missing"):
        read_robot_log(_table(tmp_path, "b.parquet", {"t": t, "q_a": z, "dq_a": z,
                                                              "tau_a": z, "q_b": z}))
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(LogFormatError, match="junk.parquet: not a readable Parquet file"):
        read_robot_log(tmp_path / "junk.parquet")
    with pytest.raises(LogFormatError, match="none.feather: no such file"):
        read_robot_log(tmp_path / "none.feather")


def test_fast_csv_reader_equals_the_careful_one(tmp_path):
    log = _log(2000, seed=3)
    path = write_robot_log(tmp_path / "log.csv", log)
    text = path.read_text()
    # a BOM, CRLF line ends, a blank line and numbers written by hand
    lines = text.splitlines()
    lines[5] = "0.004, 1 ,2e0,-3,4.5,.5,-.25,1E-3,7,8,9,10,11,12".replace(" ", "")
    lines[5] = ",".join(lines[5].split(",")[:len(lines[0].split(","))])
    odd = tmp_path / "odd.csv"
    odd.write_bytes(("\ufeff" + "\r\n".join(lines[:10] + [""] + lines[10:]) + "\r\n")
                    .encode())
    gz = tmp_path / "odd.csv.gz"
    gz.write_bytes(gzip.compress(odd.read_bytes()))
    for p in (path, odd, gz):
        h1, d1 = read_table(p)
        h2, d2 = _read_csv_careful(p)
        assert h1 == h2
        np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(read_robot_log(path).q, log.q)


@pytest.mark.parametrize("line, match", [
    ("0.003,1,2,x,4,5,6,7", r"line 5, column 'dq_a': 'x' is not a number"),
    ("0.003,1,2,3", r"line 5: 4 values but the header has 8 columns"),
    ("0.003,1,2,nan,4,5,6,7", r"line 5, column 'dq_a': value nan \(NaN or infinite\)"),
    ("0.003,1,2,,4,5,6,7", r"line 5, column 'dq_a': '' is not a number"),
])
def test_bad_csv_keeps_the_careful_messages(tmp_path, line, match):
    rows = ["t,q_a,q_b,dq_a,dq_b,tau_a,tau_b,temp"] + \
        [f"{k * 1e-3},1,2,3,4,5,6,7" for k in range(3)] + [line] + \
        [f"{k * 1e-3},1,2,3,4,5,6,7" for k in range(4, 8)]
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(LogFormatError, match=match):
        read_robot_log(path)


def test_write_csv_exact_plain_and_gzip(tmp_path):
    rng = np.random.default_rng(0)
    cols = {"t": np.arange(1000) * 1e-3, "r_a": rng.normal(size=1000) * 1e-7,
            "r_b": rng.normal(size=1000) * 1e5}
    for name in ("r.csv", "r.csv.gz"):
        path = write_csv(tmp_path / name, cols)
        header, data = read_table(path)
        assert header == ["t", "r_a", "r_b"]
        for i, k in enumerate(header):
            np.testing.assert_array_equal(data[:, i], cols[k])
    first = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert first == "t,r_a,r_b"
    path = write_csv(tmp_path / "r6.csv", cols, digits=6)
    assert read_table(path)[1][1, 2] == float(f"{cols['r_b'][1]:.6g}")


@pytest.mark.parametrize("parts", [("panda_gaz2019", "panda_exciting_traj1.csv"),
                                   ("dfki_pendubot", "pendubot_perturbed_02.csv")])
def test_real_logs_fast_reader_and_every_format(tmp_path, parts):
    """The real logs: the fast reader's numbers are the careful reader's, and a log written
    as Parquet or Feather reads back bit for bit."""
    from conftest import shared_file

    src = shared_file(*parts)
    h1, d1 = read_table(src)
    h2, d2 = _read_csv_careful(src)
    assert h1 == h2 and d1.shape[0] > 1000
    np.testing.assert_array_equal(d1, d2)
    log = read_robot_log(src)
    for suffix in ("parquet", "feather"):
        back = read_robot_log(write_robot_log(tmp_path / f"real.{suffix}", log))
        assert back.joints == log.joints and list(back.extra) == list(log.extra)
        for k in ("t", "q", "dq", "tau"):
            np.testing.assert_array_equal(getattr(back, k), getattr(log, k))


@pytest.mark.parametrize("fmt", ["parquet", "feather"])
def test_integers_beyond_2_53_are_refused_naming_the_column(tmp_path, fmt):
    """Epoch nanoseconds as an int64 ``t`` or a uint64 counter cannot become float64
    exactly: refused naming the column and the fix, through the API and the command."""
    import hashlib
    import subprocess
    import sys

    import pyarrow as pa

    n = 50
    z = np.zeros(n)
    t_ns = pa.array(1_700_000_000_000_000_000 + np.arange(n) * 1_000_000, pa.int64())
    big = pa.array(np.full(n, 2 ** 63 + 5, np.uint64))
    arm = {f"{k}_joint{i}": z for i in (1, 2) for k in ("q", "dq", "tau")}
    cases = [({"t": t_ns, **arm}, r"column 't'.*2\^53.*timestamp"),
             ({"t": np.arange(n) * 1e-3, **arm, "count": big}, r"column 'count'.*2\^53.*as float")]
    for k, (cols, match) in enumerate(cases):
        path = _table(tmp_path, f"big{k}.{fmt}", cols, fmt)
        before = hashlib.sha256(path.read_bytes()).hexdigest()
        with pytest.raises(LogFormatError, match=match):
            read_robot_log(path)
        p = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", path, "--robot",
                            "planar_2r", "--json", tmp_path / "r.json"],
                           capture_output=True, text=True)
        assert p.returncode == 2 and "2^53" in p.stderr and "Traceback" not in p.stderr
        assert not (tmp_path / "r.json").exists()
        assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    # integers a float64 holds exactly still read as numbers
    ok = _table(tmp_path, f"ok.{fmt}", {"t": np.arange(n) * 1e-3, "q_a": np.arange(n),
                                        "dq_a": z, "tau_a": pa.array(np.full(n, 2 ** 53))},
                fmt)
    assert read_robot_log(ok).tau[0, 0] == 2.0 ** 53


@pytest.mark.parametrize("value", [b"nan", b"inf", b"-inf", b"1e300", b"soon"])
def test_start_time_metadata_must_be_a_unix_time(tmp_path, value):
    import pyarrow as pa
    import pyarrow.parquet as pq

    z = np.zeros(20)
    path = tmp_path / "log.parquet"
    pq.write_table(pa.table({"t": np.arange(20) * 1e-3, "q_a": z, "dq_a": z, "tau_a": z},
                            metadata={b"fditk.start_time": value}), path)
    with pytest.raises(LogFormatError, match=r"log\.parquet: schema metadata "
                       r"fditk\.start_time .* not a Unix time in seconds"):
        read_robot_log(path)


def test_timestamps_beyond_64_bit_nanoseconds_are_named(tmp_path):
    import pyarrow as pa

    z = np.zeros(10)
    path = _table(tmp_path, "ts.parquet", {"t": pa.array(np.arange(10) * 10 ** 15,
                                                         pa.timestamp("s")),
                                           "q_a": z, "dq_a": z, "tau_a": z})
    with pytest.raises(LogFormatError, match=r"ts\.parquet, column 't': timestamps beyond"):
        read_robot_log(path)


def _wide(n=300, k=40, seed=5):
    """A 2-joint log's columns with ``k`` extra ones (floats, one integer counter) around
    and among the joints' columns."""
    rng = np.random.default_rng(seed)
    cols = {"t": np.arange(n) * 1e-3}
    for i in range(k // 2):
        cols[f"pre_{i}"] = rng.normal(size=n).round(4)
    for kind in ("q", "dq", "tau"):
        for j in ("a", "b"):
            cols[f"{kind}_{j}"] = rng.normal(size=n).round(6)
        cols[f"mid_{kind}"] = rng.normal(size=n).round(4)
    cols["count"] = np.arange(n, dtype=np.int64)
    for i in range(k // 2):
        cols[f"post_{i}"] = rng.normal(size=n).round(4)
    return cols


def _write(tmp_path, name, cols, fmt):
    if fmt != "csv":
        return _table(tmp_path, name, cols, fmt)
    path = tmp_path / name
    names = list(cols)
    rows = zip(*[cols[h].tolist() for h in names])
    path.write_text(",".join(names) + "\n" + "".join(",".join(map(repr, r)) + "\n"
                                                     for r in rows))
    return path


@pytest.mark.parametrize("fmt", ["parquet", "feather", "csv"])
def test_extra_columns_not_read_are_named_and_the_arrays_the_same(tmp_path, fmt, monkeypatch):
    """``extra=False`` (what the commands read): the same arrays as reading every column,
    no values of the others, their names in file order; a Parquet or Feather file read
    with the columns projected (only ``t``, the joints' and the integer ones decoded)."""
    cols = _wide()
    path = _write(tmp_path, f"wide.{fmt}", cols, fmt)
    others = [h for h in cols if h not in {"t", "q_a", "q_b", "dq_a", "dq_b", "tau_a", "tau_b"}]
    asked = []
    if fmt == "parquet":
        import pyarrow.parquet as pq

        read = pq.ParquetFile.read
        monkeypatch.setattr(pq.ParquetFile, "read",
                            lambda self, columns=None, **kw: asked.append(columns) or
                            read(self, columns=columns, **kw))
    elif fmt == "feather":
        import pyarrow.feather as pf

        read = pf.read_table
        monkeypatch.setattr(pf, "read_table", lambda p, columns=None, **kw:
                            asked.append(columns) or read(p, columns=columns, **kw))
    log = read_robot_log(path, extra=False)
    if fmt != "csv":
        assert asked == [["t", "q_a", "q_b", "dq_a", "dq_b", "tau_a", "tau_b", "count"]]
    assert log.joints == ["a", "b"] and log.extra == {}
    assert log.columns == list(cols) and log.other_columns == others
    for kind in ("q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(log, kind),
                                      np.column_stack([cols[f"{kind}_a"], cols[f"{kind}_b"]]))
    np.testing.assert_array_equal(log.t, cols["t"])
    full = read_robot_log(path)
    assert list(full.extra) == others and full.other_columns == others
    for kind in ("t", "q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(log, kind), getattr(full, kind))
    one = read_robot_log(path, ["b"], extra=["mid_dq", "count"])
    assert list(one.extra) == ["mid_dq", "count"]
    np.testing.assert_array_equal(one.extra["mid_dq"], cols["mid_dq"])
    np.testing.assert_array_equal(one.extra["count"], cols["count"])
    assert one.other_columns == [h for h in cols if h not in {"t", "q_b", "dq_b", "tau_b"}]
    np.testing.assert_array_equal(one.q[:, 0], cols["q_b"])
    with pytest.raises(LogFormatError, match=r"column\(s\) \['nope'\] missing"):
        read_robot_log(path, extra=["nope"])


@pytest.mark.parametrize("fmt", ["parquet", "feather", "csv"])
def test_columns_not_read_keep_the_checks_a_schema_or_the_text_gives(tmp_path, fmt):
    """A column not read is still checked as far as it costs no decoding: a Parquet or
    Feather column's type (strings refused), an integer column's 2^53 bound (integer
    columns are read), every CSV field (the text is scanned: a non-number refused naming
    its line).  A NaN in a Parquet/Feather column not read is not seen (its values are
    not decoded); reading every column still refuses it."""
    import pyarrow as pa

    cols = _wide(n=60, k=6)
    if fmt == "csv":
        path = _write(tmp_path, "bad.csv", cols, fmt)
        lines = path.read_text().splitlines()
        row = lines[9].split(",")
        row[-1] = "n/a"
        lines[9] = ",".join(row)
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(LogFormatError, match=r"bad.csv, line 10, column 'post_2': 'n/a' "
                                                 r"is not a number"):
            read_robot_log(path, extra=False)
        nan = dict(cols, mid_q=np.where(np.arange(60) == 4, np.nan, cols["mid_q"]))
        path = _write(tmp_path, "nan.csv", nan, fmt)
        with pytest.raises(LogFormatError, match=r"line 6, column 'mid_q'.*NaN or infinite"):
            read_robot_log(path, extra=False)
        return
    path = _write(tmp_path, f"str.{fmt}", dict(cols, note=pa.array(["x"] * 60)), fmt)
    with pytest.raises(LogFormatError, match=r"column 'note': values of type string"):
        read_robot_log(path, extra=False)
    big = dict(cols, count=pa.array(np.full(60, 2 ** 63 + 5, np.uint64)))
    with pytest.raises(LogFormatError, match=r"column 'count'.*2\^53"):
        read_robot_log(_write(tmp_path, f"big.{fmt}", big, fmt), extra=False)
    nan = dict(cols, mid_q=np.where(np.arange(60) == 4, np.nan, cols["mid_q"]))
    path = _write(tmp_path, f"nan.{fmt}", nan, fmt)
    assert read_robot_log(path, extra=False).other_columns[0] == "pre_0"
    with pytest.raises(LogFormatError, match=r"row 5, column 'mid_q'.*NaN or infinite"):
        read_robot_log(path)


@pytest.mark.parametrize("fmt", ["parquet", "feather", "csv"])
def test_io_log_extra_columns_not_read_are_named(tmp_path, fmt):
    """An input/output log read with ``extra=False`` (``fditk bank isolate``): the outputs
    and inputs of the full read, the other columns named, not read."""
    from fditk.io import read_io_log

    rng = np.random.default_rng(9)
    n = 200
    cols = {"t": np.arange(n) * 1e-2, "aux_0": rng.normal(size=n).round(3),
            "y_h1": rng.normal(size=n).round(5), "u_1": rng.normal(size=n).round(5),
            "aux_1": rng.normal(size=n).round(3), "y_h2": rng.normal(size=n).round(5)}
    path = _write(tmp_path, f"io.{fmt}", cols, fmt)
    log, full = read_io_log(path, extra=False), read_io_log(path)
    assert log.extra == {} and list(full.extra) == ["aux_0", "aux_1"]
    assert log.other_columns == full.other_columns == ["aux_0", "aux_1"]
    assert log.y_names == full.y_names == ["h1", "h2"] and log.u_names == ["1"]
    np.testing.assert_array_equal(log.y, np.column_stack([cols["y_h1"], cols["y_h2"]]))
    np.testing.assert_array_equal(log.u, full.u)
    np.testing.assert_array_equal(log.t, cols["t"])
    sel = read_io_log(path, ["h2"], ["1"], extra=False)
    assert sel.other_columns == ["aux_0", "y_h1", "aux_1"]
    np.testing.assert_array_equal(sel.y[:, 0], cols["y_h2"])
