"""The detector designed from the nominal logs (``fditk.fdi.auto``, the default of
``fditk detect --nominal``).

The plant is a planar 2R arm integrated here with Pinocchio's ABA (RK4, PD tracking of a
multisine, not fditk's own dynamics), with viscous friction the model lacks and white
velocity noise; faults are sin^2 torque pulses added to the plant's joint torque."""
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import fditk
from fditk.fdi import detect_log, score_detections
from fditk.fdi.auto import _amplitude, design_detector

RATE = 500.0


def plant_log(seed, *, friction=0.3, pulses=(), duration=8.0, noise_dq=2e-3):
    """``(log, schedule)`` of the 2R arm: ABA of the URDF plus viscous ``friction`` [N m s/rad],
    PD tracking of a two-sine reference per joint; ``pulses``: (joint index, start [s],
    amplitude [N m]) sin^2 pulses of 0.3 s on the plant's torque (not in the logged tau)."""
    robot = fditk.load_robot("planar_2r")
    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.2, 0.6, (2, 2))
    ph = rng.uniform(0.0, 2 * np.pi, (2, 2))
    amp = 0.5

    def ref(t):
        w = 2 * np.pi * f
        return amp * np.sin(w * t + ph).sum(0), amp * (w * np.cos(w * t + ph)).sum(0)

    def pulse(t):
        out = np.zeros(2)
        for i, a, A in pulses:
            if a <= t < a + 0.3:
                out[i] += A * np.sin(np.pi * (t - a) / 0.3) ** 2
        return out

    t = np.arange(0.0, duration, 1.0 / RATE)
    x = np.concatenate(ref(0.0))
    Q, V, T = (np.zeros((t.size, 2)) for _ in range(3))
    kp, kd = np.array([60.0, 30.0]), np.array([8.0, 4.0])
    for k, tk in enumerate(t):
        q, v = x[:2], x[2:]
        qr, vr = ref(tk)
        tau = pin.rnea(m, d, q, v, np.zeros(2)) + kp * (qr - q) + kd * (vr - v)
        Q[k], V[k], T[k] = q, v, tau
        h = 1.0 / RATE

        def f_(s, z, tau=tau):
            return np.concatenate([z[2:], pin.aba(m, d, z[:2], z[2:],
                                                  tau + pulse(s) - friction * z[2:])])

        k1 = f_(tk, x)
        k2 = f_(tk + h / 2, x + h / 2 * k1)
        k3 = f_(tk + h / 2, x + h / 2 * k2)
        k4 = f_(tk + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    V = V + noise_dq * rng.normal(size=V.shape)
    sched = [{"type": "bias", "joints": [robot.joint_names[i]], "start": a, "end": a + 0.3,
              "value": A} for i, a, A in pulses]
    return SimpleNamespace(t=t, q=Q, dq=V, tau=T, path=f"plant{seed}.csv"), sched


@pytest.fixture(scope="module")
def r2():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def nominal():
    return [plant_log(s)[0] for s in (1, 2, 3)]


def test_minimum_amplitude_is_threshold_over_the_signature():
    # no residual, constant threshold T: the smallest A is T / max_k min(s over T_set)
    s = np.sin(np.linspace(0.0, np.pi, 150)) ** 2
    thr = np.full((3, 150), 0.4)
    r = np.zeros((3, 150))
    tau = np.tile(np.arange(150) * 0.002, (3, 1))
    a = _amplitude(r, thr, s, 1, tau, None, None, 0.02, 0.002)
    np.testing.assert_allclose(a, 0.4 / s.max())
    n_set = 10
    win = np.lib.stride_tricks.sliding_window_view(s, n_set).min(axis=1).max()
    np.testing.assert_allclose(_amplitude(r, thr, s, n_set, tau, None, None, 0.02, 0.002),
                               0.4 / win)
    # a residual already at +0.3 on the pulse's side needs only the rest
    np.testing.assert_allclose(_amplitude(r + 0.3, thr, s, 1, tau, None, None, 0.02, 0.002),
                               0.1 / s.max())
    # a CUSUM at a low alarm level catches a smaller pulse than the threshold alone
    c = _amplitude(r, thr, s, 1, tau, 0.01, 0.3, 0.02, 0.002)
    assert np.all(c < 0.4 / s.max())


@pytest.mark.slow
def test_designed_detector_catches_what_it_says_by_the_pulse_end(r2, nominal):
    d = design_detector(r2, nominal, duration=0.3, t_set=0.02, t_reset=0.03)
    assert d.held_out == "logs" and d.false_alarms <= d.false_alarms_per_minute * \
        d.held_out_minutes + 1e-9
    assert any(c["options"] == d.options for c in d.candidates)
    assert "leave-one-log-out" in d.summary() and d.label() in d.summary()
    for j in r2.joint_names:
        assert 0 < d.min_detectable[j] <= d.min_detectable_90[j] < 5.0
    # pulses twice the held-out A90 on each joint, on a new trajectory: caught by their
    # end, on the right joint, nothing else raised
    a90 = [d.min_detectable_90[j] for j in r2.joint_names]
    log, sched = plant_log(7, pulses=[(1, 3.5, 2 * a90[1]), (0, 6.0, 2 * a90[0])])
    res = detect_log(r2, log, nominal=nominal, design=d, t_set=0.02, t_reset=0.03)
    assert res.auto_design is d and res.to_dict()["auto_design"]["chosen"] == d.label()
    s = score_detections(res.events, sched, log.t[0], log.t[-1], grace=0.3)
    assert s["false_alarms"] == 0, [e.named for e in res.events]
    for rec in s["faults"]:
        f = rec["fault"]
        assert rec["detected"] and f["start"] + rec["delay"] <= f["end"], rec
        assert rec["event"]["joints"] == f["joints"]


@pytest.mark.slow
def test_flags_are_kept_and_the_model_error_is_named(r2, nominal, tmp_path):
    from fditk.io import write_csv

    d = design_detector(r2, nominal, fixed={"gain": 20.0, "filter_gain": None,
                                            "compensate": False, "adaptive": False})
    o = d.options
    assert (o["gain"], o["filter_gain"], o["compensate"], o["adaptive"]) == (20.0, None,
                                                                             False, False)
    assert {c["options"]["gain"] for c in d.candidates} == {20.0}
    # a plant with much friction the model lacks: its error, not the noise, sets the
    # thresholds, and the command says how to fix it
    paths = []
    for s in (4, 5):
        lg, _ = plant_log(s, friction=3.0, noise_dq=5e-4)
        cols = {"t": lg.t}
        for i, j in enumerate(r2.joint_names):
            cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = lg.q[:, i], lg.dq[:, i], \
                lg.tau[:, i]
        paths.append(write_csv(tmp_path / f"n{s}.csv", cols))
    js = tmp_path / "out.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", paths[1], "--robot",
                        "planar_2r", "--nominal", paths[0], "--json", js],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(js.read_text())
    assert out["auto_design"]["chosen"] and out["bound"]["min_amplitude_50_whole_pulse"]
    assert set(out["auto_design"]["min_detectable_fault"]) == set(r2.joint_names)
    assert "detector designed on the nominal data (leave-one-block-out" in p.stdout
    assert "detectability bound" in p.stdout and ", bound " in p.stdout
    assert any(out["auto_design"]["model_error_dominates"].values())
    assert "set by the model's error" in p.stdout and "fditk diagnose" in p.stdout
    assert "--save-model model.toml" in p.stdout
    # --no-auto: the flags alone, as before
    js2 = tmp_path / "manual.json"
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", paths[1], "--robot",
                        "planar_2r", "--nominal", paths[0], "--no-auto", "--json", js2],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(js2.read_text())
    assert out["auto_design"] is None and out["gain"] == 50.0
    assert "detector designed" not in p.stdout


