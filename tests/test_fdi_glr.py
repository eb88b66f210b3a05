"""The whitened GLR pulse detector (fditk.fdi.glr) and the state table of the model's error
(fditk.fdi.compensation.StateErrorTable), on synthetic coloured noise made here (not by the
code under test): an AR(1) error far more correlated than white, and a bell-shaped torque
pulse through the observer's K/(s+K)."""
import numpy as np
import pytest

from fditk.errors import DetectionError
from fditk.fdi.compensation import StateErrorTable
from fditk.fdi.glr import PulseGLR, fit_ar, glr_statistic, whiten
from fditk.residuals.filtered import lowpass

DT = 0.002
K = 50.0
JOINTS = ["j1", "j2"]


def ar1(n, phi, sd, rng, m=2):
    e = rng.normal(scale=sd, size=(n, m))
    x = np.zeros((n, m))
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    return x


def pulse_on(t, start, duration, amp, joint):
    p = np.zeros((t.size, 2))
    s = (t >= start) & (t < start + duration)
    p[s, joint] = amp * np.sin(np.pi * (t[s] - start) / duration) ** 2
    return lowpass(t, p, K)


def test_fit_ar_recovers_coefficient():
    rng = np.random.default_rng(1)
    x = ar1(20000, 0.95, 0.01, rng, 1)[:, 0]
    a, s = fit_ar([(x, np.ones(x.size, bool))], 1)
    assert a[0] == pytest.approx(0.95, abs=0.01)
    assert s == pytest.approx(0.01, rel=0.05)
    e = whiten(x, a, s)
    assert np.std(e[1:]) == pytest.approx(1.0, rel=0.05)
    with pytest.raises(DetectionError, match="order must be an integer >= 1"):
        fit_ar([(x, np.ones(x.size, bool))], 0)
    with pytest.raises(DetectionError, match="too little nominal data"):
        fit_ar([(x[:20], np.ones(20, bool))], 4)


def test_glr_amplitude_of_a_known_signature():
    w = np.linspace(0.0, 1.0, 50)
    e = np.zeros(300)
    e[100:150] = 0.7 * w
    g, amp = glr_statistic(e, w, [50])
    k = int(np.argmax(g))
    assert k == 149
    assert amp[k] == pytest.approx(0.7)
    assert g[k] == pytest.approx(0.49 * float(w @ w))


def test_pulse_below_the_noise_band_detected_and_isolated():
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 60.0, DT)
    # coloured error: AR(1) at 0.999 per 2 ms (a 2 s correlation), peaks ~ +-0.35 N m
    nominal = [ar1(t.size, 0.999, 0.004, rng) for _ in range(3)]
    keep = t > 5.0 / K
    det = PulseGLR(0.3, K, lengths=(0.05, 0.1, 0.2, 0.4), margin=1.2).fit(
        [(t, r, keep) for r in nominal])
    band = max(np.abs(r[keep]).max() for r in nominal)
    tm = np.arange(0.0, 20.0, DT)
    noise = ar1(tm.size, 0.999, 0.004, rng)
    amp = 0.6 * band                                  # peak in r below the nominal band
    r = noise + pulse_on(tm, 10.0, 0.3, amp, 1)
    assert np.abs(r[(tm > 9.9) & (tm < 11.0)]).max() < band     # a peak threshold misses it
    ev = det.detect(tm, r, JOINTS, ignore_until=5.0 / K)
    hits = [e for e in ev if 10.0 <= e["detected"] <= 10.6]
    assert hits and hits[0]["joints"] == ["j2"]
    assert hits[0]["amplitude"] > 0
    assert len(ev) - len(hits) == 0                    # nothing elsewhere in the record
    # the same record without the pulse: no event
    assert det.detect(tm, noise, JOINTS, ignore_until=5.0 / K) == []


def test_state_table_learns_a_state_dependent_error():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 8.0, 2 * DT)

    def run(phase):
        q = np.column_stack([np.sin(2 * t + phase), 0.5 * np.cos(3 * t + phase)])
        dq = np.gradient(q, t, axis=0)
        tau = np.column_stack([np.cos(t + phase), np.sin(t)])
        err = np.column_stack([0.3 * np.tanh(4 * dq[:, 0]), 0.2 * np.sin(q[:, 1]) ** 2])
        F = StateErrorTable.features_of(t, q, dq, tau, K)
        return F, err + rng.normal(scale=0.01, size=err.shape)

    parts = [run(p) for p in (0.0, 0.7, 1.9)]
    tab = StateErrorTable(10).fit([(F, r, np.ones(t.size, bool)) for F, r in parts])
    F, r = run(1.2)
    pred = tab.predict(F)
    assert np.sqrt(np.mean((r - pred) ** 2)) < 0.25 * np.sqrt(np.mean(r ** 2))
    with pytest.raises(DetectionError, match="n_neighbors must be an integer >= 1"):
        StateErrorTable(0).fit([(F, r, np.ones(t.size, bool))])


def test_detect_log_refuses_a_state_table_without_nominal_logs():
    from pathlib import Path

    import fditk
    from fditk.fdi import detect_log

    robot = fditk.load_robot("planar_2r")
    log = Path(__file__).resolve().parents[1] / "examples" / "data" / "planar_2r_faults.csv"
    with pytest.raises(DetectionError, match="compensate='table' needs at least two nominal"):
        detect_log(robot, log, nominal_until=10.0,
                   compensate="table")
    with pytest.raises(DetectionError, match="compensate must be True, False or 'table'"):
        detect_log(robot, log, nominal_until=10.0,
                   compensate="knn")


def test_variance_table_keeps_quiet_phases_sensitive():
    """Innovation 4x louder in one motion phase: the homoscedastic GLR's threshold is set
    by the loud phase and misses a pulse in the quiet one; with the innovation's variance a
    table over the state (here the phase feature) it is caught, and the record without the
    pulse raises nothing."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 40.0, DT)

    def noisy(tt):
        f = np.column_stack([np.sin(0.5 * tt), np.cos(0.5 * tt)])
        sd = np.where(f[:, 0] > 0, 0.016, 0.004)[:, None]
        e = rng.normal(size=(tt.size, 2)) * sd
        x = np.zeros_like(e)
        for k in range(1, tt.size):
            x[k] = 0.999 * x[k - 1] + e[k]
        return x, f

    nominal = [noisy(t) for _ in range(3)]
    keep = t > 5.0 / K
    homo = PulseGLR(0.3, K, lengths=(0.05, 0.1, 0.2, 0.4), margin=1.2).fit(
        [(t, r, keep) for r, _ in nominal])
    het = PulseGLR(0.3, K, lengths=(0.05, 0.1, 0.2, 0.4), margin=1.2,
                   variance_neighbors=50).fit([(t, r, keep, f) for r, f in nominal])
    tm = np.arange(0.0, 16.0, DT)
    noise, f = noisy(tm)
    start = 8.0                                        # sin(0.5 t) < 0: the quiet phase
    assert np.sin(0.5 * start) < 0 and np.sin(0.5 * (start + 0.6)) < 0
    r = noise + pulse_on(tm, start, 0.3, 0.25, 0)
    window = lambda ev: [e for e in ev if start <= e["detected"] <= start + 0.6]  # noqa: E731
    assert window(homo.detect(tm, r, JOINTS, ignore_until=5.0 / K)) == []
    hits = window(het.detect(tm, r, JOINTS, ignore_until=5.0 / K, features=f))
    assert hits and hits[0]["joints"] == ["j1"]
    assert het.detect(tm, noise, JOINTS, ignore_until=5.0 / K, features=f) == []
