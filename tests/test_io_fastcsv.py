"""The C CSV parser (fditk.io.fastcsv): every value the double Python's float gives, bit for
bit; the files it does not take fall back to the readers that name the problem."""
import ctypes
import gzip
import struct

import numpy as np
import pytest

from fditk.io import LogFormatError, fastcsv, read_robot_log, read_table
from fditk.io import logs as L

from conftest import shared_file


def _bits(x):
    return struct.pack("<d", x)


def parse_double(text) -> float | None:
    """One field as the C parser converts it (None when it does not take it)."""
    b = text.encode("ascii") if isinstance(text, str) else bytes(text)
    out = ctypes.c_double()
    return out.value if fastcsv.library().fditk_parse_double(b, len(b), ctypes.byref(out)) \
        == 0 else None


def skip_double(text) -> bool:
    """Whether the C parser takes one field of a column it does not keep."""
    b = text.encode("ascii") if isinstance(text, str) else bytes(text)
    return fastcsv.library().fditk_skip_double(b, len(b)) == 0


def _random_texts(n=6000, seed=1):
    """Decimal texts of every form a log holds: shortest repr, %.17g, %.9g, rounded,
    subnormals, huge/tiny exponents, >19 significant digits, signs, '-0'."""
    rng = np.random.default_rng(seed)
    mant = rng.uniform(-10, 10, n)
    expo = rng.integers(-330, 309, n)
    vals = mant * 10.0 ** (expo.astype(float) / 4)          # wide but finite, mostly
    vals = np.concatenate([vals, rng.standard_normal(n), mant * 1e-310,
                           np.round(rng.standard_normal(n), 6)])
    vals = vals[np.isfinite(vals)]
    out = []
    for k, v in enumerate(vals):
        fmt = ("{!r}", "%.17g", "%.9g", "%.3e", "%.25g", "%.12f")[k % 6]
        out.append(fmt.format(float(v)) if fmt == "{!r}" else fmt % v)
    out += ["0", "-0", "+0.0", "-0.0e5", ".5", "5.", "-.5e-3", "1e-320", "4.9e-324",
            "2.4703282292062327e-324", "2.4703282292062328e-324", "1.7976931348623157e308",
            "2.2250738585072011e-308", "9007199254740993", "9007199254740992",
            "18014398509481986", "18014398509481990", "9223372036854775807",
            "9999999999999999999", "0.9999999999999999999", "1.0000000000000000001e-27",
            "123456789012345678901234567890", "0.1", "1E22", "1e23", "8.98846567431158e307",
            "1e-400", "000000000000000000000001.5", "0.000000000000000000000000000001234",
            "+3", "-1234.5678E+2", "1.00000000000000011102230246251565404236316680908203125"]
    return out


def test_every_value_is_the_double_float_gives():
    texts = _random_texts()
    got = [parse_double(s) for s in texts]
    bad = [(s, g, float(s)) for s, g in zip(texts, got)
           if g is None or _bits(g) != _bits(float(s))]
    assert not bad, bad[:5]


def test_long_mantissas_and_halfway_points_are_rounded_as_float_rounds_them():
    """17-19 digit mantissas beyond 2^53 (the extended-precision path), many of them exact
    or near halfway points between doubles (odd integers in [2^53, 2^54) all are)."""
    rng = np.random.default_rng(4)
    ints = [int(x) for x in rng.integers(2**53, 2**63, 4000, dtype=np.uint64)]
    ints += [2**53 + 2 * int(k) + 1 for k in rng.integers(0, 2**40, 2000)]
    ints += [2**54 + 4 * int(k) + 2 for k in rng.integers(0, 2**40, 2000)]
    texts = []
    for k, i in enumerate(ints):
        d = str(i)
        cut = int(rng.integers(0, len(d) + 1))
        e = int(rng.integers(-8, 9))
        texts.append(f"{'-' if k % 3 == 0 else ''}{d[:cut]}.{d[cut:]}e{e}" if k % 2 else d)
    texts += ["%.17g" % x for x in rng.uniform(0, 1e4, 4000)]
    # 19-digit neighbours of halfway points (where rounding twice would go wrong)
    from decimal import Decimal, getcontext

    getcontext().prec = 80
    for x in rng.uniform(0.5, 2e6, 3000):
        h = (Decimal(float(x)) + Decimal(float(np.nextafter(x, np.inf)))) / 2
        digits = f"{h:.18e}"                    # 19 significant digits, rounded
        texts += [digits, f"{h:.30e}"[:21] + digits[-4:]]    # and truncated
    got = [parse_double(s) for s in texts]
    bad = [(s, g, float(s)) for s, g in zip(texts, got)
           if g is None or _bits(g) != _bits(float(s))]
    assert not bad, bad[:5]


