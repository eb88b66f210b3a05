"""The best any detector can do on the real DFKI pendubot runs (``fditk.fdi.bound``).

Three tables, each run judged with what the *other four* runs say (their pulse windows left
out), the identified model of the data README (``_pendubot.py``):

1. :func:`fditk.fdi.detectability_bound` per held-out run: the minimum pulse amplitude
   ``A_50`` / ``A_90`` that the whitened matched filter with known onset (an upper bound on
   any detector, Gaussian AR error) catches within 100 ms of the pulse passing 0.05 N m
   (how ``bench_detect_real.py`` measures delays), and by the pulse's end, at 1 false
   alarm/min.
2. Per real pulse: ``d`` (the matched filter's mean over its standard deviation) of the
   actual pulse (``pert_*`` through the observer, exactly: the residual with and without it
   in the torque), whitened with the other runs' AR model, within 100 ms and over the whole
   pulse; and with the *true* local error level of that run around the pulse (an oracle
   that knows how large the model's error is at that moment: more than any detector knows).
   ``P`` = the bound's detection probability; their sums are the expected detections of the
   best detector.
3. The sensors' floor: the same bound on logs of a *perfect* model
   (:func:`_pendubot.perfect_model_run`: the model itself as the plant, following each run,
   14-bit encoders, backward-difference velocities on the real stamps).

``python benchmarks/bench_detect_bound.py``
"""
import sys
import time
import warnings
from pathlib import Path
from statistics import NormalDist

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _pendubot as P  # noqa: E402

from fditk.fdi import detectability_bound  # noqa: E402
from fditk.fdi.bound import bound_from_residuals, rice_threshold  # noqa: E402
from fditk.fdi.glr import resample, whiten  # noqa: E402
from fditk.residuals.momentum import MomentumResidual  # noqa: E402

DURATION = 0.35        # s, support of the bell (0.2-0.45 s above 0.05 N m in the README)
DELAY = 0.1            # s, the goal
LEVEL = 0.05           # N m, where a pulse starts for the scoring
GAIN = 20.0            # 1/s, the residual the per-pulse d is computed on
ORDER = 16
ORDERS = (16, 64)      # the summary's AR orders (the bound takes what whitens best)
DT = 0.002


def _windows(robot, log, pert):
    return [(f["start"] - 0.05, f["end"] + 0.3) for f in P.schedule_of(log.t, pert, robot.joint_names)]


def _grid(t, x):
    return resample(t, x, DT)


def library_table(robot, data, logs=None, title="identified model, real runs"):
    print(f"\n{title}: detectability_bound(..., duration={DURATION}, delay={DELAY}, "
          f"onset_level={LEVEL}) on the other four runs")
    print(f"{'held out':>8s} {'A50 100ms J1':>12s} {'J2':>6s} {'A90 100ms J1':>12s} {'J2':>6s} "
          f"{'A50 whole J1':>12s} {'J2':>6s} {'kurt. J1':>8s} {'J2':>5s}")
    out = []
    for k in P.RUNS:
        others = [o for o in P.RUNS if o != k]
        b = detectability_bound(robot, [(logs or {}).get(o, data[o][0]) for o in others],
                                windows=None if logs else [_windows(robot, *data[o]) for o in others],
                                duration=DURATION, delay=DELAY, onset_level=LEVEL, order=ORDER)
        j1, j2 = robot.joint_names
        print(f"{k:8d} {b.min_amplitude_50[j1]:12.3f} {b.min_amplitude_50[j2]:6.3f} "
              f"{b.min_amplitude_90[j1]:12.3f} {b.min_amplitude_90[j2]:6.3f} "
              f"{b.min_amplitude_50_whole[j1]:12.3f} {b.min_amplitude_50_whole[j2]:6.3f} "
              f"{b.kurtosis[j1]:8.1f} {b.kurtosis[j2]:5.1f}")
        out.append(b)
    return out


