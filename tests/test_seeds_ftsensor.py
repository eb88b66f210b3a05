"""F/T-sensor faults in the sensor's own frame (the lecture's end-effector-frame Jacobian).

A wrist sensor's bias is constant in its own axes.  The plant here is the lecture's 2R arm
integrated with Pinocchio's ABA, pushed by a real constant world force at the tip that
the sensor measures (with the bias) in the tip frame; the residuals are fditk's.
"""
import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import fditk
from fditk.errors import ResidualInputError
from fditk.fdi import LECTURE_2R_SIGNATURES, signatures_from_gains
from fditk_models import planar_2r as P
from fditk_models import model_path

K = 50.0
DT = 1e-3
F_WORLD = np.array([1.5, 0.0, -2.0])        # N, a steady push on the tip (world axes)
BIAS_X, BIAS_Z = 0.8, -0.6                  # N, sensor-frame biases (f_F = F_true - F_read)
WX, WZ = (1.5, 3.0), (4.0, 5.5)             # s


@pytest.fixture(scope="module")
def robot():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def arm():
    """Both joints moving (q2 a sinusoid of amplitude pi/8 away from 0, as in the lecture);
    PD + gravity compensation from pin.rnea; the tip force enters as J^T F (pin's
    LOCAL_WORLD_ALIGNED frame Jacobian); RK4 on pin.aba, torque held over each sample."""
    model = pin.buildModelFromUrdf(model_path("planar_2r.urdf"))
    data = model.createData()
    tip = model.getFrameId("tip")
    t = np.arange(0.0, 6.0 + DT / 2, DT)
    qr = np.column_stack([-1.0 + 0.4 * np.sin(0.7 * t), 1.0 + np.pi / 8 * np.sin(1.3 * t)])
    dqr = np.column_stack([0.28 * np.cos(0.7 * t), 1.3 * np.pi / 8 * np.cos(1.3 * t)])

    def tip_torque(q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, tip, pin.LOCAL_WORLD_ALIGNED)[:3]
        return J.T @ F_WORLD, data.oMf[tip].rotation.copy()

    def f(x, u):
        tq, _ = tip_torque(x[:2])
        return np.concatenate([x[2:], pin.aba(model, data, x[:2], x[2:], u + tq)])

    n = t.size
    q, dq, tau = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    Fs = np.zeros((n, 3))
    x = np.concatenate([qr[0], dqr[0]])
    for k in range(n):
        q[k], dq[k] = x[:2], x[2:]
        _, R = tip_torque(x[:2])
        Fs[k] = R.T @ F_WORLD                                  # the true force, sensor axes
        g = pin.rnea(model, data, x[:2], np.zeros(2), np.zeros(2))
        tau[k] = g + 60 * (qr[k] - x[:2]) + 8 * (dqr[k] - x[2:])
        if k + 1 < n:
            h = DT
            k1 = f(x, tau[k])
            k2 = f(x + h / 2 * k1, tau[k])
            k3 = f(x + h / 2 * k2, tau[k])
            k4 = f(x + h * k3, tau[k])
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    fF = np.zeros((n, 3))
    fF[(t >= WX[0]) & (t < WX[1]), 0] = BIAS_X
    fF[(t >= WZ[0]) & (t < WZ[1]), 2] = BIAS_Z
    read_sensor = Fs - fF
    # what a world-axes reading of the same sensor is: its reading turned by R
    R = np.array([_rotation(model, data, tip, qk) for qk in q])
    read_world = np.einsum("kij,kj->ki", R, read_sensor)
    return t, q, dq, tau, read_sensor, read_world, fF


def _rotation(model, data, fid, q):
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].rotation.copy()


def trapezoid_filter(t, u):
    """K/(s+K) as the residual's trapezoidal rule integrates a sampled measured force."""
    y = np.zeros_like(u)
    for k in range(1, len(t)):
        d = t[k] - t[k - 1]
        y[k] = (y[k - 1] * (1 - K * d / 2) + K * d * (u[k - 1] + u[k]) / 2) / (1 + K * d / 2)
    return y


def test_sensor_frame_jacobian_is_the_lecture_end_effector_jacobian(robot):
    ft = fditk.ForceSensorResidual(robot, "tip", axes=(0, 2), expressed_in="sensor",
                                   backend="casadi")
    l1, l2 = P.PARAMS["l1"], P.PARAMS["l2"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-3, 3, 2)
        s2, c2 = np.sin(q[1]), np.cos(q[1])
        J = np.array(ft.J(q))
        np.testing.assert_allclose(J, [[l1 * s2, 0], [l2 + l1 * c2, l2]], atol=1e-12)
        np.testing.assert_allclose(np.array(ft.modulation(q)).ravel(), [l1 * l2 * s2] * 2,
                                   atol=1e-12)