@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "NaN", "Infinity", "0x1p3", "1_0",
                                  " 1", "1 ", "1e", "e5", "", "-", "+", ".", "1.2.3", "1e5.0",
                                  "1e999", "-1e400", "--1", "1,5", "'1'", '"1"', "١"])
def test_refuses_what_is_not_a_plain_finite_decimal(text):
    b = text.encode()
    assert fastcsv.library().fditk_parse_double(b, len(b), fastcsv.ctypes.byref(
        fastcsv.ctypes.c_double())) != 0


def _write(path, header, rows, newline="\n", bom=False, end=True, gz=False):
    text = newline.join([",".join(header)] + [",".join(r) for r in rows])
    text = ("\ufeff" if bom else "") + text + (newline if end else "")
    data = text.encode()
    path.write_bytes(gzip.compress(data) if gz else data)
    return path


def _reference(rows):
    return np.array([[float(c) for c in r] for r in rows])


@pytest.mark.parametrize("form", ["plain", "crlf", "bom", "no_end", "blank", "gz"])
def test_robot_log_same_as_float_and_as_the_other_readers(tmp_path, form, monkeypatch):
    texts = _random_texts(300, seed=2)
    rng = np.random.default_rng(3)
    n = 200
    header = ["t", "q_a", "q_b", "q", "dq_a", "dq_b", "tau_b", "tau_a"]
    rows = [[repr(k * 1e-3)] + [texts[rng.integers(len(texts))] for _ in header[1:]]
            for k in range(n)]
    if form == "blank":
        rows.insert(50, [""])
        rows.insert(120, [""])
    path = _write(tmp_path / "log.csv", header, rows, newline="\r\n" if form == "crlf" else "\n",
                  bom=form == "bom", end=form != "no_end", gz=form == "gz")
    ref = _reference([r for r in rows if r != [""]])
    assert L._read_robot_csv_c(path, None) is not None      # the C parser took it
    log = read_robot_log(path)
    assert log.joints == ["a", "b"]
    for arr, cols in ((log.q, [1, 2]), (log.dq, [4, 5]), (log.tau, [7, 6])):
        assert arr.flags.c_contiguous and arr.shape == (n, 2)
        assert arr.tobytes() == np.ascontiguousarray(ref[:, cols]).tobytes()
    assert log.t.tobytes() == ref[:, 0].tobytes()
    assert log.extra["q"].tobytes() == ref[:, 3].tobytes()
    sub = read_robot_log(path, ["b"])
    assert sub.tau.tobytes() == ref[:, [6]].tobytes() and set(sub.extra) == {"q", "q_a",
                                                                              "dq_a", "tau_a"}
    twice = read_robot_log(path, ["b", "a", "b"])            # (the general path)
    assert twice.q.tobytes() == ref[:, [2, 1, 2]].tobytes()
    header2, data = read_table(path)
    assert header2 == header and data.tobytes() == ref.tobytes()
    monkeypatch.setenv("FDITK_FASTCSV", "0")                 # pyarrow / careful reader
    other = read_robot_log(path)
    for k in ("t", "q", "dq", "tau"):
        assert getattr(other, k).tobytes() == getattr(log, k).tobytes()


