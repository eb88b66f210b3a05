"""Detection and isolation over many simulated faults (prints a table per robot and fault type).

For each robot, thresholds come from a separate 10 s fault-free log, by the rules of
:func:`fditk.detect_log` (start-up left out, floor at the actuators' torque resolution);
then ``--cases`` random logs each hold one fault of each type (random joint, start,
size), plus a collision on a random link (of the links moved by joints 2-4) with a 40 N
force of random direction at the link's default contact point.  Twice: with measurement
noise (the thresholds come from the noise) and without (noise-free simulation: the
thresholds' floor sets them, and the residual's own discretisation error must not raise
alarms).  Reported: detection rate, mean/max delay, isolation rate (the event's ``kind``
and joint or link exactly right), false alarms and false alarms per hour of nominal data;
then one line per collision and saturation case with what there was to detect: the
largest ``|J_c^T F|`` the force made on a joint and its ratio to that joint's threshold
(a saturation: the largest torque the clipping removed), and the event's ``named`` text
("A or B" when the residual cannot tell them apart).

Until issue 15 (round 4) the collision force was ``15 N x N(0, I)`` per axis: on the Panda
four of the five cases drew ``panda_link2``, whose centre of mass (the contact point) lies
3 cm from the axes of joints 1 and 2, and their forces of 8-26 N made 0.06-0.45 N m, below
the 0.36 / 0.44 N m thresholds: the printed "1/5 detected" measured the benchmark's
choice of collisions (no detector can see them), not the detector.  The faults do not
overlap (0.7-1.0 s apart, beyond the 0.1 s grouping window and the 0.5 s grace).
Likewise the saturation limit was half the smallest |tau| of the *fault-free calibration
log*: on the Panda's case 4 the monitored run commanded less than that throughout the
fault's window, the "fault" clipped nothing, and the printed 4/5 was that case.  The limit
is now half the smallest |tau| the monitored run itself commands in the window.

``python benchmarks/bench_fdi.py [--cases 5]``
"""
import argparse
import time

import numpy as np

import fditk
from fditk.fdi import FaultDetector, calibrate_thresholds, score_detections
from fditk.model.contact import body_frame_of_joint, contact_jacobian
from fditk_models.faults import fault_log


NOISE = {"measured": {}, "none": {"noise_q": 0.0, "noise_dq": 0.0}}
FORCE = 40.0            # N, every collision's force


def what_to_detect(robot, sim, f, thr):
    """``(torque, ratio, joint)``: the largest torque [N m] the fault put into (collision:
    ``|J_c^T F|``) or took out of (saturation: ``|tau| - limit``) a joint during its
    window, its ratio to the joint's threshold, and that joint; None for other faults."""
    on = (sim.t >= f["start"]) & (sim.t < f["end"])
    if f["type"] == "collision":
        Jc = contact_jacobian(robot, f["link"])
        tq = np.abs([np.array(Jc(q)).T @ np.asarray(f["value"], float) for q in sim.q[on]])
    elif f["type"] == "saturation":
        i = robot.joint_index(f["joint"])
        tq = np.zeros((int(on.sum()), robot.nv))
        tq[:, i] = np.maximum(np.abs(sim.tau[on, i]) - f["value"], 0.0)
    else:
        return None
    ratio = tq.max(axis=0) / thr
    k = int(np.argmax(ratio))
    return float(tq[:, k].max()), float(ratio[k]), robot.joint_names[k]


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
        cases_out = []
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
                    d = rng.normal(size=3)
                    f["value"] = FORCE * d / np.linalg.norm(d)
                else:
                    f["joint"] = j[g] if typ in ("total", "partial", "saturation",
                                                 "intermittent") else j[rng.integers(robot.nv)]
                    f["value"] = {"partial": 0.5, "bias": rng.choice([-1, 1]) * 2.0,
                                  "saturation": None}.get(typ)
                faults.append(f)
                t = start + 0.9
            # the saturation limit: half the smallest |tau| the same run commands in the
            # fault's window without faults (same seed, same trajectory), so that it clips
            free, _ = fault_log(robot, [], duration=t + 0.5, rng=2000 + c, **noise)
            for f in faults:
                if f["type"] == "saturation":
                    on = (free.t >= f["start"]) & (free.t < f["end"])
                    f["value"] = 0.5 * float(np.min(np.abs(free.tau[on, g])))
            sim, sched = fault_log(robot, faults, duration=t + 0.5, rng=2000 + c, **noise)
            r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
            s = score_detections(det.detect(sim.t, r, sim.q), sched, sim.t[0], sim.t[-1])
            fa += s["false_alarms"]
            hours += s["nominal_hours"]
            for rec in s["faults"]:
                rows.setdefault(rec["fault"]["type"], []).append(rec)
                w = what_to_detect(robot, sim, rec["fault"], thr.array(j))
                if w is not None:
                    cases_out.append((c, rec, w))
        for typ, recs in rows.items():
            d = [r["delay"] for r in recs if r["detected"]]
            d1 = f"{1e3 * np.mean(d):9.1f}ms" if d else f"{'-':>11s}"
            d2 = f"{1e3 * np.max(d):8.1f}ms" if d else f"{'-':>10s}"
            print(f"{name:10s} {typ:13s} {len(recs):3d} {sum(r['detected'] for r in recs):9d} "
                  f"{d1} {d2} "
                  f"{sum(r['isolated'] for r in recs):9d} {'':>10s} {'':>8s}")
        print(f"{name:10s} {'(nominal)':13s} {'':>3s} {'':>9s} {'':>11s} {'':>10s} {'':>9s} "
              f"{fa:10d} {fa / hours if hours else float('nan'):8.2f}")
        for c, rec, (tq, ratio, jn) in cases_out:
            f = rec["fault"]
            where = f.get("link") or f["joint"]
            named = "-" if rec["event"] is None else rec["event"]["named"]
            print(f"{'':10s}   case {c} {f['type']:10s} {where:16s} {tq:7.2f} N m on "
                  f"{jn:14s} {ratio:6.1f} x thr  {'detected' if rec['detected'] else 'missed':8s}"
                  f"  {named}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=5)
    main(ap.parse_args().cases)
