"""Issue 15: residual design from the noise, the second-order observer, thresholds that follow
the model's error, CUSUM, two-level hysteresis, several nominal logs, the start-up, contact
candidates with the force's spread; issue 20 item 4; issue 21's detection picture.

Anchors: closed-form filter responses (first/second-order step responses, the CUSUM's
``h / (A - nu)``), white noise of known size, and plants simulated by
:func:`fditk_models.faults.fault_log` (``fditk.simulate``: RK4 on the CasADi dynamics, which
``tests/test_dynamics.py`` checks against Pinocchio) with measurement noise; the residual
under test runs in its own generated C.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

import fditk
from fditk.fdi import detect_log, hysteresis
from fditk.fdi.adaptive import fit_envelope, spike_filter
from fditk.fdi.observer_design import design_observer, estimate_noise, minimum_detectable_fault, step_rise
from fditk.fdi.sequential import calibrate_cusum, cusum
from fditk.residuals.filtered import FilteredMomentumResidual, lowpass


@pytest.fixture(scope="module")
def r2():
    return fditk.load_robot("planar_2r")


def test_second_stage_matches_the_closed_form_second_order_step():
    # r = first-order step response of K1; the second stage must give the second-order one
    t = np.linspace(0, 1.0, 1001)
    for K1, K2 in ((20.0, 10.0), (15.0, 15.0)):
        r = (1 - np.exp(-K1 * t))[:, None]
        rf = lowpass(t, r, K2)[:, 0]
        # exact for piecewise-linear input: the error is the input's curvature, O(dt^2)
        assert np.max(np.abs(rf - step_rise(t, K1, K2))) < 2e-4
        assert np.max(np.abs(rf - step_rise(t, K1, K2))) > 0     # not the same code
    # the closed form itself: second-order step response solves the ODEs (Euler, fine step)
    dt, K1, K2 = 1e-5, 20.0, 10.0
    y1 = y2 = 0.0
    for _ in range(int(0.3 / dt)):
        y1, y2 = y1 + dt * K1 * (1 - y1), y2 + dt * K2 * (y1 - y2)
    assert abs(y2 - step_rise(0.3, K1, K2)) < 1e-4


def test_filtered_observer_batch_online_and_generated_c_agree(r2):
    from conftest import random_log

    t, q, dq, tau = random_log(r2, n=300)
    gen = FilteredMomentumResidual(r2, 30.0, 12.0)
    rf = gen.run(t, q, dq, tau)
    r = gen.residual.run(t, q, dq, tau)
    np.testing.assert_allclose(rf, lowpass(t, r, 12.0), atol=1e-10)       # NumPy reference
    on = gen.online()
    ro = np.array([on.step(t[k], q[k], dq[k], tau[k]) for k in range(len(t))])
    np.testing.assert_allclose(ro, rf, atol=1e-9)
    vm = FilteredMomentumResidual(r2, 30.0, 12.0, backend="casadi")
    np.testing.assert_allclose(vm.run(t, q, dq, tau), rf, atol=1e-9)


def test_noise_estimate_recovers_white_noise():
    rng = np.random.default_rng(3)
    t = np.arange(5000) * 2e-3
    smooth = np.column_stack([np.sin(2 * t), 0.3 * np.cos(5 * t)])
    log = type("L", (), {})()
    log.q = smooth + 1e-4 * rng.standard_normal(smooth.shape)
    log.dq = smooth + np.array([0.02, 0.05]) * rng.standard_normal(smooth.shape)
    log.tau = smooth + 0.01 * rng.standard_normal(smooth.shape)
    s = estimate_noise([log], ["a", "b"])
    assert s["q"]["a"] == pytest.approx(1e-4, rel=0.1)
    assert s["dq"]["b"] == pytest.approx(0.05, rel=0.1)
    assert s["tau"]["a"] == pytest.approx(0.01, rel=0.1)


def test_minimum_detectable_fault_is_threshold_over_rise():
    assert minimum_detectable_fault(0.1, 0.22, 0.02, 10.0) == pytest.approx(
        0.1 / (1 - np.exp(-2.0)))
    assert np.isinf(minimum_detectable_fault(0.1, 0.01, 0.02, 10.0))


def test_envelope_covers_and_recovers_the_terms():
    rng = np.random.default_rng(0)
    F = np.abs(rng.normal(size=(800, 3)))
    y = (0.1 + 0.5 * F[:, 0]) * rng.uniform(0.2, 1.0, 800)
    c = fit_envelope(y, F)
    env = c[0] + F @ c[1:]
    assert np.all(env >= y - 1e-9)
    assert c[0] == pytest.approx(0.1, rel=0.2) and c[1] == pytest.approx(0.5, rel=0.2)
    assert c[2] < 0.05 and c[3] < 0.05


def test_spike_filter_removes_single_samples_and_keeps_steps():
    x = np.zeros((50, 1))
    x[10] = 9.0
    x[30:] = 1.0
    y = spike_filter(x, 5)
    assert y[10, 0] == 0.0 and y[-1, 0] == 1.0 and y[32, 0] == 1.0 and y[31, 0] == 0.0


def test_cusum_catches_a_step_below_the_threshold_after_h_over_excess():
    t = np.arange(4000) * 1e-3
    x = np.zeros((4000, 1))
    x[1000:] = 0.6                                # 0.6 threshold units: no crossing
    nu, h = 0.2, 0.1
    g = cusum(t, x, nu)
    k = int(np.argmax(g[:, 0] > h))
    # g grows by (x - nu) per second once the step is in: h / (0.6 - nu) = 0.25 s
    assert t[k] - 1.0 == pytest.approx(h / (0.6 - nu), abs=2e-3)
    noise = np.random.default_rng(1).normal(0, 0.3, (4000, 1))
    hs = calibrate_cusum(t, noise, nu=nu, margin=1.5)
    assert np.all(cusum(t, noise, nu) <= hs)


def test_two_level_hysteresis_clears_only_below_the_reset_level():
    t = np.arange(12) * 0.01
    a = np.array([0, 1, 1, 1, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 0.1, 0.1])
    st1, _ = hysteresis(t, a > 0.9, 0.01, 0.02)
    st2, _ = hysteresis(t, a > 0.9, 0.01, 0.02, below=a < 0.2)
    assert st1[2] and not st1[6]                   # one level: clears in the 0.5 stretch
    assert st2[6] and st2[8] and not st2[9]        # two levels: only below 0.2, after 0.02 s


@pytest.fixture(scope="module")
def arm_logs():
    """A 6-joint arm (UR5) simulated by ``fault_log``; the monitoring model has link
    masses off by 15 % (CAD), no friction; the plant has viscous friction."""
    from fditk.model.effects import ViscousFriction
    from fditk_models.faults import fault_log

    true = fditk.load_robot("ur5")
    plant = true.with_effects(*[ViscousFriction(j, fv=0.5) for j in true.joint_names])
    slow, _ = fault_log(plant, [], duration=4.0, rate=500.0, rng=11, amplitude=0.3)
    fast, _ = fault_log(plant, [], duration=4.0, rate=500.0, rng=12, amplitude=0.6)
    link = "forearm_link"
    hit, sched = fault_log(plant, [{"type": "collision", "link": link, "start": 2.0,
                                    "end": 2.4, "value": [0.0, 0.0, 60.0]}],
                           duration=4.0, rate=500.0, rng=13, amplitude=0.3)
    return true, slow, fast, hit, sched


@pytest.mark.slow
def test_adaptive_thresholds_transfer_to_a_faster_trajectory(arm_logs):
    robot, slow, fast, _, _ = arm_logs
    opts = dict(gain=20.0, margin=1.2, spike_window=5)
    plain = detect_log(robot, fast, nominal=[slow], **opts)
    adapt = detect_log(robot, fast, nominal=[slow], adaptive=True, **opts)
    # the model's unmodelled friction grows with |dq|: a constant set on a slow run
    # false-alarms on a fast one, the adaptive one much less
    assert len(adapt.events) < len(plain.events)
    made = adapt.to_dict()["thresholds_made_of"]
    assert all("adaptive" in m for m in made.values())
    assert any(max(m["adaptive"]["coefficients"][1:]) > 0 for m in made.values())
    # start-up: nothing declared in the first 5/K s
    assert all(e.start >= adapt.thresholds.startup for e in adapt.events)


@pytest.mark.slow
def test_collision_ranked_with_force_spread(arm_logs):
    robot, slow, _, hit, sched = arm_logs
    res = detect_log(robot, hit, nominal=slow, gain=20.0, margin=1.5, spike_window=5,
                     adaptive=True)
    coll = [e for e in res.events if e.kind == "collision" and 2.0 <= e.detected <= 2.4]
    assert coll, [e.to_dict() for e in res.events]
    e = coll[0]
    assert e.candidates and e.candidates[0]["explains"]
    assert sched[0]["link"] == e.link or sched[0]["link"] in e.alternatives
    assert e.force_sd is not None and len(e.force_sd) == 3
    # the force is the simulated one within its spread (plus the model's error)
    assert abs(e.force[2] - 60.0) < 3 * e.force_sd[2] + 15.0
    d = e.to_dict()
    assert {"candidates", "alternatives", "link_text", "force_sd", "via"} <= set(d)


@pytest.mark.slow
def test_design_picks_the_gain_that_minimises_the_minimum_detectable_fault(arm_logs):
    robot, slow, fast, _, _ = arm_logs
    d = design_observer(robot, [slow], duration=0.3, gains=(5.0, 20.0, 80.0),
                        filter_gains=(None, 20.0))
    for i, j in enumerate(robot.joint_names):
        same = [c for c in d.candidates if c["filter_gain"] == (None if d.filter_gain is None
                                                                else d.filter_gain[0])]
        assert d.min_detectable[j] == pytest.approx(min(c["min_detectable"][j] for c in same))
    assert "criterion" in d.to_dict() and "minimum detectable fault" in d.summary()


@pytest.mark.slow
def test_cli_several_nominal_logs_and_the_new_json_fields(arm_logs, tmp_path):
    robot, slow, fast, hit, _ = arm_logs
    from fditk.io import write_csv

    paths = []
    for name, log in (("slow", slow), ("fast", fast), ("hit", hit)):
        cols = {"t": log.t}
        for i, j in enumerate(robot.joint_names):
            cols[f"q_{j}"], cols[f"dq_{j}"], cols[f"tau_{j}"] = (log.q[:, i], log.dq[:, i],
                                                                  log.tau[:, i])
        p = tmp_path / f"{name}.csv"
        write_csv(p, cols)
        paths.append(p)
    out = tmp_path / "ev.json"
    rep = tmp_path / "rep"
    proc = subprocess.run([sys.executable, "-m", "fditk.cli", "detect", paths[2], "--robot",
                           "ur5", "--nominal", paths[0], paths[1], "--adaptive", "--cusum",
                           "--spike-window", "5", "--filter-gain", "40", "--gain", "20",
                           "--reset-ratio", "0.5", "--json", out, "--report", rep],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    js = json.loads(out.read_text())
    for key in ("thresholds", "events", "thresholds_made_of", "t_set", "gain", "nominal"):
        assert key in js                                  # the old layout is kept
    assert js["residual_filtered"] and js["cusum"]["h"] and js["reset_ratio"] == 0.5
    assert len(js["nominal_logs"]) == 2
    assert "adaptive threshold" in proc.stdout and "CUSUM" in proc.stdout
    assert (rep / "detection.png").is_file()


def test_design_refuses_observers_whose_start_up_the_logs_cannot_hold(r2):
    from types import SimpleNamespace

    from conftest import random_log

    from fditk.errors import DetectionError

    t, q, dq, tau = random_log(r2, n=200)           # ~0.25 s of data
    log = SimpleNamespace(t=t, q=q, dq=dq, tau=tau)
    with pytest.raises(DetectionError, match="start-up 5/K"):
        design_observer(r2, [log], gains=(2.0,), filter_gains=(None,))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::fditk.errors.NominalDataWarning")
def test_learned_model_error_transfers_to_another_trajectory(arm_logs):
    """The model lacks the plant's friction: learned on one run, the error predicted on a
    faster run (another trajectory) takes most of the residual away."""
    from fditk.fdi.compensation import ModelErrorCompensator

    robot, slow, fast, _, _ = arm_logs
    gen = fditk.MomentumResidual(robot, 20.0)
    comp = ModelErrorCompensator(robot, 20.0)
    keep = slow.t > 0.25
    comp.fit([(comp.regressors(slow.t, slow.q, slow.dq, slow.tau),
               gen.run(slow.t, slow.q, slow.dq, slow.tau), keep)])
    r = gen.run(fast.t, fast.q, fast.dq, fast.tau)
    rc = r - comp.predict(comp.regressors(fast.t, fast.q, fast.dq, fast.tau))
    m = fast.t > 0.25
    # the velocity noise averaged out (5 1/s): what is left is the model's error
    before = np.sqrt(np.mean(lowpass(fast.t, r, 5.0)[m] ** 2, axis=0))
    after = np.sqrt(np.mean(lowpass(fast.t, rc, 5.0)[m] ** 2, axis=0))
    assert np.all(after < 0.5 * before), (before, after)
    res = detect_log(robot, fast, nominal=[slow], gain=20.0, compensate=True, margin=1.5)
    assert res.to_dict()["compensated"] and res.model_error is not None


@pytest.mark.slow
def test_detection_picture_has_title_thresholds_faults_and_events(r2, tmp_path):
    """Issue 21: the detection figure shows its thresholds (moving with adaptive ones), the
    reset level, the known fault windows and the events as spans."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    from fditk.fdi import detection_report
    from fditk_models.faults import fault_log

    sim, sched = fault_log(r2, [{"type": "bias", "joint": "joint1", "start": 2.0, "end": 2.5,
                                 "value": 3.0}], duration=3.0, rate=500.0, rng=5)
    res = detect_log(r2, sim, nominal_until=1.5, gain=50.0, adaptive=True, reset_ratio=0.5,
                     spike_window=3)
    assert [e.joints for e in res.events] == [["joint1"]]
    assert 2.0 <= res.events[0].detected <= 2.1
    fig, axes = plt.subplots(2, 1)
    artists = res.plot(list(axes), faults=sched)
    title = axes[0].get_title()
    assert "1 event" in title and "reset level" in title and "known faults" in title
    texts = [x.get_text() for x in axes[0].texts]
    assert any("threshold" in x and "adaptive" in x for x in texts)
    spans = [a for a in artists if isinstance(a, (Polygon, Rectangle))]
    assert len(spans) == 2                   # the fault window and the event, on joint1
    # dashed thresholds follow the log (one point per sample), dotted reset levels too
    lines = [a for a in artists if hasattr(a, "get_linestyle") and hasattr(a, "get_xdata")]
    assert sum(a.get_linestyle() == "--" and len(a.get_xdata()) == len(sim.t)
               for a in lines) == 4
    assert sum(a.get_linestyle() == ":" for a in lines) == 4
    plt.close(fig)
    html = detection_report(res, tmp_path / "rep", faults=sched).read_text()
    assert "force sd" in html and (tmp_path / "rep" / "detection.png").is_file()


def test_blocked_lowpass_is_the_step_recursion():
    from fditk.residuals.filtered import _lowpass_steps

    rng = np.random.default_rng(3)
    for n, g in ((3000, [5.0, 10.0]), (4000, [80.0, 400.0]), (7, [1e4, 2.0]), (1, [3.0, 3.0])):
        t = np.cumsum(rng.uniform(0.001, 0.003, n))          # not uniform
        x = rng.normal(size=(n, 2)) + np.linspace(0.0, 50.0, n)[:, None]
        ref = _lowpass_steps(t, x, g)
        np.testing.assert_allclose(lowpass(t, x, g), ref, rtol=1e-11, atol=1e-11)
    # the closed form: x ramps 0 -> 1 over the first interval (first-order hold), then holds
    t = np.linspace(0.0, 2.0, 2001)
    x = np.ones((t.size, 1))
    x[0] = 0.0
    y = lowpass(t, x, 7.0)[:, 0]
    dt = t[1]
    assert np.all(np.abs(y[1:] - (1 - (1 - np.exp(-7.0 * dt)) / (7.0 * dt)
                                  * np.exp(-7.0 * (t[1:] - dt)))) < 1e-12)
