"""Detection on the real DFKI pendubot runs 01-05 and a simulated 6-joint arm (answer key: the ``pert_*`` columns), each
design choice of :func:`fditk.detect_log` off and on.

Each run is monitored with thresholds calibrated on the *other four* runs (other
trajectories), their perturbation windows left out (``nominal_windows``).  Model: the
identified parameters of the data README (``benchmarks/_pendubot.py``).  Printed per design:
pulses detected (of those > 0.05 N m), right joint, mean and max delay from the pulse's
start, false alarms per minute of pulse-free time.

The ``GLR`` rows (:mod:`fditk.fdi.glr`): the residual whitened by an AR(4) model of the
other runs' nominal error, the GLR of a 0.3 s sin^2 pulse through the observer over windows
of 50/100/200 ms, threshold the other runs' peak statistic; optionally after the model's
error learned on the other runs (linear physical terms, or the state table
:class:`~fditk.fdi.compensation.StateErrorTable`).

``python benchmarks/bench_detect_real.py [--runs 1 2 3 4 5] [--arm] [--loop] [--only ROW ...]``
(``--loop``: the URDF identified on the other runs by ``fditk diagnose --links
--save-model``, then the defaults on it: the loop the plain command prints.)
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
    "K=5": dict(gain=5.0),
    "+ spike filter": dict(gain=5.0, spike_window=5),
    "+ 2nd-order K2=10": dict(gain=5.0, spike_window=5, filter_gain=10.0),
    "+ adaptive": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True),
    "+ two-level": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                        reset_ratio=0.5),
    "+ CUSUM": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                    reset_ratio=0.5, cusum=True),
    # the model's error learned on the other runs and taken off (fditk.fdi.compensation)
    "+ model error learned": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                                  reset_ratio=0.5, cusum=True, compensate=True),
    # the model's parameters re-identified on the other runs instead (terms="regressor")
    "+ regressor error model": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                                    reset_ratio=0.5, cusum=True, compensate="regressor"),
    # the same at a faster observer (more velocity noise, less delay)
    "K=20,K2=40 + model err": dict(gain=20.0, spike_window=5, filter_gain=40.0, adaptive=True,
                                   reset_ratio=0.5, cusum=True, compensate=True),
    "K=20,K2=40 + regressor": dict(gain=20.0, spike_window=5, filter_gain=40.0, adaptive=True,
                                   reset_ratio=0.5, cusum=True, compensate="regressor"),
    # the model's error a table over the state (StateErrorTable) instead
    "+ state table instead": dict(gain=5.0, spike_window=5, filter_gain=10.0, adaptive=True,
                                  reset_ratio=0.5, cusum=True, compensate="table"),
    # K, K2 chosen per run by design_observer on the other runs (0.25 s pulse, adaptive)
    "designed K, K2 + all": dict(design=True, spike_window=5, adaptive=True,
                                 reset_ratio=0.5, cusum=True),
    "designed + state table": dict(design=True, spike_window=5, adaptive=True,
                                   reset_ratio=0.5, cusum=True, compensate="table"),
    "designed + regressor": dict(design=True, spike_window=5, adaptive=True,
                                 reset_ratio=0.5, cusum=True, compensate="regressor"),
    # everything chosen on the other runs by leave-one-run-out (fditk.fdi.auto): what the
    # plain `fditk detect RUN --nominal OTHERS` does
    "auto (defaults)": dict(auto=True),
}


def windows(log, pert, joints):
    return [(f["start"] - 0.05, f["end"] + GRACE) for f in P.schedule_of(log.t, pert, joints)]


def _tally(scores):
    """Pulses, detections, right joint, delays and false alarms per minute over the runs'
    :func:`~fditk.fdi.score_detections` results."""
    recs = [r for s in scores for r in s["faults"]]
    fa = sum(s["false_alarms"] for s in scores)
    minutes = sum(s["nominal_hours"] for s in scores) * 60
    d = [r["delay"] for r in recs if r["detected"]]
    by_end = sum(r["detected"] and r["fault"]["start"] + r["delay"] <= r["fault"]["end"] + 1e-9
                 for r in recs)
    return {"pulses": len(recs), "detected": sum(r["detected"] for r in recs), "by_end": by_end,
            "isolated": sum(s["isolation_correct"] for s in scores),
            "mean_delay": float(np.mean(d)) if d else float("nan"),
            "max_delay": float(np.max(d)) if d else float("nan"),
            "false_alarms": fa, "fa_per_min": fa / minutes if minutes else float("nan")}


def evaluate(robot, runs, opts, margin=1.2, t_set=0.02, t_reset=0.05):
    data = {k: P.load_run(robot, k) for k in runs}
    scores, designs = [], []
    for k in runs:
        log, pert = data[k]
        others = [o for o in runs if o != k]
        wins = [windows(*data[o], robot.joint_names) for o in others]
        if opts.get("design"):
            from fditk.fdi import design_observer

            d = design_observer(robot, [data[o][0] for o in others], windows=wins,
                                duration=0.25, t_set=t_set, margin=margin,
                                gains=(2.0, 5.0, 10.0, 20.0), filter_gains=(5.0, 10.0, 20.0),
                                adaptive=True)
            opts = {**{x: v for x, v in opts.items() if x != "design"}, "gain": d.gain,
                    "filter_gain": d.filter_gain}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if opts.get("auto"):
                res = detect_log(robot, log, nominal=[data[o][0] for o in others],
                                 nominal_windows=wins, t_set=t_set, t_reset=t_reset,
                                 design="auto")
                designs.append(res.auto_design)
            else:
                res = detect_log(robot, log, nominal=[data[o][0] for o in others],
                                 nominal_windows=wins,
                                 margin=margin, t_set=t_set, t_reset=t_reset, **opts)
        sched = P.schedule_of(log.t, pert, robot.joint_names)
        s = score_detections(res.events, sched, log.t[0], log.t[-1], grace=GRACE)
        scores.append(s)
    out = _tally(scores)
    out["designs"] = [f"{d.label()} (caught {sum(r['detected'] for r in s['faults'])}/"
                      f"{len(s['faults'])}, {s['false_alarms']} false alarm(s))"
                      for d, s in zip(designs, scores)]
    return out


def evaluate_loop(runs, extra=("--links",)):
    """The loop the plain command prints when the model's error sets the thresholds, on the
    published URDF: per held-out run, ``fditk diagnose`` of the other runs (fault-free:
    their perturbation added to ``tau``) ``--save-model M``, then the plain automatic design
    on ``M`` (``fditk detect RUN --model M --nominal OTHERS``), scored as the rows are."""
    import dataclasses
    import subprocess
    import tempfile

    import fditk
    from fditk.io import write_robot_log
    from fditk.model.modelfile import load_model

    folder = P.data_folder()
    scores, designs = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # the URDF's undeclared world link, repaired
        urdf = fditk.load_robot(str(folder / "pendubot.urdf"))
    with tempfile.TemporaryDirectory(prefix="fditk-loop-") as tmp:
        nominal = {}
        for k in runs:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # the swing-ups past the URDF's limits
                log, pert = P.load_run(urdf, k)
            nominal[k] = write_robot_log(Path(tmp) / f"nominal_{k}.csv",
                                         dataclasses.replace(log, tau=log.tau + pert, extra={}))
        for k in runs:
            others = [o for o in runs if o != k]
            model = Path(tmp) / f"model_{k}.toml"
            out = subprocess.run([sys.executable, "-m", "fditk.cli", "diagnose",
                                  *[str(nominal[o]) for o in others], "--robot",
                                  str(folder / "pendubot.urdf"), *extra, "--save-model",
                                  str(model), "--json", str(Path(tmp) / f"d{k}.json")],
                                 capture_output=True, text=True)
            if out.returncode:
                raise RuntimeError(f"fditk diagnose failed:\n{out.stderr[-2000:]}")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                robot = load_model(model)
                data = {o: P.load_run(robot, o) for o in runs}
                log, pert = data[k]
                res = detect_log(robot, log, nominal=[data[o][0] for o in others],
                                 nominal_windows=[windows(*data[o], robot.joint_names)
                                                  for o in others],
                                 t_set=0.02, t_reset=0.05, design="auto")
            sched = P.schedule_of(log.t, pert, robot.joint_names)
            scores.append(score_detections(res.events, sched, log.t[0], log.t[-1],
                                           grace=GRACE))
            d = res.auto_design
            a50 = ", ".join(f"{j} {v:.2g}" for j, v in d.min_detectable.items())
            designs.append(f"{d.label()} (A50 {a50} N m)")
    out = _tally(scores)
    out["designs"] = [f"{d} (caught {sum(r['detected'] for r in s['faults'])}/"
                      f"{len(s['faults'])}, {s['false_alarms']} false alarm(s))"
                      for d, s in zip(designs, scores)]
    return out


#: whitened GLR rows (fditk.fdi.glr): name -> (K, K2, compensate)
#: compensate: False, True (ModelErrorCompensator, linear) or "knn" (StateErrorTable)
GLR_DESIGNS = {
    "GLR K=5,K2=10": (5.0, 10.0, False),
    "GLR + model error": (5.0, 10.0, True),
    "GLR + state table": (5.0, 10.0, "knn"),
    "GLR K=20 + state tab.": (20.0, None, "knn"),
    # the innovation's variance a table over the state too (heteroscedastic GLR)
    "GLR + var. + table": (5.0, 10.0, "knn+var"),
    "GLR K=20 + var. + tab.": (20.0, None, "knn+var"),
}


def evaluate_glr(robot, runs, K, K2, compensate, duration=0.3, lengths=(0.05, 0.1, 0.2),
                 order=4, margin=1.2):
    """Leave-one-out like :func:`evaluate`: AR(4) whitening, the 0.3 s bell's GLR and its
    threshold (peak of the other runs' statistic) fitted on the other runs; with
    ``compensate`` the model's error learned on the other runs first (their own residuals
    cross-fitted, each predicted from the other three).  ``g`` is a squared amplitude: the
    amplitude margin of the threshold rows (1.2) is ``margin**2`` on it."""
    from fditk.fdi.compensation import ModelErrorCompensator, cross_fitted
    from fditk.fdi.compensation import StateErrorTable
    from fditk.fdi.glr import PulseGLR
    from fditk.residuals.filtered import FilteredMomentumResidual
    from fditk.residuals.momentum import MomentumResidual

    gen = FilteredMomentumResidual(robot, K, K2) if K2 else MomentumResidual(robot, K)
    comp = ModelErrorCompensator(robot, np.full(2, K), None if K2 is None else np.full(2, K2))
    raw = {}
    for k in runs:
        log, pert = P.load_run(robot, k)
        sched = P.schedule_of(log.t, pert, robot.joint_names)
        keep = log.t > log.t[0] + 5.0 / K
        for a, b in windows(log, pert, robot.joint_names):
            keep &= ~((log.t >= a) & (log.t <= b))
        if str(compensate).startswith("knn"):
            Phi = StateErrorTable.features_of(log.t, log.q, log.dq, log.tau, K, K2)
        else:
            Phi = comp.regressors(log.t, log.q, log.dq, log.tau) if compensate else None
        raw[k] = (log, sched, Phi, gen.run(log.t, log.q, log.dq, log.tau), keep)
    scores = []
    for k in runs:
        others = [o for o in runs if o != k]
        r_nom = [raw[o][3] for o in others]
        r = raw[k][3]
        if str(compensate).startswith("knn"):
            cparts = [(raw[o][2], raw[o][3], raw[o][4]) for o in others]
            r_nom = [cparts[u][1] - StateErrorTable().fit(
                [p for v, p in enumerate(cparts) if v != u]).predict(cparts[u][0])
                for u in range(len(cparts))]
            r = r - StateErrorTable().fit(cparts).predict(raw[k][2])
        elif compensate:
            cparts = [(raw[o][2], raw[o][3], raw[o][4]) for o in others]
            r_nom = cross_fitted(comp, cparts)
            c = ModelErrorCompensator(robot, comp.gain, comp.filter_gain).fit(cparts)
            r = r - c.predict(raw[k][2])
        var = str(compensate).endswith("+var")
        det = PulseGLR(duration, K, K2, lengths=lengths, order=order,
                       variance_neighbors=50 if var else None, margin=margin ** 2).fit(
            [(raw[o][0].t, x, raw[o][4], raw[o][2]) for o, x in zip(others, r_nom)])
        log, sched = raw[k][0], raw[k][1]
        ev = det.detect(log.t, r, robot.joint_names, ignore_until=log.t[0] + 5.0 / K,
                        features=raw[k][2] if var else None)
        s = score_detections(ev, sched, log.t[0], log.t[-1], grace=GRACE)
        scores.append(s)
    return _tally(scores)


def _row(name, r):
    d1 = "-" if np.isnan(r["mean_delay"]) else f"{1e3 * r['mean_delay']:.0f}ms"
    d2 = "-" if np.isnan(r["max_delay"]) else f"{1e3 * r['max_delay']:.0f}ms"
    print(f"{name:22s} {r['pulses']:6d} {r['detected']:4d} ({100 * r['detected'] / r['pulses']:3.0f}%)"
          f" {r['by_end']:6d} {r['isolated']:11d} {d1:>10s} {d2:>9s} {r['false_alarms']:9d} "
          f"{r['fa_per_min']:7.2f}")


def main(runs=P.RUNS, only=None, loop=False):
    t0 = time.perf_counter()
    robot = P.identified_robot()
    print(f"real pendubot runs {list(runs)}, leave-one-out nominal, identified model")
    print(f"{'design':22s} {'pulses':>6s} {'detected':>9s} {'by end':>6s} {'right joint':>11s} "
          f"{'mean delay':>10s} {'max delay':>9s} {'false al.':>9s} {'FA/min':>7s}")
    out = {}
    for name, opts in DESIGNS.items():
        if only and name not in only:
            continue
        t1 = time.perf_counter()
        r = evaluate(robot, runs, opts)
        out[name] = r
        _row(name, r)
        if r.get("designs"):
            print(f"  chosen per held-out run ({time.perf_counter() - t1:.0f} s in all): "
                  + "; ".join(f"run {k}: {d}" for k, d in zip(runs, r["designs"])))
    for name, (K, K2, comp) in GLR_DESIGNS.items():
        if only and "glr: " + name not in only:
            continue
        r = evaluate_glr(robot, runs, K, K2, comp)
        out["glr: " + name] = r
        _row(name, r)
    if loop:
        t1 = time.perf_counter()
        r = evaluate_loop(runs)
        out["loop"] = r
        _row("URDF, diagnose loop", r)
        print(f"  the URDF's model identified on the other runs (--links), then the defaults "
              f"({time.perf_counter() - t1:.0f} s in all): "
              + "; ".join(f"run {k}: {d}" for k, d in zip(runs, r["designs"])))
    print(f"goal: >= 80 % of the pulses, delay <= 100 ms, <= 1 false alarm/min; "
          f"total time {time.perf_counter() - t0:.1f} s")
    return out


def imperfect_arm(name="ur5", error=0.15, friction=0.5):
    """``(model, plant)``: the plant's links are ``1 + error`` heavier than the model's (mass,
    first moment and inertia: a CAD model off by ``error``) and it has viscous friction
    ``friction`` N m s/rad on every joint that the model lacks."""
    import fditk
    from fditk.model.effects import ViscousFriction
    from fditk.model.effects_inertial import LinkInertia

    model = fditk.load_robot(name)
    effects = []
    for j in model.joint_names:
        body = model.model.inertias[model.model.getJointId(j)]
        m, c = float(body.mass), np.array(body.lever)
        Io = np.array(body.inertia) + m * (c @ c * np.eye(3) - np.outer(c, c))
        effects.append(LinkInertia(j, mass=error * m, first_moment=list(error * m * c),
                                   inertia=[error * Io[0, 0], error * Io[0, 1],
                                            error * Io[0, 2], error * Io[1, 1],
                                            error * Io[1, 2], error * Io[2, 2]]))
        effects.append(ViscousFriction(j, fv=friction))
    return model, model.with_effects(*effects)


ARM_DESIGNS = {
    "plain K=50": dict(gain=50.0),
    "full design": dict(gain=20.0, spike_window=5, filter_gain=40.0, adaptive=True,
                        reset_ratio=0.5, cusum=True),
}
#: rows re-classified with the model's stated accuracy (FaultDetector relative_error: the
#: CAD inertias are known to within 15 %): name -> (design it reuses, relative error)
ARM_RECLASSIFIED = {"full + 15 % model": ("full design", 0.15)}


def applied_torque(model, log, fault, thr_t):
    """Per joint, the largest ``|J_c(q)^T F|`` [N m] the collision ``fault`` made during its
    window (``J_c`` of the link's default contact point, where the plant applies it): what
    there was to detect; and the largest ratio of it to the threshold of the moment
    (``thr_t``, ``(n, nv)`` N m)."""
    from fditk.model.contact import contact_jacobian

    Jc = contact_jacobian(model, fault["link"])
    on = (log.t >= fault["start"]) & (log.t < fault["end"])
    F = np.asarray(fault["value"], float)
    tq = np.abs([np.array(Jc(q)).T @ F for q in log.q[on]])
    return tq.max(axis=0), (tq / thr_t[on]).max(axis=0)


def arm_table(force=40.0, seed=0):
    """Collisions on each link of a simulated UR5 (measurement noise of ``fault_log``), the
    model's inertias 15 % off and its friction missing.

    ``right``: the event's kind and link are the collision's; ``among``: the collision's
    link is one the event names ("A or B or C").  Beside each case: ``torque``, the largest ``|J_c^T F|`` the force made on any joint
    (and which), and ``/thr`` the largest ratio of that joint's torque to its threshold of
    the moment: a collision whose torque stays below the thresholds is missed by physics, not by
    the detector.  ``named``: the event's ``named`` text, "A or B" when the residual cannot
    tell them apart (a force on ``shoulder_link`` makes torque on ``shoulder_pan_joint``
    only, exactly as its actuator would: always ambiguous).  The ``+ 15 % model`` row
    classifies the same residuals with :class:`~fditk.fdi.FaultDetector`'s
    ``relative_error=0.15`` (the user knows the CAD inertias to within 15 %: a collision
    that changes the motion moves the other joints' residuals by up to that fraction of
    its torque).  Each link's force direction is drawn once, the same for every design;
    ``shoulder_link*`` is the shoulder again with the force tangential at its contact point
    (the most torque a force there can make, all of it on ``shoulder_pan_joint``)."""
    from fditk.model.contact import body_frame_of_joint
    from fditk_models.faults import fault_log

    model, plant = imperfect_arm()
    rng = np.random.default_rng(seed)
    nominal, _ = fault_log(plant, [], duration=6.0, rate=500.0, rng=100, amplitude=0.4)
    links = [body_frame_of_joint(model, j) for j in model.joint_names]
    short = {j: f"J{k + 1}" for k, j in enumerate(model.joint_names)}
    print(f"\nsimulated UR5 (6 joints): inertias +15 %, unmodelled viscous friction 0.5 N m s/rad, "
          f"noise of fault_log; a {force:g} N collision (0.4 s) on each link")
    print(f"{'design':18s} {'link':15s} {'torque':>10s} {'/thr':>5s} {'detected':>8s} "
          f"{'delay':>6s} {'right':>5s} {'among':>5s} {'FA':>3s}  named")
    out = []
    forces = {link: rng.normal(size=3) for link in links}
    # and shoulder_link again, the force tangential at its contact point when it starts
    # (world x rotated by shoulder_pan_joint's angle then: the random draw above happens to
    # point almost through the axis)
    free, _ = fault_log(plant, [], duration=4.0, rate=500.0, rng=200, amplitude=0.4)
    q1 = free.q[int(np.searchsorted(free.t, 2.0)), 0]
    forces["shoulder_link*"] = np.array([np.cos(q1), np.sin(q1), 0.0])
    cases = links[:1] + ["shoulder_link*"] + links[1:]
    for name, opts in {**ARM_DESIGNS, **ARM_RECLASSIFIED}.items():
        eps = None
        if name in ARM_RECLASSIFIED:
            base, eps = opts
            opts = ARM_DESIGNS[base]
        for label in cases:
            link = label.rstrip("*")
            i = links.index(link)
            d = forces[label]
            f = {"type": "collision", "link": link, "start": 2.0, "end": 2.4,
                 "value": force * d / np.linalg.norm(d)}
            log, sched = fault_log(plant, [f], duration=4.0, rate=500.0, rng=200 + i,
                                   amplitude=0.4)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = detect_log(model, log, nominal=nominal, margin=1.5, **opts)
            if eps is not None:
                # the same residual and thresholds; the events classified by a detector
                # told how far off the model is
                from fditk.fdi import FaultDetector

                res.events = FaultDetector(model, res.thresholds, relative_error=eps).detect(
                    log.t, res.r, log.q, log.dq, log.tau)
            s = score_detections(res.events, sched, log.t[0], log.t[-1], grace=GRACE)
            rec = s["faults"][0]
            e = rec["event"]
            tq, ratio = applied_torque(model, log, f, res.thr_t)
            k = int(np.argmax(ratio))
            named = "-" if e is None else e["named"]
            delay = "-" if rec["delay"] is None else f"{1e3 * rec['delay']:.0f}ms"
            among = e is not None and any(h.get("link") == link and h["plausible"]
                                          for h in e["hypotheses"] or [])
            print(f"{name:18s} {label:15s} {tq[k]:6.2f}@{short[model.joint_names[k]]} "
                  f"{ratio[k]:5.1f} {str(rec['detected']):>8s} {delay:>6s} "
                  f"{'yes' if rec['isolated'] else 'no':>5s} {'yes' if among else 'no':>5s} "
                  f"{s['false_alarms']:3d}  {named}")
            out.append({"design": name, "link": label, "detected": rec["detected"],
                        "named": named, "isolated": rec["isolated"], "among": among,
                        "false_alarms": s["false_alarms"]})
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, nargs="+", default=list(P.RUNS))
    ap.add_argument("--arm", action="store_true", help="also the simulated 6-joint arm")
    ap.add_argument("--only", nargs="+", metavar="ROW",
                    help="only these rows (e.g. 'auto (defaults)' '+ CUSUM')")
    ap.add_argument("--loop", action="store_true",
                    help="also the loop the plain command prints: diagnose the published "
                         "URDF on the other runs (--links --save-model), then detect with it "
                         "(a few minutes)")
    a = ap.parse_args()
    main(tuple(a.runs), a.only, a.loop)
    if a.arm:
        arm_table()
