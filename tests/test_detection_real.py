"""Issue 15 on real hardware: the DFKI pendubot runs 01-05 (answer key ``pert_*``), each run
monitored with thresholds set on the other four (other trajectories, their perturbation
windows left out), the identified model of the data README.

The issue's goal (>= 80 % of the pulses, delay <= 100 ms, <= 1 false alarm/min) is NOT met
(see ``benchmarks/bench_detect_real.py``); what is checked is what the design choices buy on
data fditk did not make: the plain first-order residual at K = 50 catches none of the pulses,
the full design (spike filter, second-order observer, adaptive thresholds, CUSUM) catches
several, each on the right joint, without a false alarm.
"""
import sys
from pathlib import Path

import pytest

from conftest import shared_file

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


@pytest.mark.slow
def test_pendubot_design_choices_catch_pulses_without_false_alarms():
    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    import _pendubot as P
    import bench_detect_real as B

    P.DATA = data
    robot = P.identified_robot(data)
    plain = B.evaluate(robot, P.RUNS, B.DESIGNS["plain K=50"])
    full = B.evaluate(robot, P.RUNS, B.DESIGNS["+ CUSUM"])
    assert plain["pulses"] == full["pulses"] == 16
    assert plain["detected"] <= 1
    assert full["detected"] >= 5 and full["detected"] >= plain["detected"] + 4
    assert full["isolated"] == full["detected"]            # every one on the right joint
    assert full["false_alarms"] == 0


@pytest.mark.slow
def test_pendubot_state_table_and_whitening_on_held_out_runs():
    """What the second-round design reaches on the real runs: the model's error learned as a
    table over the state on four runs lowers the fifth run's pulse-free residual (pooled over
    the five hold-outs, each joint), and the AR whitening of the nominal error turns a
    residual correlated over many samples into a nearly white innovation.  (The whitened
    pulse GLR itself does not reach the issue's goal there: benchmark rows ``GLR ...``.)"""
    import numpy as np

    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    import _pendubot as P
    import bench_detect_real as B
    from fditk.fdi import StateErrorTable, fit_ar, whiten
    from fditk.residuals.filtered import FilteredMomentumResidual

    P.DATA = data
    robot = P.identified_robot(data)
    K, K2 = 5.0, 10.0                       # the benchmark's second-order observer
    gen = FilteredMomentumResidual(robot, K, K2)
    runs = {}
    for k in P.RUNS:
        log, pert = P.load_run(robot, k, data)
        keep = log.t > log.t[0] + 5.0 / K
        for a, b in B.windows(log, pert, robot.joint_names):
            keep &= ~((log.t >= a) & (log.t <= b))
        F = StateErrorTable.features_of(log.t, log.q, log.dq, log.tau, K, K2)
        runs[k] = (F, gen.run(log.t, log.q, log.dq, log.tau), keep)
    before, after = [], []
    for k in P.RUNS:
        tab = StateErrorTable(10).fit([runs[o] for o in P.RUNS if o != k])
        F, r, keep = runs[k]
        before.append(r[keep])
        after.append((r - tab.predict(F))[keep])
    rms0 = np.sqrt(np.mean(np.vstack(before) ** 2, axis=0))
    rms1 = np.sqrt(np.mean(np.vstack(after) ** 2, axis=0))
    assert np.all(rms1 < 0.8 * rms0), (rms0, rms1)
    # whitening (AR(4) on runs 2-5, applied to run 1)
    j = 0
    a, s = fit_ar([(runs[o][1][:, j], runs[o][2]) for o in (2, 3, 4, 5)], 4)
    r, keep = runs[1][1][:, j], runs[1][2]
    e = whiten(r, a, s)
    m = keep[1:] & keep[:-1]
    rho_r = np.corrcoef(r[1:][m], r[:-1][m])[0, 1]
    rho_e = np.corrcoef(e[1:][m], e[:-1][m])[0, 1]
    assert rho_r > 0.9 and abs(rho_e) < 0.5, (rho_r, rho_e)


@pytest.mark.slow
def test_pendubot_detect_log_with_the_state_table():
    """``detect_log(compensate="table")`` on run 1 with runs 2-5 as nominal (pulses left
    out): the table takes a model error of the residual's size off the residual, the JSON
    says what was learned.  (Measured: it does NOT lower the peak thresholds here — Joint1
    0.37 -> 0.54 N m — the table lowers the RMS but predicts bursts the held-out run does
    not have: why the "+ state table" benchmark rows gain nothing.)"""
    import warnings

    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    import _pendubot as P
    import bench_detect_real as B
    from fditk.fdi import detect_log

    P.DATA = data
    robot = P.identified_robot(data)
    runs = {k: P.load_run(robot, k, data) for k in P.RUNS}
    others = [2, 3, 4, 5]
    kw = dict(nominal=[runs[o][0] for o in others],
              nominal_windows=[B.windows(*runs[o], robot.joint_names) for o in others],
              gain=5.0, filter_gain=10.0, spike_window=5, margin=1.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = detect_log(robot, runs[1][0], **kw)
        table = detect_log(robot, runs[1][0], compensate="table", **kw)
    d = table.to_dict()
    for j in robot.joint_names:
        assert 0.02 < d["model_error_rms"][j] < 0.5
    assert d["compensated"] and d["compensation_kind"] == "state table"
    assert plain.to_dict()["compensation_kind"] is None


@pytest.mark.slow
def test_pendubot_regressor_compensation_on_held_out_runs():
    """The model's parameters re-identified on four runs (``terms="regressor"``: the
    inertial-parameter regressor, rotor inertia, friction, offset, actuator gain) leave less
    of the fifth run's pulse-free error than each joint's own terms, in RMS and in peak (the
    second-order observer K = 5, K2 = 10, pooled over the five hold-outs); with it
    ``detect_log(compensate="regressor")`` catches at least the pulses the own-terms
    compensation catches, each on the right joint."""
    import numpy as np

    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    import _pendubot as P
    import bench_compensation as BC
    import bench_detect_real as B

    P.DATA = data
    robot = P.identified_robot(data)
    rms0, peak0, _, r, _, _ = BC.held_out(robot, P.RUNS, 5.0, 10.0, dict(terms="joint"))
    rms1, peak1, kept, _, _, _ = BC.held_out(robot, P.RUNS, 5.0, 10.0,
                                             dict(terms="regressor"))
    nominal = np.sqrt(np.mean(r ** 2, axis=0))
    assert np.all(rms1 < 0.8 * rms0) and np.all(rms0 < nominal), (nominal, rms0, rms1)
    assert np.all(peak1 < 0.9 * peak0), (peak0, peak1)
    assert 0 < kept < 40                     # 20 rigid-body + 12 per-joint columns, some dropped
    old = B.evaluate(robot, P.RUNS, B.DESIGNS["+ model error learned"])
    new = B.evaluate(robot, P.RUNS, B.DESIGNS["+ regressor error model"])
    assert new["detected"] >= old["detected"] and new["isolated"] == new["detected"], (old, new)