def pulse_table(robot, data, sim=None, title="identified model, real runs", compensate=None):
    """Table 2 (module docstring); with ``sim`` (run -> log) the model's error is that of
    those logs (the pulses' signature on the residual, ``H pert``, does not depend on the
    state: the residual is linear in the torque).  With ``compensate`` (a
    :class:`~fditk.fdi.ModelErrorCompensator` ``terms``) the monitored run's error is what
    the compensation learned on the other runs leaves, and the other runs' errors (whose AR
    model whitens it) are cross-fitted among themselves."""
    gen = MomentumResidual(robot, GAIN)
    Phi = NormalDist().cdf
    raw = {}
    for k, (log, pert) in data.items():
        t = np.asarray(log.t, float)
        tg, n = _grid(t, gen.run(t, log.q, log.dq, log.tau + pert))   # the model's error alone
        _, r = _grid(t, gen.run(t, log.q, log.dq, log.tau))
        if sim is not None:
            r = r - n
            ls = sim[k]
            _, n = _grid(t, gen.run(t, ls.q, ls.dq, ls.tau))
            r = r + n
        _, pg = _grid(t, pert)
        keep = tg > tg[0] + 5.0 / GAIN
        for a, b in _windows(robot, log, pert):
            keep &= ~((tg >= a) & (tg <= b))
        raw[k] = (tg, n, r - n, pg, keep)
    errs = {k: {o: raw[o][1] for o in P.RUNS} for k in P.RUNS}
    if compensate:
        errs = _compensated(robot, data, gen, compensate)
    print(f"\n{title}, per pulse (K = {GAIN:g} 1/s, AR({ORDER}) of the other runs, h for 1 false "
          "alarm/min by Rice's formula; 'oracle': the true local level of the error):")
    print(f"{'run':>3s} {'joint':>6s} {'peak':>6s} {'d 100ms':>7s} {'h':>5s} {'P':>6s} "
          f"{'d whole':>7s} {'h':>5s} {'P':>6s} {'oracle 100ms':>12s} {'P':>6s} "
          f"{'oracle whole':>12s} {'P':>6s}")
    tot = np.zeros(4)
    npulse = 0
    for k in P.RUNS:
        tg, n, s, pg, keep = raw[k]
        err = errs[k]
        # the AR model of the other runs and their held-out innovation level, as the library
        # estimates them
        others = bound_from_residuals([(raw[o][0], err[o], raw[o][4]) for o in P.RUNS if o != k],
                                      robot.joint_names, gain=GAIN, duration=DURATION,
                                      delay=DELAY, order=ORDER, dt=DT)
        for i, j in enumerate(robot.joint_names):
            a, sig_h = others[j]["ar"], others[j]["sigma"]
            w = whiten(s[:, i], a, 1.0, from_rest=True)
            e = whiten(err[k][:, i], a, 1.0)
            e[:ORDER] = 0.0
            local = np.convolve(e ** 2, np.ones(101) / 101, mode="same")    # +-0.1 s
            for f in P.schedule_of(tg, pg, robot.joint_names):
                if f["joints"] != [j]:
                    continue
                first = np.flatnonzero((tg >= f["start"] - 0.5) & (np.abs(pg[:, i]) > 0))
                k0 = first[0] if len(first) else np.searchsorted(tg, f["start"])
                m100 = (np.arange(len(tg)) >= k0) & (tg <= f["start"] + DELAY)
                mall = (np.arange(len(tg)) >= k0) & (tg <= f["end"] + 0.3)
                d100 = float(np.sqrt(np.sum(w[m100] ** 2))) / sig_h
                dall = float(np.sqrt(np.sum(w[mall] ** 2))) / sig_h
                iv = 1.0 / np.maximum(local, 1e-12)
                dor = float(np.sqrt(np.sum(w[m100] ** 2 * iv[m100])))
                dorw = float(np.sqrt(np.sum(w[mall] ** 2 * iv[mall])))
                h100 = rice_threshold(w[m100], DT, 1.0 / 60.0)
                hall = rice_threshold(w[mall], DT, 1.0 / 60.0)
                ds = (d100, dall, dor, dorw)
                hs = (h100, hall, h100, hall)
                p = [Phi(x - hh) + Phi(-x - hh) for x, hh in zip(ds, hs)]
                tot += p
                npulse += 1
                print(f"{k:3d} {j:>6s} {f['value']:+6.2f} {d100:7.2f} {h100:5.2f} {p[0]:6.3f} "
                      f"{dall:7.2f} {hall:5.2f} {p[1]:6.3f} {dor:12.2f} {p[2]:6.3f} "
                      f"{dorw:12.2f} {p[3]:6.3f}")
    print(f"expected detections of the best detector: within {DELAY * 1e3:.0f} ms {tot[0]:.2f}/"
          f"{npulse}, by the pulse's end {tot[1]:.2f}/{npulse}; knowing the error's level: "
          f"within {DELAY * 1e3:.0f} ms {tot[2]:.2f}/{npulse}, by the end {tot[3]:.2f}/{npulse} "
          f"(goal: {0.8 * npulse:.1f} within {DELAY * 1e3:.0f} ms)")
    return tot, npulse


