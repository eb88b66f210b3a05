"""Momentum residual: generated C, CasADi VM and a Pinocchio/NumPy reference agree."""

import numpy as np
import pytest

import fditk
from fditk.residuals.momentum import MomentumResidual

from conftest import pin_reference_residual, random_log


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "so101", "planar_2r"])
def test_backends_agree_with_pinocchio(name):
    robot = fditk.load_robot(name)
    t, q, dq, tau = random_log(robot, n=300, seed=1)
    K = np.linspace(20.0, 80.0, robot.nv)
    ref = pin_reference_residual(robot, t, q, dq, tau, K)
    c = MomentumResidual(robot, K, backend="c")
    vm = MomentumResidual(robot, K, backend="casadi")
    assert c.backend == "c" and vm.backend == "casadi"
    rc, rv = c.run(t, q, dq, tau), vm.run(t, q, dq, tau)
    assert rc.shape == (300, robot.nv)
    assert np.abs(rc).max() > 0.1        # a real, non-trivial residual
    np.testing.assert_allclose(rc, ref, atol=1e-9, rtol=0)
    np.testing.assert_allclose(rv, ref, atol=1e-9, rtol=0)


@pytest.mark.parametrize("method", ["euler", "trapezoid"])
def test_online_equals_batch(method):
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = random_log(robot, n=200, seed=2)
    gen = MomentumResidual(robot, 30.0, method=method)
    r = gen.run(t, q, dq, tau)
    ref = pin_reference_residual(robot, t, q, dq, tau, 30.0, method)
    np.testing.assert_allclose(r, ref, atol=1e-9)
    if method == "euler":
        online = gen.online()
        ro = np.array([online.step(t[k], q[k], dq[k], tau[k]).copy() for k in range(len(t))])
        np.testing.assert_allclose(ro, r, atol=1e-12)
        online.reset()
        assert np.all(online.step(0.0, q[5], dq[5], tau[5]) == 0.0)
        with pytest.raises(ValueError, match="t must increase"):
            online.step(-1.0, q[5], dq[5], tau[5])


def test_default_discrete_form_by_hand():
    """r_k = K (p_k - s_k), s_{k+1} = s_k + dt_k (tau_k - beta_k + r_k), s_0 = p_0."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=50, seed=3)
    gen = MomentumResidual(robot, 50.0)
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
    with pytest.raises(ValueError, match="gain must be positive"):
        MomentumResidual(robot, -1.0)
    with pytest.raises(ValueError, match="method must be"):
        MomentumResidual(robot, method="rk4")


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


def test_residual_result_plot():
    import matplotlib
    matplotlib.use("Agg")
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=50)
    res = MomentumResidual(robot).residual(t, q, dq, tau)
    lines = res.plot()
    assert len(lines) == 2 and set(res.rms) == {"joint1", "joint2"}
