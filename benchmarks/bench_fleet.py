r"""Fleet throughput and where its time goes: logs per second of ``fleet diagnose`` against
the number of Dask workers (a LocalCluster of worker processes, one thread each), the serial
run (no Dask) as the reference, the per-task overhead apart (process start, the first task
on each worker, scheduler round trip, serialisation), and from them a model of a larger
cluster.  The fleet: simulated 2R-robot logs (the hidden-effect simulator, a viscous
friction the model lacks), Parquet files.

    python benchmarks/bench_fleet.py [--logs 12] [--duration 3] [--workers 1,2]
                                     [--noop 200] [--storage-mbps 100]

What a task carries: the log's path and a small dict of options (``run_fleet`` submits
``diagnose_task(path, spec)``); the worker reads the file itself, so the scheduler moves a
few hundred bytes per log, not the log's arrays.  Each worker builds the robot once
(``fditk.fleet.tasks`` keeps it per process); the bare robot's residual library is compiled
once per machine into the on-disk cache (``$FDITK_CACHE_DIR``, a fresh one per
configuration here, so every configuration pays the same compilations) and loaded from it
by every worker.  The benchmark also counts what each log compiles after the first: the
residual after the fit is that of the robot with the effects at their estimates, whose
values are constants of the generated C, so each log compiles one library of its own (the
line "compiled per log" gives its share of a log's time; the values as run-time inputs of
one library per effect set would make it once per worker).

A larger cluster on paper
-------------------------
With ``c`` the compute of one log on one core (the serial run's seconds per log), ``o`` the
per-task overhead a worker pays beyond it (dispatch, (de)serialisation, the result's trip
back: a no-op task's round trip), ``R_s`` the tasks per second the one scheduler can hand
out, ``B`` the bytes of one log and ``S`` the storage's bandwidth (bytes/s) shared by all
workers, a fleet of ``N`` logs on ``W`` single-threaded workers runs at

.. math::  X(W) = \min\Big(\frac{W}{c + o},\; R_s,\; \frac{S}{B}\Big)\ \text{logs/s},
           \qquad T(N, W) \approx t_0 + \frac{N}{X(W)}

(``t_0``: the cluster's start and each worker's first task, paid once).  It scales linearly
until the smaller of the two shared limits: ``W* = (c + o) min(R_s, S / B)`` workers.  The
benchmark prints ``c``, ``o``, ``R_s`` (measured: no-op tasks on this cluster, a lower
bound of what the scheduler can do; Dask's documentation gives ~1 ms per task, 1000/s),
``B`` and ``W*`` for a storage of ``--storage-mbps``, and the model next to the measured
rates (column "model": ``W / (c + o)``).  Past ``W*`` more workers add nothing: more logs per task (a batch of paths per
task divides the scheduler's share by the batch size) or faster storage move the knee.
On this 2-core machine shared with other work the measured rates are below the model's
``W / (c + o)`` at 2 workers: the cores, not the scheduler, are the limit here (the load
average is printed).
"""
from __future__ import annotations

import argparse
import os
import pickle
import tempfile
import time
import warnings
from pathlib import Path

# one thread for the serial run too, as Dask gives each worker (its pre-spawn environment):
# the comparison is of processes, not of BLAS threads
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")


def _noop(path, spec):
    """A task with the arguments of a fleet task that does nothing: its round trip is the
    per-task overhead."""
    return {"path": path, "error": None}


def _libraries(folder) -> int:
    return len(list(Path(folder).glob("*.so")))