def test_sensor_frame_bias_on_a_moving_arm_isolated_to_its_axis(robot, arm):
    t, q, dq, tau, read_sensor, read_world, fF = arm
    ax = (0, 2)
    ft_s = fditk.ForceSensorResidual(robot, "tip", axes=ax, gain=K, expressed_in="sensor",
                                     backend="casadi")
    rM, rF = ft_s.run(t, q, dq, tau, read_sensor[:, ax])
    det = np.array(ft_s.det.map(t.size)(q.T)).ravel()
    assert np.abs(det).min() > 0.05                           # away from the singularity
    # the true 3.5 N push is in the model through the measurement: healthy means zero
    healthy = t < WX[0]
    assert np.abs(rF[healthy]).max() < 1e-3
    # each sensor-axis bias shows in its own component, det(J) f_F through K/(s+K) ...
    for i, a in enumerate(ax):
        expect = trapezoid_filter(t, det * fF[:, a])
        np.testing.assert_allclose(rF[:, i], expect, atol=2e-3 * np.abs(expect).max())
    # ... and nowhere else: isolated to the right sensor axis, sample by sample
    thr = 0.05 * np.abs(det).min() * min(abs(BIAS_X), abs(BIAS_Z))
    for i, w in enumerate((WX, WZ)):
        m = (t > w[0] + 0.1) & (t < w[1])
        above = np.abs(rF[m]) > thr
        assert above[:, i].all() and not above[:, 1 - i].any(), i

    # the same sensor read in world axes: the bias turns with the arm and leaks into
    # both world components (a world-axes residual cannot name the sensor axis)
    ft_w = fditk.ForceSensorResidual(robot, "tip", axes=ax, gain=K, backend="casadi")
    _, rFw = ft_w.run(t, q, dq, tau, read_world[:, ax])
    m = (t > WX[0] + 0.1) & (t < WX[1])
    assert np.all(np.abs(rFw[m]).max(axis=0) > 0.3 * np.abs(det[m] * BIAS_X).max())
    # the momentum residual sees J_s^T f_F (sensor-frame Jacobian)
    J = np.array(ft_s.J.map(t.size)(q.T)).reshape(2, t.size, 2).transpose(1, 0, 2)
    pred = np.einsum("kij,ki->kj", J, fF[:, ax])
    m = ((t > WX[0] + 0.2) & (t < WX[1])) | ((t > WZ[0] + 0.2) & (t < WZ[1]))
    np.testing.assert_allclose(rM[m], pred[m], atol=0.02 * np.abs(pred[m]).max())


def test_sensor_frame_changes_the_signature_table(robot):
    """The docstring's tables: world axes give the lecture's; in the sensor frame a force
    bias along the last link has the first actuator's signature."""
    qs = ca.SX.sym("q", 2)

    def table(expressed_in):
        ft = fditk.ForceSensorResidual(robot, "tip", axes=(0, 2), expressed_in=expressed_in,
                                       backend="casadi")
        adj = ca.Function("adj", [qs], [fditk.residuals.adjugate(ft.J(qs).T)])

        def tau_fault(i):
            return lambda q: np.concatenate([np.eye(2)[i], np.array(adj(q)) @ np.eye(2)[i]])

        def force_fault(i):
            def g(q):
                J = np.array(ft.J(q))
                return np.concatenate([J.T @ np.eye(2)[i], np.linalg.det(J) * np.eye(2)[i]])
            return g

        states = [robot.random_state(np.random.default_rng(k))[0] for k in range(4)]
        return signatures_from_gains({"f_tau1": tau_fault(0), "f_tau2": tau_fault(1),
                                      "f_Fx": force_fault(0), "f_Fy": force_fault(1)}, states)

    assert table("world") == LECTURE_2R_SIGNATURES
    assert table("sensor") == {"f_tau1": (1, 0, 1, 0), "f_tau2": (0, 1, 1, 1),
                               "f_Fx": (1, 0, 1, 0), "f_Fy": (1, 1, 0, 1)}


def test_bad_frame_choice(robot):
    with pytest.raises(ResidualInputError, match="expressed_in must be 'world'"):
        fditk.ForceSensorResidual(robot, "tip", expressed_in="local")