def _good_rows(n):
    return [[repr(k * 1e-3), repr(0.5 + k * 1e-6), "0.25", "-1.5"] for k in range(n)]


@pytest.mark.parametrize("change, match", [
    (lambda r: r[700].__setitem__(2, "inf"), r"line 702, column 'dq_a': value inf \(NaN or "
                                              r"infinite\)"),
    (lambda r: r[700].__setitem__(3, "nan"), r"line 702, column 'tau_a': value nan"),
    (lambda r: r[900].__setitem__(1, "abc"), r"line 902, column 'q_a': 'abc' is not a number"),
    (lambda r: r[900].append("1"), r"line 902: 5 values but the header has 4 columns"),
    (lambda r: r[900].pop(), r"line 902: 3 values but the header has 4 columns"),
    (lambda r: r.__setitem__(slice(0, None), []), r"needs at least 2 samples, has 0"),
    (lambda r: r[1].append(""), r"line 3: 5 values but the header has 4 columns"),
    (lambda r: r[999].__setitem__(3, "1e999"), r"line 1001, column 'tau_a': value inf"),
    (lambda r: r[5].__setitem__(0, r[4][0]), r"line 7, column 't': time must be strictly "
                                             "increasing"),
    (lambda r: r[600].__setitem__(0, "10.0"), r"line 603, column 't': time must be strictly "
                                            r"increasing, but t=0.601 follows t=10.0"),
])
def test_bad_lines_keep_their_messages(tmp_path, change, match, monkeypatch):
    rows = _good_rows(1000)
    change(rows)
    path = _write(tmp_path / "bad.csv", ["t", "q_a", "dq_a", "tau_a"], rows)
    with pytest.raises(LogFormatError, match=match) as fast:
        read_robot_log(path)
    monkeypatch.setenv("FDITK_FASTCSV", "0")
    with pytest.raises(LogFormatError) as slow:
        read_robot_log(path)
    assert str(fast.value) == str(slow.value)


