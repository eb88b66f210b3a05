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

    python benchmarks/bench_io.py [--rows N]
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
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--folder", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.child, Path(a.folder))
    with tempfile.TemporaryDirectory() as tmp:
        if a.keep:
            tmp = a.keep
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
