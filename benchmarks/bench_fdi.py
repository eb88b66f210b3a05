"""Detection and isolation over many simulated faults (prints a table per robot and fault type).

For each robot, thresholds come from a separate 10 s fault-free log, by the rules of
:func:`fditk.detect_log` (start-up left out, floor at the actuators' torque resolution);
then ``--cases`` random logs each hold one fault of each type (random joint, start,
size), plus collisions on random links.  Twice: with measurement noise (the thresholds
come from the noise) and without (noise-free simulation: the thresholds' floor sets them,
and the residual's own discretisation error must not raise alarms).  Reported: detection
rate, mean/max delay, isolation rate, false alarms and false alarms per hour of nominal
data.

``python benchmarks/bench_fdi.py [--cases 5]``
"""
import argparse
import time

import numpy as np

import fditk
from fditk.fdi import FaultDetector, calibrate_thresholds, score_detections
from fditk.model.contact import body_frame_of_joint
from fditk_models.faults import fault_log


NOISE = {"measured": {}, "none": {"noise_q": 0.0, "noise_dq": 0.0}}


def main(cases=5):
    t0 = time.perf_counter()
    for noise in NOISE:
        print(f"\nmeasurement noise: {noise}")
        table(cases, NOISE[noise])
    print(f"total time {time.perf_counter() - t0:.1f} s")


def table(cases, noise):
    print(f"{'robot':10s} {'fault':13s} {'n':>3s} {'detected':>9s} {'mean delay':>11s} "
          f"{'max delay':>10s} {'isolated':>9s} {'false al.':>10s} {'FA/hour':>8s}")
    for name in ("planar_2r", "ur5", "panda"):
        robot = fditk.load_robot(name)
        j = robot.joint_names
        gen = fditk.MomentumResidual(robot, 50.0, method="trapezoid")
        nom, _ = fault_log(robot, [], duration=10.0, rng=1000, **noise)
        thr = calibrate_thresholds(nom.t, gen.run(nom.t, nom.q, nom.dq, nom.tau), j,
                                   tau=nom.tau, gain=gen.K)
        det = FaultDetector(robot, thr)
        g = int(np.argmax(np.mean(np.abs(nom.tau), axis=0)))
        rows = {}
        fa, hours = 0, 0.0
        for c in range(cases):
            rng = np.random.default_rng(c)
            faults = []
            t = 0.5
            for typ in ("total", "partial", "bias", "saturation", "intermittent", "collision"):
                start = t + rng.uniform(0.2, 0.5)
                f = {"type": typ, "start": start, "end": start + 0.4}
                if typ == "collision":
                    links = [body_frame_of_joint(robot, jj) for jj in j[1:4]]
                    f["link"] = links[rng.integers(len(links))]
                    f["value"] = rng.normal(size=3) * 15
                else:
                    f["joint"] = j[g] if typ in ("total", "partial", "saturation",
                                                 "intermittent") else j[rng.integers(robot.nv)]
                    f["value"] = {"partial": 0.5, "bias": rng.choice([-1, 1]) * 2.0,
                                  "saturation": 0.5 * np.min(np.abs(nom.tau[:, g]))}.get(typ)
                faults.append(f)
                t = start + 0.9
            sim, sched = fault_log(robot, faults, duration=t + 0.5, rng=2000 + c, **noise)
            r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
            s = score_detections(det.detect(sim.t, r, sim.q), sched, sim.t[0], sim.t[-1])
            fa += s["false_alarms"]
            hours += s["nominal_hours"]
            for rec in s["faults"]:
                rows.setdefault(rec["fault"]["type"], []).append(rec)
        for typ, recs in rows.items():
            d = [r["delay"] for r in recs if r["detected"]]
            print(f"{name:10s} {typ:13s} {len(recs):3d} {sum(r['detected'] for r in recs):9d} "
                  f"{1e3 * np.mean(d) if d else float('nan'):9.1f}ms "
                  f"{1e3 * np.max(d) if d else float('nan'):8.1f}ms "
                  f"{sum(r['isolated'] for r in recs):9d} {'':>10s} {'':>8s}")
        print(f"{name:10s} {'(nominal)':13s} {'':>3s} {'':>9s} {'':>11s} {'':>10s} {'':>9s} "
              f"{fa:10d} {fa / hours if hours else float('nan'):8.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=5)
    main(ap.parse_args().cases)