def test_without_a_compiler_pyarrow_reads_the_same(tmp_path, monkeypatch):
    path = _write(tmp_path / "log.csv", ["t", "q_a", "dq_a", "tau_a"], _good_rows(300))
    fast = read_robot_log(path)
    monkeypatch.setenv("FDITK_CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(fastcsv, "_TRIED", False)
    monkeypatch.setattr(fastcsv, "_LIB", None)
    assert fastcsv.library() is None
    assert L._read_robot_csv_c(path, None) is None
    other = read_robot_log(path)
    assert other.q.tobytes() == fast.q.tobytes() and other.t.tobytes() == fast.t.tobytes()
    monkeypatch.setattr(fastcsv, "_TRIED", False)            # the next test builds it again


@pytest.mark.parametrize("parts", [("dfki_pendubot", "pendubot_perturbed_01.csv"),
                                   ("panda_gaz2019", "panda_exciting_traj1.csv")])
def test_real_logs_as_float_reads_them(parts):
    import csv

    path = shared_file(*parts)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    ref = _reference(rows[1:])
    header, data = read_table(path)
    assert header == rows[0] and data.tobytes() == ref.tobytes()
    log = read_robot_log(path)
    assert L._read_robot_csv_c(path, None) is not None
    assert log.t.tobytes() == ref[:, 0].tobytes()


@pytest.mark.parametrize("segment", [50, 257, 4096])
def test_segments_of_the_file_read_as_the_whole(tmp_path, monkeypatch, segment):
    """The parser takes a mapped file a segment at a time (cut after a line end)."""
    rows = _good_rows(400)
    for k in (37, 38, 200):
        rows.insert(k, [""])
    path = _write(tmp_path / "log.csv", ["t", "q_a", "dq_a", "tau_a"], rows, newline="\r\n",
                  end=False)
    whole = read_robot_log(path)
    monkeypatch.setattr(L, "_SEGMENT", segment)
    assert L._read_robot_csv_c(path, None) is not None
    part = read_robot_log(path)
    assert part.t.size == 400
    for k in ("t", "q", "dq", "tau"):
        assert getattr(part, k).tobytes() == getattr(whole, k).tobytes()
    rows[350][2] = "x1"
    path = _write(tmp_path / "bad.csv", ["t", "q_a", "dq_a", "tau_a"], rows)
    with pytest.raises(LogFormatError, match=r"line 352, column 'dq_a': 'x1' is not a number"):
        read_robot_log(path)


def test_gzip_logs_every_member_and_damage_as_before(tmp_path, monkeypatch):
    rows = _good_rows(600)
    plain = _write(tmp_path / "log.csv", ["t", "q_a", "dq_a", "tau_a"], rows)
    text = plain.read_bytes()
    cut = text.index(b"\n", len(text) // 2) + 1
    multi = tmp_path / "multi.csv.gz"
    multi.write_bytes(gzip.compress(text[:cut]) + gzip.compress(text[cut:]))
    assert L._gunzip(multi.read_bytes()).tobytes() == text
    assert read_robot_log(multi).q.tobytes() == read_robot_log(plain).q.tobytes()
    whole = gzip.compress(text)
    for name, data in (("short.csv.gz", whole[:len(whole) // 2]),
                       ("junk.csv.gz", whole + b"junk after the data")):
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(LogFormatError) as fast:
            read_robot_log(path)
        monkeypatch.setenv("FDITK_FASTCSV", "0")
        with pytest.raises(LogFormatError) as slow:
            read_robot_log(path)
        monkeypatch.delenv("FDITK_FASTCSV")
        assert str(fast.value) == str(slow.value)


def test_a_field_not_kept_is_taken_exactly_when_a_kept_one_is():
    """The C parser steps over the fields of a column not kept without converting them,
    taking (and refusing) exactly the fields it converts for a kept column."""
    texts = _random_texts(800) + ["inf", "-inf", "nan", "0x1p3", "1_0", " 1", "1 ", "1e", "e5",
                                  "", "-", "+", ".", "1.2.3", "1e5.0", "1e999", "-1e400",
                                  "--1", "'1'", "١", "+.5", "5.", "-0", "1" * 300,
                                  "1" * 301, "9" * 309, "9" * 310, "0" * 400 + "1",
                                  "1" + "0" * 308, "1" + "0" * 309, "0." + "0" * 400 + "1",
                                  "1e-400", "12345678901234567890e3", "1.5E+2", "3,4"]
    got = [skip_double(s.encode()) for s in texts]
    want = [parse_double(s.encode()) is not None for s in texts]
    bad = [(s[:40], g) for s, g, w in zip(texts, got, want) if g != w]
    assert not bad, bad[:5]
    assert want.count(False) >= 20          # the refused forms are in the comparison


def test_columns_not_kept_are_stepped_over_and_still_checked(tmp_path):
    """Columns not kept get no array; the kept ones are those of the full parse; a field
    of a column not kept that is not a number still stops the parse where it is."""
    rng = np.random.default_rng(3)
    vals = rng.standard_normal((40, 5)).round(4)
    body = "".join(",".join(repr(float(v)) for v in row) + "\n" for row in vals)
    buf = np.frombuffer(body.encode(), np.uint8)
    dests = [np.empty(40), None, np.empty(40), None, None]
    assert fastcsv.parse_into(buf, dests, 40) == 40
    np.testing.assert_array_equal(dests[0], vals[:, 0])
    np.testing.assert_array_equal(dests[2], vals[:, 2])
    bad = body.split("\n")
    row = bad[7].split(",")
    row[3] = "nan"
    bad[7] = ",".join(row)
    buf = np.frombuffer("\n".join(bad).encode(), np.uint8)
    assert fastcsv.parse_into(buf, [np.empty(40), None, np.empty(40), None, None], 40) == (7, 3)
