"""Momentum residual: generated C, CasADi VM and independent references agree.

References: a per-sample Pinocchio loop that writes the recursion itself
(``conftest.pin_reference_residual``), the first-order filter response ``K/(s+K)``
in closed form, and scipy's ODE solver on Pinocchio's inverse dynamics.
"""
import json

import numpy as np
import pinocchio as pin
import pytest

import fditk
from fditk.residuals import ResidualResult, scan, scan_columns
from fditk.residuals.ftsensor import ForceSensorResidual
from fditk.residuals.momentum import MomentumResidual

from conftest import pin_reference_residual, random_log


@pytest.mark.parametrize("method", ["trapezoid", "euler"])
@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "so101", "planar_2r"])
def test_backends_agree_with_pinocchio(name, method):
    robot = fditk.load_robot(name)
    t, q, dq, tau = random_log(robot, n=300, seed=1)
    K = np.linspace(20.0, 80.0, robot.nv)
    ref = pin_reference_residual(robot, t, q, dq, tau, K, method)
    c = MomentumResidual(robot, K, method=method, backend="c")
    vm = MomentumResidual(robot, K, method=method, backend="casadi")
    assert c.backend == "c" and vm.backend == "casadi"
    rc, rv = c.run(t, q, dq, tau), vm.run(t, q, dq, tau)
    assert rc.shape == (300, robot.nv)
    assert np.abs(rc).max() > 0.1        # a real, non-trivial residual
    np.testing.assert_allclose(rc, ref, atol=1e-9, rtol=0)
    np.testing.assert_allclose(rv, ref, atol=1e-9, rtol=0)


def test_default_method_is_trapezoid():
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=100, seed=5)
    gen = MomentumResidual(robot, 40.0)
    assert gen.method == "trapezoid" and gen.online().method == "trapezoid"
    r = gen.run(t, q, dq, tau)
    np.testing.assert_allclose(r, pin_reference_residual(robot, t, q, dq, tau, 40.0, "trapezoid"),
                               atol=1e-9)
    # and the two methods differ on this log (the test above can tell them apart)
    assert np.abs(r - pin_reference_residual(robot, t, q, dq, tau, 40.0, "euler")).max() > 1e-3


@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_online_equals_run(method, backend):
    """Irregular time steps; both methods; a restart from s0 equals run(s0=...)."""
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = random_log(robot, n=200, seed=2)
    assert np.ptp(np.diff(t)) > 1e-3        # irregular steps
    gen = MomentumResidual(robot, np.linspace(10, 60, 6), method=method, backend=backend)
    assert gen.backend == backend
    r = gen.run(t, q, dq, tau)
    np.testing.assert_allclose(r, pin_reference_residual(robot, t, q, dq, tau, gen.K, method),
                               atol=1e-9)
    online = gen.online()
    ro = np.array([online.step(t[k], q[k], dq[k], tau[k]).copy() for k in range(len(t))])
    np.testing.assert_allclose(ro, r, atol=1e-12, rtol=0)
    # restart in the middle of the log from a given integrator state
    s0 = np.linspace(-1.0, 1.0, 6)
    online.reset(s0)
    ro = np.array([online.step(t[k], q[k], dq[k], tau[k]).copy() for k in range(50, 120)])
    np.testing.assert_allclose(ro, gen.run(t[50:120], q[50:120], dq[50:120], tau[50:120], s0=s0),
                               atol=1e-12, rtol=0)
    online.reset()
    assert np.all(online.step(0.0, q[5], dq[5], tau[5]) == 0.0)
    with pytest.raises(ValueError, match="t must increase"):
        online.step(-1.0, q[5], dq[5], tau[5])


@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_step_is_the_same_in_numpy_casadi_and_c(method):
    """One update: the NumPy form, the CasADi SX step (VM) and its generated C agree,
    and a start (started = 0, dt = 0) gives r = 0."""
    import casadi as ca

    from fditk.residuals.recursion import METHODS, update

    robot = fditk.load_robot("panda")
    vm = MomentumResidual(robot, backend="casadi")
    c = MomentumResidual(robot, backend="c")
    f_vm, f_c = vm.step_function, ca.external(c.step_function.name(), str(c.library))
    rng = np.random.default_rng(11)
    theta = METHODS[method]
    for _ in range(5):
        q, dq = robot.random_state(rng)
        tau, s, u, K = (rng.normal(size=7), rng.normal(size=7), rng.normal(size=7),
                        rng.uniform(5, 80, 7))
        dt = rng.uniform(1e-4, 5e-3)
        p, a, h = (np.array(x).ravel() for x in vm.ingredients(q, dq, tau))
        ref = update(s, u, p, a, h, dt, K, theta)
        for f in (f_vm, f_c):
            out = [np.array(x).ravel() for x in f(q, dq, tau, s, u, dt, K, theta, 1.0)]
            for x, y in zip(out, ref):
                np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-12)
            r0 = np.array(f(q, dq, tau, s, u, 0.0, K, theta, 0.0)[0]).ravel()
            assert np.all(r0 == 0.0)