def _ripple(nv, seed, sd=0.02, tc=0.1, rate=500.0):
    """A torque disturbance ``(nv,)`` the model lacks: AR(1) noise of ``sd`` N m with
    correlation time ``tc`` s (its peak grows with the time watched, as a model's error)."""
    rng = np.random.default_rng(seed)
    a = np.exp(-1.0 / (tc * rate))
    state = np.zeros(nv)

    def f(k, t, q, dq):
        nonlocal state
        state = a * state + np.sqrt(1 - a * a) * sd * rng.standard_normal(nv)
        return state
    return f


@pytest.mark.slow
def test_short_nominal_logs_do_not_make_the_design_too_tight_for_a_long_log(r2):
    # an independent plant (tests/plants: Pinocchio's ABA under computed torque) with
    # friction and a colored torque disturbance the model lacks; the detector is designed on
    # three 3 s fault-free logs (6 s held out in all, after the start-ups) and must keep its
    # promise of <= 1 false alarm per minute on a fault-free minute of another trajectory
    # (counting the zero alarms of the short logs allowed designs that raised ~7 there)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from plants.computed_torque import ct_log

    kw = dict(friction={j: (0.05, 0.1) for j in r2.joint_names})
    short = [ct_log(r2, duration=3.0, seed=s, disturbance=_ripple(r2.nv, s), **kw)
             for s in (1, 2, 3)]
    d = design_detector(r2, short, duration=0.3)
    fr = d.to_dict()["false_alarm_rate"]
    assert fr["upper"] <= 1.0 and fr["blocks"] >= 10
    assert "extrapolated from the held-out tail" in d.why and "margin" in d.summary()
    long = ct_log(r2, duration=60.0, seed=9, disturbance=_ripple(r2.nv, 9), **kw)
    res = detect_log(r2, long, nominal=short, design=d)
    assert len(res.events) <= 1, [(e.start, e.named) for e in res.events]