def _compensated(robot, data, gen, terms):
    """``errs[k][o]``: run ``o``'s gridded model error when run ``k`` is monitored, after
    the compensation (``pulse_table``)."""
    from dataclasses import replace

    from fditk.fdi.compensation import ModelErrorCompensator, cross_fitted

    comp = ModelErrorCompensator(robot, GAIN, None, terms=terms)
    parts, grids = {}, {}
    for k, (log, pert) in data.items():
        t = np.asarray(log.t, float)
        keep = t > t[0] + 5.0 / GAIN
        for a, b in _windows(robot, log, pert):
            keep &= ~((t >= a) & (t <= b))
        parts[k] = (comp.regressors(t, log.q, log.dq, log.tau),
                    gen.run(t, log.q, log.dq, log.tau + pert), keep)
        grids[k] = t
    errs = {}
    for k in P.RUNS:
        others = [o for o in P.RUNS if o != k]
        c = replace(comp).fit([parts[o] for o in others])
        errs[k] = {k: _grid(grids[k], parts[k][1] - c.predict(parts[k][0]))[1]}
        for o, x in zip(others, cross_fitted(comp, [parts[o] for o in others])):
            errs[k][o] = _grid(grids[o], x)[1]
    return errs


def _range(bounds, attr, j):
    v = [getattr(b, attr)[j] for b in bounds]
    return f"{min(v):.2f}-{max(v):.2f}"


def main():
    global ORDER
    import contextlib
    import io

    t0 = time.perf_counter()
    robot = P.identified_robot()
    j1, j2 = robot.joint_names
    data = {k: P.load_run(robot, k) for k in P.RUNS}
    rows = []
    title_c = "identified model + its error re-identified on the other runs (--compensate regressor)"
    title_s = "perfect model, 14-bit encoders, backward-difference velocities (the sensors' floor)"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = {k: P.perfect_model_run(robot, data[k][0]) for k in P.RUNS}
        for order in ORDERS:
            ORDER = order
            # the tables in full for the first order, the summary for each
            out = contextlib.nullcontext() if order == ORDERS[0] else \
                contextlib.redirect_stdout(io.StringIO())
            with out:
                b = library_table(robot, data)
                rows.append(("identified model", order, pulse_table(robot, data)[0], b))
                rows.append(("+ error re-identified (regressor)", order,
                             pulse_table(robot, data, compensate="regressor", title=title_c)[0],
                             None))
                b = library_table(robot, data, logs=sim, title=title_s)
                rows.append(("perfect model, 14-bit encoders", order,
                             pulse_table(robot, data, sim=sim, title=title_s)[0], b))
    n = sum(len(P.schedule_of(data[k][0].t, data[k][1], robot.joint_names)) for k in P.RUNS)
    print(f"\nsummary: expected detections of the best detector, of {n} pulses (goal: "
          f"{0.8 * n:.1f} within {DELAY * 1e3:.0f} ms), whitened by an AR model of the order "
          f"given; A50 within {DELAY * 1e3:.0f} ms over the five hold-outs [N m]")
    print(f"{'model':34s} {'AR':>3s} {'100 ms':>7s} {'by end':>7s} {'oracle 100 ms':>13s} "
          f"{'oracle end':>10s} {'A50 ' + j1:>12s} {'A50 ' + j2:>12s}")
    for name, order, tot, b in sorted(rows, key=lambda r: [x[0] for x in rows].index(r[0])):
        a1, a2 = (("-", "-") if b is None else
                  (_range(b, "min_amplitude_50", j1), _range(b, "min_amplitude_50", j2)))
        print(f"{name:34s} {order:3d} {tot[0]:7.2f} {tot[1]:7.2f} {tot[2]:13.2f} {tot[3]:10.2f} "
              f"{a1:>12s} {a2:>12s}")
    print(f"total time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
