"""The model's error learned on nominal runs, held out: the real DFKI pendubot runs 01-05,
each run's pulse-free residual compensated with a fit on the *other four* (leave-one-run-out;
:mod:`fditk.fdi.compensation`), the identified model of the data README
(``benchmarks/_pendubot.py``), the second-order observer at two bandwidths.

Printed per set of terms: the RMS and the peak of the compensated residual per joint, pooled
over the five hold-outs (samples after the observer's start-up ``10/min(K, K2)`` s and outside
the perturbation windows of ``bench_detect_real.windows``), the fit's columns kept, and how
much of what is left repeats from run to run (:func:`repeatability`).

With ``--arm`` also the simulated UR5 of ``bench_detect_real.py --arm``, learned on one
nominal log and predicted on other trajectories.

``python benchmarks/bench_compensation.py [--runs 1 2 3 4 5] [--arm]``
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _pendubot as P  # noqa: E402
import bench_detect_real as B  # noqa: E402

from fditk.fdi.compensation import ModelErrorCompensator  # noqa: E402
from fditk.residuals.filtered import FilteredMomentumResidual  # noqa: E402

#: name -> ModelErrorCompensator options
TERMS = {
    "joint's own terms": dict(terms="joint"),
    "regressor, no gain": dict(terms="regressor", extra=()),
    "regressor": dict(terms="regressor"),
    "regressor + dtau/dt": dict(terms="regressor", extra=("tau", "dtau")),
    "regressor + dq|dq|": dict(terms="regressor", extra=("tau", "drag")),
}
OBSERVERS = ((5.0, 10.0), (20.0, 40.0))


def held_out(robot, runs, K, K2, opts):
    """``(rms, peak, kept, r, repeat)``: RMS and peak of the compensated residual pooled over
    the hold-outs, per joint [N m]; columns kept by the last fit (None for the joint's own
    terms); the uncompensated pulse-free residual, stacked; :func:`repeatability` of what
    the compensation leaves and of the uncompensated residual."""
    gen = FilteredMomentumResidual(robot, K, K2)
    c0 = ModelErrorCompensator(robot, K, K2, **opts)
    parts, times = {}, {}
    for k in runs:
        log, pert = P.load_run(robot, k)
        times[k] = log.t
        keep = log.t > log.t[0] + 10.0 / min(K, K2)
        for a, b in B.windows(log, pert, robot.joint_names):
            keep &= ~((log.t >= a) & (log.t <= b))
        parts[k] = (c0.regressors(log.t, log.q, log.dq, log.tau),
                    gen.run(log.t, log.q, log.dq, log.tau), keep)
    out, left = [], {}
    c = None
    for k in runs:
        c = ModelErrorCompensator(robot, K, K2, **opts).fit(
            [parts[o] for o in runs if o != k])
        Phi, r, keep = parts[k]
        out.append((r - c.predict(Phi))[keep])
        left[k] = (times[k], np.where(keep[:, None], r - c.predict(Phi), np.nan))
    e = np.vstack(out)
    kept = getattr(c, "kept_", None)
    raw = {k: (times[k], np.where(parts[k][2][:, None], parts[k][1], np.nan)) for k in runs}
    return (np.sqrt(np.mean(e ** 2, axis=0)), np.max(np.abs(e), axis=0),
            None if kept is None else int(kept.sum()), np.vstack([parts[k][1][parts[k][2]]
                                                                   for k in runs]),
            repeatability(left), repeatability(raw))


def repeatability(left, dt=0.002):
    """Per joint, the median over the runs of the correlation of a run's compensated residual
    with the mean of the other runs' (the runs follow the same swing-up: time from each
    run's start), on a common ``dt`` grid; ``left``: run -> ``(t, r)`` with NaN outside the
    pulse-free samples.  Near 1: an error every run has (a model error the others can
    teach); near 0: one that does not repeat."""
    t_end = min(t[-1] - t[0] for t, _ in left.values())
    grid = np.arange(0.0, t_end, dt)
    on = {k: np.column_stack([np.interp(grid, t - t[0], x[:, j], left=np.nan, right=np.nan)
                              for j in range(x.shape[1])]) for k, (t, x) in left.items()}
    rho = []
    for k in on:
        others = np.mean([on[o] for o in on if o != k], axis=0)     # NaN where any is
        row = []
        for j in range(others.shape[1]):
            m = np.isfinite(on[k][:, j]) & np.isfinite(others[:, j])
            row.append(np.corrcoef(on[k][m, j], others[m, j])[0, 1])
        rho.append(row)
    return np.median(np.array(rho), axis=0)


def main(runs=P.RUNS):
    t0 = time.perf_counter()
    robot = P.identified_robot()
    j1, j2 = robot.joint_names
    print(f"real pendubot runs {list(runs)}: compensated pulse-free residual, each run with the "
          f"error learned on the others [N m]")
    print(f"{'observer':12s} {'terms':22s} {'RMS ' + j1:>11s} {'RMS ' + j2:>11s} "
          f"{'peak ' + j1:>11s} {'peak ' + j2:>11s} {'columns':>7s} {'repeat ' + j1:>13s} "
          f"{'repeat ' + j2:>13s}")
    out = {}
    for K, K2 in OBSERVERS:
        obs = f"K={K:g},K2={K2:g}"
        first = True
        for name, opts in TERMS.items():
            rms, peak, kept, r, rep, rep0 = held_out(robot, runs, K, K2, opts)
            if first:
                r0, p0 = np.sqrt(np.mean(r ** 2, axis=0)), np.max(np.abs(r), axis=0)
                print(f"{obs:12s} {'none':22s} {r0[0]:11.3f} {r0[1]:11.3f} {p0[0]:11.3f} "
                      f"{p0[1]:11.3f} {'-':>7s} {rep0[0]:13.2f} {rep0[1]:13.2f}")
                out[(K, K2, "none")] = (r0, p0)
                first = False
            out[(K, K2, name)] = (rms, peak, rep)
            print(f"{obs:12s} {name:22s} {rms[0]:11.3f} {rms[1]:11.3f} {peak[0]:11.3f} "
                  f"{peak[1]:11.3f} {'-' if kept is None else kept:>7} {rep[0]:13.2f} "
                  f"{rep[1]:13.2f}")
    print(f"total time {time.perf_counter() - t0:.1f} s")
    return out


def arm(K=20.0, K2=40.0):
    """The simulated UR5 of ``bench_detect_real.arm_table`` (links 15 % heavier than the
    model, unmodelled viscous friction): learned on its 6 s nominal log, predicted on three
    other collision-free logs (other trajectories); RMS per joint [N m], pooled."""
    from fditk_models.faults import fault_log

    model, plant = B.imperfect_arm()
    gen = FilteredMomentumResidual(model, K, K2)
    nominal, _ = fault_log(plant, [], duration=6.0, rate=500.0, rng=100, amplitude=0.4)
    others = [fault_log(plant, [], duration=4.0, rate=500.0, rng=200 + i, amplitude=0.4)[0]
              for i in range(3)]
    start = 10.0 / min(K, K2)
    rn = gen.run(nominal.t, nominal.q, nominal.dq, nominal.tau)
    print(f"\nsimulated UR5, K={K:g},K2={K2:g}: learned on one nominal log, RMS on 3 other "
          f"trajectories [N m]")
    print(f"{'terms':22s} " + " ".join(f"{j[:11]:>11s}" for j in model.joint_names)
          + f" {'columns':>7s}")
    r = np.vstack([gen.run(o.t, o.q, o.dq, o.tau)[o.t > start] for o in others])
    print(f"{'none':22s} " + " ".join(f"{x:11.3f}" for x in np.sqrt(np.mean(r ** 2, 0)))
          + f" {'-':>7s}")
    for name, opts in TERMS.items():
        c = ModelErrorCompensator(model, K, K2, **opts)
        c.fit([(c.regressors(nominal.t, nominal.q, nominal.dq, nominal.tau), rn,
                nominal.t > start)])
        e = np.vstack([(gen.run(o.t, o.q, o.dq, o.tau)
                        - c.predict(c.regressors(o.t, o.q, o.dq, o.tau)))[o.t > start]
                       for o in others])
        kept = getattr(c, "kept_", None)
        print(f"{name:22s} " + " ".join(f"{x:11.3f}" for x in np.sqrt(np.mean(e ** 2, 0)))
              + f" {'-' if kept is None else int(kept.sum()):>7}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, nargs="+", default=list(P.RUNS))
    ap.add_argument("--arm", action="store_true", help="also the simulated 6-joint arm")
    a = ap.parse_args()
    main(tuple(a.runs))
    if a.arm:
        arm()
