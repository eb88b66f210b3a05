"""Fleet throughput: logs per second of ``fleet diagnose`` against the number of Dask workers
(a LocalCluster of worker processes, one thread each, warmed up first: its start-up is
printed apart), with the serial run (no Dask) as the reference, all measured in one run.  The fleet: simulated 2R-robot logs (the hidden-effect
simulator, a viscous friction the model lacks), Parquet files.

    python benchmarks/bench_fleet.py [--logs 8] [--duration 3] [--workers 1,2,4]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

# one thread for the serial run too, as Dask gives each worker (its pre-spawn environment):
# the comparison is of processes, not of BLAS threads
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=3.0, help="seconds per log")
    ap.add_argument("--workers", default="1,2,4")
    a = ap.parse_args()
    import fditk
    from fditk.fleet import run_fleet
    from fditk.io import RobotLog
    from fditk.io.arrow import write_robot_log
    from fditk_models.excitation import hidden_effect_log

    robot = fditk.load_robot("planar_2r")
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i in range(a.logs):
            sim = hidden_effect_log(robot, [fditk.ViscousFriction("joint2", fv=1.0 + 0.1 * i)],
                                    duration=a.duration, rng=i)
            log = RobotLog(sim.t, sim.q, sim.dq, sim.tau, robot.joint_names,
                           start_time=1.7e9 + i * 86400.0)
            paths.append(write_robot_log(Path(tmp) / f"log{i}.parquet", log))
        print(f"{a.logs} logs of {a.duration:g} s (1 kHz) of the 2R robot; {os.cpu_count()} "
              "CPUs on this machine", flush=True)
        print(f"{'workers':>8}{'start s':>9}{'time s':>9}{'logs/s':>9}{'vs serial':>11}"
              f"{'alarms':>8}", flush=True)
        from distributed import LocalCluster

        base = None
        for w in [0] + [int(x) for x in a.workers.split(",")]:
            # start-up (cluster, imports and the robot built on every worker) apart from the
            # throughput: a warm-up fleet of one log per worker first
            t0 = time.perf_counter()
            cluster = None
            if w == 0:
                run = dict(workers=0)
            else:
                cluster = LocalCluster(n_workers=w, threads_per_worker=1,
                                       dashboard_address=None)
                run = dict(scheduler=cluster.scheduler_address)
            run_fleet("diagnose", paths[:max(w, 1)], robot="planar_2r", **run)
            start = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = run_fleet("diagnose", paths, robot="planar_2r", **run)
            dt = time.perf_counter() - t0
            if cluster is not None:
                cluster.close()
            assert not res.failed, res.failed
            rate = a.logs / dt
            base = base or rate
            print(f"{'serial' if w == 0 else w:>8}{start:>9.2f}{dt:>9.2f}{rate:>9.2f}"
                  f"{rate / base:>11.2f}{len(res.alarms):>8}", flush=True)

if __name__ == "__main__":
    main()
