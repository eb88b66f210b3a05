"""The lecture's worked example: planar 2R robot, faults on both actuators, K = diag(50, 50)."""
import control
import numpy as np
import pytest

import fditk
from fditk.model.dynamics import SymbolicDynamics
from fditk_models import planar_2r as P

K = 50.0


@pytest.fixture(scope="module")
def robot():
    return fditk.load_robot("planar_2r")


def test_urdf_matches_lecture_model(robot):
    dyn = SymbolicDynamics(robot)
    fM, fg, fC, fb = (dyn.function(w) for w in ("M", "g", "C", "beta"))
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        M, c, g = P.lecture_dynamics(q, dq)
        np.testing.assert_allclose(np.array(fM(q)), M, atol=1e-12)
        np.testing.assert_allclose(np.array(fg(q)).ravel(), g, atol=1e-12)
        np.testing.assert_allclose(np.array(fC(q, dq)) @ dq, c, atol=1e-12)
        np.testing.assert_allclose(np.array(fb(q, dq)).ravel(), P.lecture_alpha(q, dq), atol=1e-12)


def _zoh_first_order(t, u, k):
    """Closed-form response of k/(s+k) to a piecewise-constant input."""
    sysd = control.c2d(control.tf([k], [1, k]), t[1] - t[0], "zoh")
    return control.forced_response(sysd, np.arange(t.size) * (t[1] - t[0]), u).outputs


@pytest.mark.parametrize("kind", ["total", "partial"])
def test_residual_reproduces_fault_through_first_order_filter(robot, kind):
    sim = P.lecture_fault_scenario(kind)
    # the documented Euler form, whatever the default: its known error is checked below
    gen = fditk.MomentumResidual(robot, K, method="euler")
    r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
    for i in range(2):
        tf = sim.tau_fault[:, i]
        assert np.abs(tf).max() > 1.0          # the fault is large (against the 2 % below)
        expect = _zoh_first_order(sim.t, tf, K)
        err = np.abs(r[:, i] - expect).max()
        assert err < 0.02 * np.abs(tf).max(), (i, err)
    # healthy stretch: only the Euler form's known error dt * |d(beta)/dt| / 2 ...
    healthy = sim.t < 11.9
    _, _, h = gen.ingredients_batch(sim.q, sim.dq, sim.tau)     # h = -beta here
    dt = sim.t[1] - sim.t[0]
    bound = 0.5 * dt * np.abs(np.diff(h[healthy], axis=0)).max(axis=0) / dt
    assert np.all(np.abs(r[healthy]).max(axis=0) < 1.1 * bound)
    assert np.all(np.abs(r[healthy]).max(axis=0) > 0.2 * bound)   # ... and it is that error
    # ... which the ZOH-aware trapezoidal form removes to second order
    rt = fditk.MomentumResidual(robot, K, method="trapezoid").run(sim.t, sim.q, sim.dq, sim.tau)
    assert np.abs(rt[healthy]).max() < 0.01 * bound.min()
    # sign convention: a lost actuator torque shows opposite to the command
    on1 = (sim.t > 15.5) & (sim.t < 20)
    assert np.corrcoef(r[on1, 0], sim.tau[on1, 0])[0, 1] < -0.9


@pytest.mark.parametrize("method", ["euler", "trapezoid"])
def test_bias_fault_step_closed_form(robot, method):
    """A constant bias F from t0 gives r = F (1 - exp(-K (t - t0))), with either method."""
    # open loop and frictionless: a bias much larger drives the arm into fast tumbling
    F = np.array([2.0, -1.0])
    sim = P.lecture_fault_scenario(bias=F, duration=21.0)
    r = fditk.MomentumResidual(robot, K, method=method).run(sim.t, sim.q, sim.dq, sim.tau)
    for i, (t0, t1) in enumerate([(15.0, 20.0), (12.0, 18.0)]):
        m = (sim.t >= t0) & (sim.t < t1)
        expect = F[i] * (1 - np.exp(-K * (sim.t[m] - t0)))
        assert np.abs(r[m, i] - expect).max() < 0.03 * abs(F[i])
        # after the end, decays
        m2 = (sim.t > t1 + 0.2) & (sim.t < t1 + 0.5)
        assert np.abs(r[m2, i]).max() < 0.01 * abs(F[i])


def _trapezoid_filter(t, u, k):
    """What the trapezoidal residual does to a fault: r_{k+1}(1 + k dt/2) = r_k(1 - k dt/2) + k dt u_k."""
    dt = t[1] - t[0]
    sysd = control.tf([k * dt], [1 + k * dt / 2, -(1 - k * dt / 2)], dt)
    return control.forced_response(sysd, np.arange(t.size) * dt, u).outputs


def test_decoupling(robot):
    """r1 ignores a fault on joint 2 and noise on channel 2; r2 likewise for channel 1."""
    gen = fditk.MomentumResidual(robot, K, method="trapezoid")
    for faulty, noisy in ((1, 0), (0, 1)):
        noise = [0.0, 0.0]
        noise[noisy] = 0.5
        sim = P.lecture_fault_scenario("total", torque_noise=noise, faulty=(faulty,), rng=faulty)
        r = gen.run(sim.t, sim.q, sim.dq, sim.tau)
        tf = sim.tau_fault
        assert np.abs(tf[:, faulty]).max() > 1.0
        assert np.abs(tf[:, noisy]).max() < 3.0           # only the noise on that channel
        for i in (0, 1):
            e = r[:, i] - _trapezoid_filter(sim.t, tf[:, i], K)
            assert np.abs(e).max() < 1e-3 * np.abs(tf).max(), (faulty, i, np.abs(e).max())
        # the healthy joint's residual is its own noise, filtered: nothing of the other fault
        window = (sim.t > 12.5) & (sim.t < 18)
        c = np.corrcoef(r[window, noisy], tf[window, faulty])[0, 1]
        assert abs(c) < 0.1


def test_lecture_scenario_is_open_loop():
    """The default scenario is the lecture's: the commanded torques are the same whatever
    the faults do (no feedback), and the feed-forward alone keeps a healthy arm on its
    motion; ``loop="pd"`` (the bundled demo log's) reacts to a fault."""
    kw = dict(duration=13.0, dt=2e-3)
    healthy = P.lecture_fault_scenario("none", **kw)
    faulty = P.lecture_fault_scenario("total", **kw)
    np.testing.assert_array_equal(faulty.tau, healthy.tau)
    assert np.abs(faulty.tau_fault).max() > 1.0
    q_ref, _, _ = P.reference_trajectory(healthy.t, "hanging")
    assert np.abs(healthy.q - q_ref).max() < 5e-3                 # rad, over 13 s
    assert np.abs(faulty.q - q_ref).max() > 0.1                   # the fault moves the arm
    pd_h = P.lecture_fault_scenario("none", loop="pd", **kw)
    pd_f = P.lecture_fault_scenario("total", loop="pd", **kw)
    assert np.abs(pd_f.tau - pd_h.tau).max() > 1.0                # feedback answers
    with pytest.raises(ValueError, match="no feedback"):
        P.lecture_fault_scenario(kp=5.0)
