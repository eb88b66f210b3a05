"""Detection on the real DFKI pendubot runs 01-05 (answer key: the ``pert_*`` columns), each
design choice of :func:`fditk.detect_log` off and on.

Each run is monitored with thresholds calibrated on the *other four* runs (other
trajectories), their perturbation windows left out (``nominal_windows``).  Model: the
identified parameters of the data README (``benchmarks/_pendubot.py``).  Printed per design:
pulses detected (of those > 0.05 N m), right joint, mean and max delay from the pulse's
start, false alarms per minute of pulse-free time.

``python benchmarks/bench_detect_real.py [--runs 1 2 3 4 5]``
"""
import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _pendubot as P  # noqa: E402

from fditk.fdi import detect_log, score_detections  # noqa: E402

GRACE = 0.3
#: name -> detect_log options (each row adds one design choice to the one above).
DESIGNS = {
    "plain K=50": dict(gain=50.0),
    "K=5 (design)": dict(gain=5.0),
    "+ spike filter": dict(gain=5.0, spike_window=5),
    "+ 2nd-order K2=10": dict(gain=5.0, spike_window=5, filter_gain=10.0),
    "+ adaptive": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True),
    "+ two-level": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                        reset_ratio=0.5),
    "+ CUSUM": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                    reset_ratio=0.5, cusum=True),
}


def windows(log, pert, joints):
    return [(f["start"] - 0.05, f["end"] + GRACE) for f in P.schedule_of(log.t, pert, joints)]


def evaluate(robot, runs, opts, margin=1.2, t_set=0.02, t_reset=0.05):
    data = {k: P.load_run(robot, k) for k in runs}
    recs, fa, minutes, iso = [], 0, 0.0, 0
    for k in runs:
        log, pert = data[k]
        others = [o for o in runs if o != k]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = detect_log(robot, log, nominal=[data[o][0] for o in others],
                             nominal_windows=[windows(*data[o], robot.joint_names)
                                              for o in others],
                             margin=margin, t_set=t_set, t_reset=t_reset, **opts)
        sched = P.schedule_of(log.t, pert, robot.joint_names)
        s = score_detections(res.events, sched, log.t[0], log.t[-1], grace=GRACE)
        recs += s["faults"]
        fa += s["false_alarms"]
        minutes += s["nominal_hours"] * 60
        iso += s["isolation_correct"]
    d = [r["delay"] for r in recs if r["detected"]]
    return {"pulses": len(recs), "detected": sum(r["detected"] for r in recs),
            "isolated": iso, "mean_delay": float(np.mean(d)) if d else float("nan"),
            "max_delay": float(np.max(d)) if d else float("nan"),
            "false_alarms": fa, "fa_per_min": fa / minutes if minutes else float("nan")}


def main(runs=P.RUNS):
    t0 = time.perf_counter()
    robot = P.identified_robot()
    print(f"real pendubot runs {list(runs)}, leave-one-out nominal, identified model")
    print(f"{'design':22s} {'pulses':>6s} {'detected':>9s} {'right joint':>11s} "
          f"{'mean delay':>10s} {'max delay':>9s} {'false al.':>9s} {'FA/min':>7s}")
    out = {}
    for name, opts in DESIGNS.items():
        r = evaluate(robot, runs, opts)
        out[name] = r
        print(f"{name:22s} {r['pulses']:6d} {r['detected']:4d} ({100 * r['detected'] / r['pulses']:3.0f}%)"
              f" {r['isolated']:11d} {1e3 * r['mean_delay']:8.0f}ms {1e3 * r['max_delay']:7.0f}ms"
              f" {r['false_alarms']:9d} {r['fa_per_min']:7.2f}")
    print(f"goal: >= 80 % of the pulses, delay <= 100 ms, <= 1 false alarm/min; "
          f"total time {time.perf_counter() - t0:.1f} s")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, nargs="+", default=list(P.RUNS))
    main(tuple(ap.parse_args().runs))
