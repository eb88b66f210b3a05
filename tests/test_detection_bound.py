"""Issue 15: the detectability bound (``fditk.fdi.bound``), the best any detector can do.

Anchors: Gaussian noise of known colour (the bound's ``d`` and ``A_90`` checked by Monte
Carlo with the known-onset matched filter it describes; Rice's threshold checked by counting
up-crossings), simulated logs with measurement noise (``fault_log``: the bound is about the
error's statistics, not the dynamics), where a plain constant threshold is an achievable
detector the bound must not be worse than, and the real pendubot runs.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.fdi import DetectionError, detectability_bound
from fditk.fdi.bound import Z90, bound_from_residuals, rice_threshold
from fditk.fdi.glr import pulse_signature, whiten

from conftest import shared_file

DT = 0.002


def _ar1(n, a, sigma, rng):
    e = rng.normal(scale=sigma, size=n)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(1, n):
        x[k] = a * x[k - 1] + e[k]
    return x


def test_known_onset_matched_filter_catches_A90_nine_times_in_ten():
    """The bound's d and A_90 are those of the whitened matched filter: inject pulses of
    A_90 into fresh AR(1) noise and run that filter at the decision time."""
    rng = np.random.default_rng(3)
    a_true, sig, gain, dur, delay = 0.95, 0.02, 20.0, 0.3, 0.15
    n = 60000
    parts = [(np.arange(n) * DT, np.column_stack([_ar1(n, a_true, sig, rng)]), np.ones(n, bool))
             for _ in range(2)]
    res = bound_from_residuals(parts, ["j"], gain=gain, duration=dur, delay=delay, order=2,
                               dt=DT)
    b = res["j"]
    assert b["sigma"] == pytest.approx(sig, rel=0.05)        # held-out innovation
    A90 = (b["h"] + Z90) / b["d_unit"]
    s = pulse_signature(DT, dur, gain, None)
    k = int(round(delay / DT))
    w = whiten(s, np.array([a_true]), sig, from_rest=True)[:k]
    hits, trials = 0, 600
    quiet = 0
    for _ in range(trials):
        y = _ar1(k + 51, a_true, sig, rng)[50:]                     # stationary noise
        e0 = (y[1:] - a_true * y[:-1]) / sig
        x = y.copy()
        x[1:] += A90 * s[:k]                                        # the pulse from sample 1
        e = (x[1:] - a_true * x[:-1]) / sig
        hits += abs(float(w @ e)) / np.sqrt(w @ w) > b["h"]
        quiet += abs(float(w @ e0)) / np.sqrt(w @ w) > b["h"]
    assert 0.85 <= hits / trials <= 0.95
    assert quiet / trials < 0.02          # and without the pulse it stays quiet at h


def test_rice_threshold_gives_the_false_alarm_rate_it_is_set_for():
    rng = np.random.default_rng(5)
    n = 150000                                    # 2 x 5 min at 500 Hz
    parts = [(np.arange(n) * DT, rng.normal(size=(n, 1)) * 0.01, np.ones(n, bool))
             for _ in range(2)]
    rate = 30.0                                   # per minute: enough crossings to count
    res = bound_from_residuals(parts, ["j"], gain=20.0, duration=0.3, delay=0.1, order=2,
                               dt=DT, false_alarms_per_minute=rate)
    assert 0.5 * rate <= res["j"]["fa_per_min"] <= 2.0 * rate
    assert res["j"]["kurtosis"] == pytest.approx(3.0, abs=0.2)
    # the per-sample union bound is the upper limit; a smooth filter needs less
    w = whiten(pulse_signature(DT, 0.3, 20.0), np.zeros(1), 1.0, from_rest=True)
    assert rice_threshold(w, DT, 1 / 60) < rice_threshold(np.array([1.0, -1.0]), DT, 1 / 60)


@pytest.fixture(scope="module")
def r2_nominal():
    from fditk_models.faults import fault_log

    robot = fditk.load_robot("planar_2r")
    logs = [fault_log(robot, [], duration=40.0, rate=500.0, rng=s)[0] for s in (11, 12)]
    return robot, logs


def test_bound_is_no_worse_than_a_constant_threshold_on_simulated_logs(r2_nominal):
    """A constant threshold at twice the nominal peak of |r| catches a bell of amplitude
    2 peak / max(s) for sure, with no false alarm on 80 s of nominal data: an achievable
    detector.  The bound must say at least 90 % of those are caught."""
    from fditk.residuals.momentum import MomentumResidual

    robot, logs = r2_nominal
    dur = 0.3
    b = detectability_bound(robot, logs, duration=dur, delay=0.1, gains=(20.0, 50.0))
    assert b.held_out and b.nominal_minutes > 1.2
    for j in robot.joint_names:
        K = b.gain[j]
        i = robot.joint_index(j)
        gen = MomentumResidual(robot, K)
        peak = max(float(np.max(np.abs(gen.run(x.t, x.q, x.dq, x.tau)[x.t > 5.0 / K, i])))
                   for x in logs)
        A_det = 2.0 * peak / float(np.max(pulse_signature(DT, dur, K)))
        assert b.min_amplitude_90_whole[j] <= A_det
        assert b.detection_probability(j, A_det, whole=True) >= 0.9
        # a decision due earlier needs a larger pulse; probabilities grow with the size
        assert b.min_amplitude_50[j] >= b.min_amplitude_50_whole[j]
        assert b.detection_probability(j, 2 * A_det) >= b.detection_probability(j, A_det)
    d = b.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(d["min_amplitude_50"]) == set(robot.joint_names)
    assert all(j in b.summary() for j in robot.joint_names)


def test_bound_bad_input_names_the_parameter(r2_nominal):
    robot, logs = r2_nominal
    for kw, word in ((dict(delay=0.0), "delay"), (dict(duration=-1.0), "duration"),
                     (dict(order=0), "order"), (dict(false_alarms_per_minute=0.0),
                                                "false_alarms_per_minute"),
                     (dict(windows=[[]]), "windows"), (dict(gains=()), "gains"),
                     (dict(onset_level=-0.1), "onset_level")):
        with pytest.raises(DetectionError, match=word):
            detectability_bound(robot, logs, **kw)
    with pytest.raises(DetectionError, match="at least one"):
        detectability_bound(robot, [])
    b = detectability_bound(robot, logs[:1], gains=(20.0,))
    assert not b.held_out and "in sample" in b.summary()
    with pytest.raises(DetectionError, match="not in the bound"):
        b.detection_probability("nope", 1.0)


def test_cli_detect_bound_writes_it_to_json(tmp_path, r2_nominal):
    from fditk.io import write_robot_log

    robot, logs = r2_nominal
    paths = []
    for u, x in enumerate(logs):
        p = tmp_path / f"nominal{u}.csv"
        write_robot_log(p, x)
        paths.append(str(p))
    out = tmp_path / "b.json"
    r = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", paths[0], "--robot",
                        "planar_2r", "--nominal", paths[1], paths[0], "--bound", "--pulse",
                        "0.3", "--delay", "0.15", "--json", str(out)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "detectability bound" in r.stdout and "within 150 ms" in r.stdout
    d = json.loads(out.read_text())["bound"]
    assert d["delay"] == 0.15 and d["held_out"] is True
    r = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", paths[0], "--robot",
                        "planar_2r", "--nominal-until", "5", "--bound"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "--nominal FILE" in r.stderr


def test_real_pendubot_pulses_are_beyond_any_detector_within_100_ms():
    """The issue's pendubot goal (>= 80 % of the pulses within 100 ms) against the bound:
    judged on runs 2-5 (pulse windows left out), no joint can have half of even the largest
    pulse in the runs caught within 100 ms of it passing 0.05 N m."""
    data = shared_file("dfki_pendubot", "pendubot_perturbed_01.csv").parent
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import _pendubot as P

    robot = P.identified_robot(data)
    runs = {k: P.load_run(robot, k, data) for k in P.RUNS}
    largest = max(float(np.max(np.abs(p))) for _, p in runs.values())
    others = [2, 3, 4, 5]
    wins = [[(f["start"] - 0.05, f["end"] + 0.3)
             for f in P.schedule_of(runs[o][0].t, runs[o][1], robot.joint_names)]
            for o in others]
    b = detectability_bound(robot, [runs[o][0] for o in others], windows=wins,
                            duration=0.35, delay=0.1, onset_level=0.05)
    for j in robot.joint_names:
        assert b.min_amplitude_50[j] > largest
        assert b.detection_probability(j, largest) < 0.5
        assert b.min_amplitude_50_whole[j] < b.min_amplitude_50[j]
    assert b.held_out