def test_euler_discrete_form_by_hand():
    """r_k = K (p_k - s_k), s_{k+1} = s_k + dt_k (tau_k - beta_k + r_k), s_0 = p_0."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=50, seed=3)
    gen = MomentumResidual(robot, 50.0, method="euler")
    p, a, _ = gen.ingredients_batch(q, dq, tau)
    K = 50.0
    s = p[0].copy()
    r = np.zeros_like(p)
    for k in range(len(t)):
        r[k] = K * (p[k] - s)
        if k + 1 < len(t):
            s = s + (t[k + 1] - t[k]) * (a[k] + r[k])
    np.testing.assert_allclose(gen.run(t, q, dq, tau), r, atol=1e-10)
    assert np.all(r[0] == 0)


def _filter_error(robot, gen_kwargs, dt, T, q_of, tau_ext_of, r_exact_of):
    """max |r - r_exact| for a motion q(t) driven by tau_ext alone (tau_cmd = 0)."""
    t = np.arange(0.0, T + dt / 2, dt)
    q, dq = q_of(t)
    tau = np.zeros_like(q)
    gen = MomentumResidual(robot, **gen_kwargs)
    r = gen.run(t, q, dq, tau)
    online = gen.online()
    ro = np.array([online.step(t[k], q[k], dq[k], tau[k]).copy() for k in range(len(t))])
    np.testing.assert_allclose(ro, r, atol=1e-12, rtol=0)
    return np.abs(r - r_exact_of(t)).max()


def test_closed_form_filter_response_orders():
    """1-DoF joint on a vertical axis (no gravity): tau_ext = A cos(w t) exactly, so the
    exact residual is K/(s+K) applied to it in closed form; the trapezoid error falls
    as dt^2, the Euler error as dt (batch and online)."""
    robot = fditk.load_robot("ur5", lock=[j for j in fditk.load_robot("ur5").joint_names
                                          if j != "shoulder_pan_joint"])
    assert robot.nv == 1
    d = robot.model.createData()
    I = float(pin.crba(robot.model, d, robot.configuration(np.zeros(1)))[0, 0])
    assert np.all(pin.computeGeneralizedGravity(robot.model, d, robot.configuration([0.7])) == 0)
    A, w, K = 3.0, 7.0, 20.0
    B = A / (I * w ** 2)                               # I qdd = A cos(w t)

    def q_of(t):
        return (0.3 + B * (1 - np.cos(w * t)))[:, None], (B * w * np.sin(w * t))[:, None]

    def r_exact(t):
        return (A * K / (K ** 2 + w ** 2) * (K * np.cos(w * t) + w * np.sin(w * t)
                                               - K * np.exp(-K * t)))[:, None]

    for method, order in (("trapezoid", 2), ("euler", 1)):
        e = [_filter_error(robot, {"gain": K, "method": method}, dt, 1.0, q_of, None, r_exact)
             for dt in (2e-3, 1e-3, 5e-4)]
        assert e[0] < 0.05 * A
        ratios = [e[0] / e[1], e[1] / e[2]]
        np.testing.assert_allclose(ratios, 2.0 ** order, rtol=0.1)


def test_orders_on_2r_with_gravity_against_scipy():
    """Planar 2R in gravity, tau_cmd = 0 and a smooth motion: tau_ext(t) = rnea(q, dq, ddq)
    (Pinocchio); the exact residual integrates dr/dt = K (tau_ext - r) with scipy."""
    from scipy.integrate import solve_ivp

    robot = fditk.load_robot("planar_2r")
    m, d = robot.model, robot.model.createData()
    c, amp, w = np.array([-1.2, 0.4]), np.array([0.5, 0.8]), np.array([2.0, 3.0])
    K = np.array([30.0, 15.0])

    def state(t):
        t = np.atleast_1d(t)[:, None]
        return (c + amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w ** 2 * np.sin(w * t))

    def tau_ext(t):
        q, dq, ddq = state(t)
        return pin.rnea(m, d, q[0], dq[0], ddq[0])

    sol = solve_ivp(lambda t, r: K * (tau_ext(t) - r), (0.0, 1.0), np.zeros(2), rtol=1e-11,
                    atol=1e-12, dense_output=True, method="DOP853")

    def q_of(t):
        q, dq, _ = state(t)
        return q, dq

    for method, order in (("trapezoid", 2), ("euler", 1)):
        e = [_filter_error(robot, {"gain": K, "method": method}, dt, 1.0, q_of, None,
                           lambda t: sol.sol(t).T) for dt in (2e-3, 1e-3, 5e-4)]
        np.testing.assert_allclose([e[0] / e[1], e[1] / e[2]], 2.0 ** order, rtol=0.15)


def test_external_torque_is_reconstructed_with_sign():
    """tau_true = tau_cmd + tau_ext gives r -> tau_ext (positive sign convention)."""
    robot = fditk.load_robot("planar_2r")
    t = np.arange(0, 2.0, 1e-3)
    ext = np.zeros((t.size, 2))
    ext[t >= 0.5, 1] = 2.0
    sim = fditk.simulate(robot, t, q0=[-1.2, 0.3], dq0=[0, 0], q_ref=np.tile([-1.2, 0.3], (t.size, 1)),
                         kp=200.0, kd=30.0, tau_ext=ext)
    r = MomentumResidual(robot, 50.0).run(sim.t, sim.q, sim.dq, sim.tau)
    late = t > 1.0
    assert np.abs(r[late, 1] - 2.0).max() < 0.02
    assert np.abs(r[late, 0]).max() < 0.02


def test_effects_enter_the_residual():
    """A plant with viscous friction leaves r = -fv dq; the model with the effect removes it."""
    robot = fditk.load_robot("planar_2r")
    plant = robot.with_effects(fditk.ViscousFriction("joint1", fv=1.5),
                               fditk.Armature("joint2", inertia=0.05))
    t = np.arange(0, 3.0, 1e-3)
    qr = np.column_stack([-1.2 + 0.5 * np.sin(2 * t), 0.4 * np.sin(3 * t)])
    dqr = np.column_stack([np.cos(2 * t), 1.2 * np.cos(3 * t)])
    sim = fditk.simulate(plant, t, q_ref=qr, dq_ref=dqr, kp=300.0, kd=30.0)
    r_nom = MomentumResidual(robot, 100.0).run(t, sim.q, sim.dq, sim.tau)
    r_fit = MomentumResidual(plant, 100.0, method="trapezoid").run(t, sim.q, sim.dq, sim.tau)
    late = t > 0.5
    corr = np.corrcoef(r_nom[late, 0], -1.5 * sim.dq[late, 0])[0, 1]
    assert corr > 0.99
    assert np.abs(r_fit[late]).max() < 1e-3 * np.abs(r_nom[late]).max()


def test_scan_forms_agree_with_the_test_recursion():
    """scan and scan_columns on Pinocchio ingredients equal the test's own recursion."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=150, seed=8)
    m, d = robot.model, robot.model.createData()
    Ms = [pin.crba(m, d, q[k]) for k in range(len(t))]
    p = np.array([(np.triu(M) + np.triu(M, 1).T) @ dq[k] for k, M in enumerate(Ms)])
    beta = np.array([pin.computeGeneralizedGravity(m, d, q[k])
                     - pin.computeCoriolisMatrix(m, d, q[k], dq[k]).T @ dq[k]
                     for k in range(len(t))])
    K = np.array([25.0, 60.0])
    for method in ("trapezoid", "euler"):
        ref = pin_reference_residual(robot, t, q, dq, tau, K, method)
        np.testing.assert_allclose(scan(t, p, tau - beta, K, method, h=-beta), ref, atol=1e-9)
        np.testing.assert_allclose(scan_columns(t, p, tau - beta, -beta, K, method), ref,
                                   atol=1e-9)
    with pytest.raises(ValueError, match="needs h"):
        scan(t, p, tau - beta, K, "trapezoid")
    with pytest.raises(ValueError, match="method must be one of"):
        scan(t, p, tau - beta, K, "rk4", h=-beta)