def _model(W, c, o, r_s, s_over_b):
    return min(W / (c + o), r_s, s_over_b)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", type=int, default=12)
    ap.add_argument("--duration", type=float, default=3.0, help="seconds per log")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--noop", type=int, default=200, help="no-op tasks per cluster")
    ap.add_argument("--storage-mbps", type=float, default=100.0,
                    help="storage bandwidth of the model (MB/s; 1 GbE NFS ~ 110)")
    a = ap.parse_args()
    warnings.filterwarnings("ignore", message="Port .* is already in use")
    tmp = tempfile.TemporaryDirectory()
    # a fresh library cache for each configuration (the workers inherit it): each pays the
    # same compilations
    cache = Path(tmp.name) / "cache-serial"
    os.environ["FDITK_CACHE_DIR"] = str(cache)
    import fditk
    from distributed import Client, LocalCluster

    from fditk.fleet import run_fleet
    from fditk.fleet.tasks import diagnose_task
    from fditk.io import RobotLog, read_robot_log
    from fditk.io.arrow import write_robot_log
    from fditk_models.excitation import hidden_effect_log

    robot = fditk.load_robot("planar_2r")
    paths = []
    for i in range(a.logs):
        sim = hidden_effect_log(robot, [fditk.ViscousFriction("joint2", fv=1.0 + 0.1 * i)],
                                duration=a.duration, rng=i)
        log = RobotLog(sim.t, sim.q, sim.dq, sim.tau, robot.joint_names,
                       start_time=1.7e9 + i * 86400.0)
        paths.append(str(write_robot_log(Path(tmp.name) / f"log{i}.parquet", log)))
    log_bytes = sum(os.path.getsize(p) for p in paths) / len(paths)
    print(f"{a.logs} logs of {a.duration:g} s (1 kHz) of the 2R robot, {log_bytes / 1e3:.0f} kB "
          f"each; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}", flush=True)

    # serial: the first log (imports done; robot, libraries compiled) then the rest, with
    # the time spent compiling libraries counted
    import fditk.codegen.build as build

    compiling = [0.0]
    plain = build.cached_build

    def timed(*args, **kw):
        t = time.perf_counter()
        try:
            return plain(*args, **kw)
        finally:
            compiling[0] += time.perf_counter() - t
    build.cached_build = timed
    spec = {"robot": "planar_2r", "model": None, "gain": 50.0}
    t0 = time.perf_counter()
    row = diagnose_task(paths[0], spec)
    first = time.perf_counter() - t0
    n_lib = _libraries(cache)
    compiling[0] = 0.0
    t0 = time.perf_counter()
    res = run_fleet("diagnose", paths[1:], robot="planar_2r", workers=0)
    serial = (time.perf_counter() - t0) * a.logs / (a.logs - 1)
    assert not res.failed, res.failed
    build.cached_build = plain
    per_log_libs = (_libraries(cache) - n_lib) / (a.logs - 1)
    per_log_compile = compiling[0] / (a.logs - 1)
    c = serial / a.logs

    # what a task moves
    args = pickle.dumps((paths[0], spec))
    lg = read_robot_log(paths[0], robot.joint_names)
    arrays = pickle.dumps((lg.t, lg.q, lg.dq, lg.tau))
    out = pickle.dumps(row)
    t0 = time.perf_counter()
    for _ in range(1000):
        pickle.loads(pickle.dumps((paths[0], spec)))
        pickle.loads(pickle.dumps(row))
    ser_us = (time.perf_counter() - t0) * 1e3

    print("time s: the fleet's time after the warm-up (the first log on each worker), scaled "
          f"to {a.logs} logs")
    print(f"{'workers':>8}{'start s':>9}{'warm s':>8}{'time s':>8}{'logs/s':>8}"
          f"{'vs serial':>10}{'per W':>7}{'model':>7}{'noop/s':>8}{'alarms':>7}", flush=True)
    print(f"{'serial':>8}{0:>9.2f}{first:>8.2f}{serial:>8.2f}{a.logs / serial:>8.2f}"
          f"{1:>10.2f}{1:>7.2f}{1 / c:>7.2f}{'':>8}{len(res.alarms):>7}", flush=True)
    rows = []
    n_lib_after = 0
    for w in [int(x) for x in a.workers.split(",")]:
        os.environ["FDITK_CACHE_DIR"] = str(Path(tmp.name) / f"cache-{w}")
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=w, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
        start = time.perf_counter() - t0
        # the scheduler round trip of a task with a fleet task's arguments
        client.gather([client.submit(_noop, paths[0], spec, pure=False) for _ in range(20)])
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, paths[i % a.logs], spec, pure=False)
                       for i in range(a.noop)])
        noop = a.noop / (time.perf_counter() - t0)
        t0 = time.perf_counter()          # first task on every worker: robot, libraries
        run_fleet("diagnose", paths[:w], robot="planar_2r",
                  scheduler=cluster.scheduler_address)
        warm = time.perf_counter() - t0
        t0 = time.perf_counter()          # the other logs (their libraries not yet built)
        res = run_fleet("diagnose", paths[w:], robot="planar_2r",
                        scheduler=cluster.scheduler_address)
        dt = (time.perf_counter() - t0) * a.logs / (a.logs - w)
        client.close()
        cluster.close()
        assert not res.failed, res.failed
        n_lib_after = max(n_lib_after, _libraries(Path(os.environ["FDITK_CACHE_DIR"])))
        rate = a.logs / dt
        rows.append((w, noop))
        o = w / noop                           # a worker's share of a no-op's round trip
        print(f"{w:>8}{start:>9.2f}{warm:>8.2f}{dt:>8.2f}{rate:>8.2f}"
              f"{rate * serial / a.logs:>10.2f}{rate * serial / a.logs / w:>7.2f}"
              f"{w / (c + o):>7.2f}{noop:>8.0f}{len(res.alarms):>7}", flush=True)

    o = rows[0][0] / rows[0][1]                # per task, measured on one worker
    r_s = max(n for _, n in rows)              # a lower bound of the scheduler's rate
    s_over_b = a.storage_mbps * 1e6 / log_bytes
    print(f"\nper task: compute c = {c:.3f} s per log (serial, warm); overhead o = "
          f"{o * 1e3:.1f} ms (no-op round trip on 1 worker: scheduler, dispatch, "
          f"serialisation, result back) = {o / c:.1%} of c")
    print(f"serialisation: arguments {len(args)} B (path + options), result row {len(out)} B, "
          f"both pickled and back {ser_us:.0f} us; the log's arrays would be "
          f"{len(arrays) / 1e3:.0f} kB per task")
    print(f"start-up, paid once: cluster of worker processes 'start s', each worker's first "
          f"task 'warm s' (robot built, compiled libraries loaded); libraries compiled: "
          f"{n_lib} by the first log (the bare robot's residual and the improved one's)")
    print(f"compiled per log after the first: {per_log_libs:.1f} libraries, "
          f"{per_log_compile:.2f} s = {per_log_compile / (serial / a.logs):.0%} of a log's "
          f"time: the residual after the fit is that of the robot with the effects at their "
          f"estimates, whose values are constants of the generated C, so every log's library "
          f"is new (the bare robot's is compiled once per machine: the on-disk cache is "
          f"shared by its workers; {n_lib_after} libraries by a cluster's run)")
    knee_s, knee_b = (c + o) * r_s, (c + o) * s_over_b
    print(f"\nmodel: X(W) = min(W / (c + o), R_s, S / B) with c + o = {c + o:.3f} s, R_s >= "
          f"{r_s:.0f} tasks/s (measured no-op rate; Dask documents ~1000/s), S / B = "
          f"{s_over_b:.0f} logs/s ({a.storage_mbps:g} MB/s, {log_bytes / 1e3:.0f} kB per log)")
    print(f"{'W':>8}{'logs/s':>10}  limit")
    for W in (1, 2, 8, 32, 128, 512, 2048, 8192):
        x = _model(W, c, o, r_s, s_over_b)
        lim = "compute" if x == W / (c + o) else ("scheduler" if x == r_s else "storage")
        print(f"{W:>8}{x:>10.1f}  {lim}")
    print(f"stops scaling at W* = (c + o) min(R_s, S / B) = {min(knee_s, knee_b):.0f} workers "
          f"({'scheduler' if knee_s <= knee_b else 'storage'}: scheduler at {knee_s:.0f}, "
          f"storage at {knee_b:.0f})")
    tmp.cleanup()


if __name__ == "__main__":
    main()
