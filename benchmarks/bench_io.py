"""Log reading and writing speed: rows/s and peak memory of ``read_robot_log`` on a generated
2 M-row 6-joint log (CSV, gzip CSV, Parquet, Feather) and of ``write_csv`` of a residual.

Each case runs in a fresh process (one core: pyarrow's threads off) so that its peak
resident memory (``ru_maxrss``) is its own; memory is given as the peak growth over the
process after imports, relative to the log's float64 array (n x 19 x 8 bytes); speed as
wall-clock and as CPU time (rows per CPU second: what one core does, less disturbed by a
loaded machine than the wall clock).  The
first row, ``csv (old)``, is the careful line-by-line reader (the one before pyarrow, still
the fallback that names a bad line): the others' speed-ups over it are measured in the
same run, which matters on a loaded machine.  ``csv, pyarrow`` is pyarrow's reader (the
reader without a C compiler, ``FDITK_FASTCSV=0``) on one core, ``pyarrow, cores`` the same
on every core; ``read csv (C)`` is fditk's C parser (:mod:`fditk.io.fastcsv`, one core),
what ``read_robot_log`` uses for a CSV, plain or gzip; every other case runs on one core.

The wide-file table: the same log (``--wide-rows``, 20 s at 1 kHz) without and with
``--wide-cols`` (5000) extra columns fditk ignores, read as the commands read it
(``read_robot_log(path, joints, extra=False)``: Parquet and Feather columns projected
away, a CSV's fields stepped over by the C parser), best of 3 in a fresh process, one
core; ``ratio`` is wide over narrow (the target: <= 1.2), ``added`` their difference (for
Parquet and Feather a cost per file, their schema of 5000 more columns, not per row).
``all read`` is the wide file with every column decoded (``extra=True``, what every read
did before; once).  A CSV's ignored
fields are still text to scan (each is checked as a number): ``scan`` is the time of
counting its lines alone (``memchr``), the floor of any reader of that text.

    python benchmarks/bench_io.py [--rows N] [--wide-rows N] [--wide-cols K] [--only wide]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = ["careful", "csv-arrow", "csv-threads", "csv", "csv.gz", "parquet", "feather",
         "write_csv"]


def _make(folder: Path, n: int):
    import numpy as np

    from fditk.io import RobotLog
    from fditk.io.arrow import write_robot_log

    rng = np.random.default_rng(0)
    joints = [f"j{i}" for i in range(6)]
    t = np.arange(n) * 1e-3
    q = np.sin(t[:, None] * (1 + np.arange(6))) + 1e-4 * rng.standard_normal((n, 6))
    dq = np.cos(t[:, None] * (1 + np.arange(6))) + 1e-3 * rng.standard_normal((n, 6))
    tau = 10 * rng.standard_normal((n, 6))
    # at the resolution robots record: encoders 1e-6 rad, velocities 1e-5 rad/s, torques
    # 1e-3 N m (full 17-digit noise would make every number twice as long as a real log's)
    log = RobotLog(t, q.round(6), dq.round(5), tau.round(3), joints)
    for suffix in ("csv", "csv.gz", "parquet", "feather"):
        write_robot_log(folder / f"log.{suffix}", log)
    write_robot_log(folder / "small.parquet", RobotLog(t[:1000], q[:1000], dq[:1000],
                                                      tau[:1000], joints))


WIDE = ["csv", "parquet", "feather"]


def _make_wide(folder: Path, n: int, k: int):
    """The log of ``n`` rows without (``narrow.*``) and with ``k`` extra columns
    (``wide.*``): sensor-like values at 1e-3 resolution."""
    import numpy as np

    from fditk.io import RobotLog
    from fditk.io.arrow import write_robot_log

    rng = np.random.default_rng(1)
    joints = [f"j{i}" for i in range(6)]
    t = np.arange(n) * 1e-3
    q = (np.sin(t[:, None] * (1 + np.arange(6))) + 1e-4 * rng.standard_normal((n, 6))).round(6)
    dq = (np.cos(t[:, None] * (1 + np.arange(6)))).round(5)
    tau = (10 * rng.standard_normal((n, 6))).round(3)
    extra = {f"aux_{i}": (rng.standard_normal(n) * 10).round(3) for i in range(k)}
    for suffix in WIDE:
        write_robot_log(folder / f"narrow.{suffix}", RobotLog(t, q, dq, tau, joints))
        write_robot_log(folder / f"wide.{suffix}", RobotLog(t, q, dq, tau, joints, extra))


def _wide_child(case: str, folder: Path):
    """Best of 3 reads of one wide-table file: ``<fmt>-<narrow|wide|all|scan>`` (``all``
    read once: it takes long)."""
    import numpy as np
    import pyarrow as pa

    from fditk.io import read_robot_log

    pa.set_cpu_count(1)
    pa.set_io_thread_count(1)
    fmt, kind = case.split("-")
    joints = [f"j{i}" for i in range(6)]
    path = folder / f"{'narrow' if kind == 'narrow' else 'wide'}.{fmt}"
    read_robot_log(folder / f"narrow.{fmt}", joints, extra=False)       # warm the imports
    best = np.inf
    for _ in range(1 if kind == "all" else 3):
        t0 = time.perf_counter()
        if kind == "scan":
            from fditk.io import fastcsv

            with open(path, "rb") as fh:
                import mmap

                mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
                rows = fastcsv.count_lines(np.frombuffer(mm, np.uint8)) - 1
                del mm
        else:
            log = read_robot_log(path, joints, extra=kind == "all")
            rows = log.n_samples
            assert np.isfinite(log.tau).all() and len(log.other_columns) >= 0
        best = min(best, time.perf_counter() - t0)
    print(json.dumps({"case": case, "rows": rows, "s": best,
                      "mb": os.path.getsize(path) / 2**20}))


def _wide_table(a, tmp):
    folder = Path(tmp)
    stamp = folder / f"wide_{a.wide_rows}_{a.wide_cols}"
    t0 = time.perf_counter()
    if not stamp.exists():
        folder.mkdir(parents=True, exist_ok=True)
        _make_wide(folder, a.wide_rows, a.wide_cols)
        stamp.touch()
    print(f"\nwide file: a {a.wide_rows}-row 6-joint log without and with {a.wide_cols} "
          f"extra columns fditk ignores (ready in {time.perf_counter() - t0:.1f} s); "
          "read_robot_log(path, joints, extra=False), best of 3, one core", flush=True)
    print(f"{'format':<9}{'narrow MB':>10}{'wide MB':>9}{'narrow s':>10}{'wide s':>9}"
          f"{'added s':>9}{'ratio':>8}{'all read s':>12}{'all/narrow':>11}{'scan s':>8}")

    def run(case):
        out = subprocess.run([sys.executable, __file__, "--child", "wide:" + case,
                              "--folder", str(folder)],
                             capture_output=True, text=True, check=True).stdout
        return json.loads(out.strip().splitlines()[-1])

    for fmt in WIDE:
        nar, wide, full = run(f"{fmt}-narrow"), run(f"{fmt}-wide"), run(f"{fmt}-all")
        assert nar["rows"] == wide["rows"] == full["rows"] == a.wide_rows
        scan = f"{run(f'{fmt}-scan')['s']:>8.3f}" if fmt == "csv" else f"{'':>8}"
        print(f"{fmt:<9}{nar['mb']:>10.1f}{wide['mb']:>9.0f}{nar['s']:>10.3f}{wide['s']:>9.3f}"
              f"{wide['s'] - nar['s']:>9.3f}{wide['s'] / nar['s']:>8.2f}{full['s']:>12.3f}"
              f"{full['s'] / nar['s']:>11.1f}"
              + scan, flush=True)


def _hwm_kb() -> int:
    """Peak resident memory of this process (VmHWM, kB; unlike ru_maxrss, not inherited
    from the parent across exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _child(case: str, folder: Path):
    import numpy as np

    from fditk.io import read_robot_log, write_csv

    import pyarrow as pa
    if case in ("csv-arrow", "csv-threads"):
        os.environ["FDITK_FASTCSV"] = "0"        # pyarrow's reader, not the C parser
    if case != "csv-threads":
        pa.set_cpu_count(1)
        pa.set_io_thread_count(1)
    if case == "write_csv":
        log = read_robot_log(folder / "log.parquet")
        cols = {"t": log.t, **{f"r_{j}": log.tau[:, i] for i, j in enumerate(log.joints)}}
        base = _hwm_kb()
        t0, c0 = time.perf_counter(), time.process_time()
        write_csv(folder / "r.csv", cols)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        n, arr = log.n_samples, log.n_samples * 7 * 8
    else:
        read_robot_log(folder / "small.parquet")        # warm the imports
        base = _hwm_kb()
        t0, c0 = time.perf_counter(), time.process_time()
        if case == "careful":
            from fditk.io.logs import _read_csv_careful

            header, data = _read_csv_careful(folder / "log.csv")
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
            log = read_robot_log(folder / "small.parquet")
            n = data.shape[0]
        else:
            log = read_robot_log(folder / f"log.{case.split('-')[0]}")
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
            n = log.n_samples
        arr = n * 19 * 8
        assert np.isfinite(log.tau).all()
    peak = _hwm_kb()
    print(json.dumps({"case": case, "rows": n, "s": dt, "rows_per_s": n / dt, "cpu_s": cpu,
                      "rows_per_cpu_s": n / cpu,
                      "peak_mb": (peak - base) / 1024, "array_mb": arr / 2**20,
                      "peak_over_array": (peak - base) * 1024 / arr}))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--keep", metavar="DIR", help="generate the logs in DIR once and reuse them")
    ap.add_argument("--wide-rows", type=int, default=20_000)
    ap.add_argument("--wide-cols", type=int, default=5000)
    ap.add_argument("--only", choices=["main", "wide"], help="one table only")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--folder", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        if a.child.startswith("wide:"):
            return _wide_child(a.child[5:], Path(a.folder))
        return _child(a.child, Path(a.folder))
    with tempfile.TemporaryDirectory() as tmp:
        if a.keep:
            tmp = a.keep
        if a.only != "wide":
            _main_table(a, tmp)
        if a.only != "main":
            _wide_table(a, tmp)


def _main_table(a, tmp):
    """The table of every format's reading speed and memory (and write_csv's)."""
    folder = Path(tmp)
    t0 = time.perf_counter()
    stamp = folder / f"rows_{a.rows}"
    if not stamp.exists():
        folder.mkdir(parents=True, exist_ok=True)
        _make(folder, a.rows)
        stamp.touch()
    size = os.path.getsize(folder / "log.csv") / 2**20
    print(f"a {a.rows}-row 6-joint log (19 columns) in 4 formats, ready in "
          f"{time.perf_counter() - t0:.1f} s; CSV {size:.0f} MB", flush=True)
    print(f"{'case':<15}{'rows':>10}{'time s':>9}{'M rows/s':>10}{'CPU s':>8}"
          f"{'M rows/CPU s':>13}{'peak MB':>9}{'array MB':>10}{'peak/array':>11}")
    old = None
    for case in CASES:
        out = subprocess.run([sys.executable, __file__, "--child", case, "--folder", tmp],
                             capture_output=True, text=True, check=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        name = {"write_csv": "write csv", "careful": "csv (old)", "csv-arrow": "csv, pyarrow",
                "csv-threads": "pyarrow, cores", "csv": "read csv (C)"}.get(case,
                                                                     f"read {case}")
        print(f"{name:<15}{r['rows']:>10}{r['s']:>9.2f}{r['rows_per_s'] / 1e6:>10.2f}"
              f"{r['cpu_s']:>8.2f}{r['rows_per_cpu_s'] / 1e6:>13.2f}"
              f"{r['peak_mb']:>9.0f}{r['array_mb']:>10.0f}{r['peak_over_array']:>11.2f}"
              + (f"  x{r['rows_per_cpu_s'] / old:.1f} vs old" if old else ""), flush=True)
        if case == "careful":
            old = r["rows_per_cpu_s"]


if __name__ == "__main__":
    main()