def test_force_sensor_residual_backends_and_reference():
    """With F_m = 0 the force-aware r_M is the momentum residual; C and VM agree."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=120, seed=6)
    F = np.random.default_rng(0).normal(size=(len(t), 2))
    frame = robot.model.frames[-1].name
    out = {}
    for backend in ("c", "casadi"):
        ft = ForceSensorResidual(robot, frame, gain=35.0, backend=backend)
        assert ft.method == "trapezoid" and np.all(ft.gain == 35.0)
        out[backend] = ft.run(t, q, dq, tau, F)
        assert ft.backend == backend
        rM0, _ = ft.run(t, q, dq, tau, np.zeros_like(F))
        np.testing.assert_allclose(rM0, pin_reference_residual(robot, t, q, dq, tau, 35.0),
                                   atol=1e-9)
    for a, b in zip(out["c"], out["casadi"]):
        np.testing.assert_allclose(a, b, atol=1e-10, rtol=0)
    with pytest.raises(ValueError, match="backend must be one of"):
        ForceSensorResidual(robot, frame, backend="gpu")


def test_bad_input_errors():
    robot = fditk.load_robot("ur5")
    gen = MomentumResidual(robot)
    t, q, dq, tau = random_log(robot, n=20)
    with pytest.raises(ValueError, match="strictly increasing; sample 3"):
        tt = t.copy()
        tt[3] = tt[2]
        gen.run(tt, q, dq, tau)
    with pytest.raises(ValueError, match="dq has 5 columns"):
        gen.run(t, q, dq[:, :5], tau)
    with pytest.raises(ValueError, match="tau has a non-finite value at sample 4, column 2"):
        bad = tau.copy()
        bad[4, 2] = np.nan
        gen.run(t, q, dq, bad)
    with pytest.raises(ValueError, match="s0 has 2 columns"):
        gen.run(t, q, dq, tau, s0=[1.0, 2.0])
    with pytest.raises(ValueError, match="gain must be positive"):
        MomentumResidual(robot, -1.0)
    with pytest.raises(ValueError, match="method must be"):
        MomentumResidual(robot, method="rk4")
    with pytest.raises(ValueError, match="backend must be"):
        MomentumResidual(robot, backend="fortran")


def test_control_system():
    import control

    gen = MomentumResidual(fditk.load_robot("planar_2r"), [50.0, 20.0])
    sys = gen.as_control_system()
    assert sys.ninputs == 2 and sys.noutputs == 2
    np.testing.assert_allclose(sorted(np.real(control.poles(sys))), [-50.0, -20.0])
    np.testing.assert_allclose(control.dcgain(sys), np.eye(2), atol=1e-12)
    t = np.linspace(0, 0.3, 301)
    y = control.step_response(sys[1, 1], t).outputs
    np.testing.assert_allclose(y, 1 - np.exp(-20.0 * t), atol=1e-6)


def test_residual_result_summary_json_plot(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=50)
    gen = MomentumResidual(robot, 30.0, method="euler")
    res = gen.residual(t, q, dq, tau)
    assert res.method == "euler" and np.all(res.gain == 30.0)
    d = res.to_dict()
    assert d["method"] == "euler" and d["gain"] == 30.0 and d["samples"] == 50
    assert d["robot"] == "planar_2r" and d["backend"] == gen.backend
    assert d["residual_rms"]["joint2"] == pytest.approx(np.sqrt(np.mean(res.r[:, 1] ** 2)))
    assert d["residual_peak"]["joint1"] == pytest.approx(np.abs(res.r[:, 0]).max())
    json.dumps(d, allow_nan=False)
    text = res.summary()
    assert "method euler" in text and "joint2" in text and f"{d['residual_rms']['joint2']:.4f}" in text
    lines = res.plot()
    assert len(lines) == 2 and set(res.rms) == {"joint1", "joint2"}
    np.testing.assert_array_equal(lines[1].get_ydata(), res.r[:, 1])
    assert len(res.plot(joints=["joint2"])) == 1
    # a diverged residual still gives strict JSON
    bad = ResidualResult(t, np.full((50, 2), np.inf), ["a", "b"], [1.0, 2.0], "trapezoid")
    d = bad.to_dict()
    assert d["residual_rms"] == {"a": None, "b": None} and d["gain"] == [1.0, 2.0]
    json.dumps(d, allow_nan=False)
    from fditk.residuals import residual_report
    page = residual_report(res, tmp_path / "rep", "test")
    assert "data:image/png;base64," in page.read_text() and (tmp_path / "rep" / "residuals.png").is_file()
