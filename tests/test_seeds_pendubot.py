"""The lecture's Pendubot experiments (1 ms sampling, K = 50) against the slides.

The plant is integrated with Pinocchio's ABA (:mod:`fditk_models.pendubot`), not with
fditk's dynamics; the residual is fditk's.  Each check is the slide's closed form
(``r_i = K/(s+K)`` of the torque the model lacks, fditk's sign: applied minus commanded)
or its stated behaviour (which residual moves, with what gain, which stays decoupled).
The first-order responses are written here, from their definitions.
"""
import numpy as np
import pinocchio as pin
import pytest

import fditk
from fditk.errors import ResidualInputError
from fditk_models import pendubot as P
from fditk_models import planar_2r

K = 50.0


@pytest.fixture(scope="module")
def robot():
    return P.robot()


@pytest.fixture(scope="module")
def residual(robot):
    return fditk.MomentumResidual(robot, K, backend="casadi")


def step_response(t, t0, t1=np.inf):
    """Exact response of K/(s+K) to a unit pulse on [t0, t1) (continuous time)."""
    a = np.where(t >= t0, 1 - np.exp(-K * np.clip(t - t0, 0, None)), 0.0)
    b = np.where(t >= t1, 1 - np.exp(-K * np.clip(t - t1, 0, None)), 0.0)
    return a - b


def zoh_filter(t, u):
    """K/(s+K) of a signal held over each sample (exact discretisation)."""
    y = np.zeros_like(u, dtype=float)
    for k in range(1, len(t)):
        phi = np.exp(-K * (t[k] - t[k - 1]))
        y[k] = phi * y[k - 1] + (1 - phi) * u[k - 1]
    return y


def test_pendubot_is_a_2r_with_the_published_lumped_parameters():
    th = P.spong_parameters(**P.PARAMS)
    published = {"theta1": 0.0308, "theta2": 0.0106, "theta3": 0.0095, "theta4": 0.2087,
                 "theta5": 0.0630}
    for k, v in published.items():
        assert th[k] == pytest.approx(v, rel=2e-3), k
    assert P.PARAMS["I1"] > 0 and P.PARAMS["I2"] > 0
    # the shipped URDF, read by Pinocchio, is the lecture's closed-form 2R with them
    from fditk_models import model_path

    model = pin.buildModelFromUrdf(model_path("pendubot.urdf"))
    data = model.createData()
    a = planar_2r.lecture_parameters(**P.PARAMS)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        M, c, g = planar_2r.lecture_dynamics(q, dq, a)
        np.testing.assert_allclose(pin.crba(model, data, q), M, atol=1e-12)
        np.testing.assert_allclose(pin.nonLinearEffects(model, data, q, dq), c + g, atol=1e-12)
    assert open(model_path("pendubot.urdf")).read() == P.urdf_text()


def test_experiment_1_bias_on_tau1_and_the_missing_joint2_motor(residual):
    e = P.experiment_1()
    t = e.t
    assert t[1] - t[0] == pytest.approx(1e-3)
    # open loop: the command is the sinusoid of period 2 pi whatever the faults do
    np.testing.assert_allclose(e.tau[:, 0], 0.5 * np.sin(t), atol=1e-15)
    assert np.all(e.tau_applied[:, 1] == 0)                   # no motor on joint 2
    r = residual.run(t, e.q, e.dq, e.tau)
    assert np.abs(r[t < 3]).max() < 1e-5                      # healthy: nothing
    # r1 = bias through K/(s+K) on [3, 4], decaying after; r2 untouched by it
    np.testing.assert_allclose(r[:, 0], 0.1 * step_response(t, 3.0, 4.0), atol=2e-5)
    # r2 = -(the 0.05 N m nobody delivers) on [3.5, 4.5]; r1 untouched by it
    np.testing.assert_allclose(r[:, 1], -0.05 * step_response(t, 3.5, 4.5), atol=2e-5)
    # the concurrent stretch [3.5, 4]: both at their own fault, neither at the other's
    both = (t > 3.7) & (t < 4.0)
    np.testing.assert_allclose(r[both], np.tile([0.1, -0.05], (both.sum(), 1)), atol=1e-4)


@pytest.mark.parametrize("loss", [0.5, pytest.param(0.1, marks=pytest.mark.slow)])
def test_experiment_2_power_loss_gain_and_decoupling(residual, loss):
    e = P.experiment_2(loss=loss)
    t = e.t
    r = residual.run(t, e.q, e.dq, e.tau)
    on1 = (t >= 1.7) & (t < 2.0)
    # the applied torque is (1 - loss) of the command over the window: r1 -> -loss tau1
    expect1 = zoh_filter(t, -loss * e.tau[:, 0] * on1)
    assert np.abs(expect1).max() > 0.1
    np.testing.assert_allclose(r[:, 0], expect1, atol=1e-3 * np.abs(expect1).max())
    m = (t > 1.8) & (t < 2.0)                                 # settled, 5 / K after onset
    gain = np.sum(r[m, 0] * e.tau[m, 0]) / np.sum(e.tau[m, 0] ** 2)
    assert gain == pytest.approx(-loss, rel=0.1)              # tau1 moves within 1/K
    # joint 2: its own fault only, -0.05 from 1.9 s to 2.4 s, nothing of the loss
    np.testing.assert_allclose(r[:, 1], -0.05 * step_response(t, 1.9, 2.4), atol=2e-5)


def test_experiment_3_filtered_residuals_detect_and_reset_with_the_slide_levels(residual):
    e = P.experiment_2(loss=0.1, pwm_noise=P.PWM_NOISE, rng=0)
    t = e.t
    r = residual.run(t, e.q, e.dq, e.tau)
    # the noisy PWM torque is reconstructed too: r1 is K/(s+K) of all of applied - commanded
    np.testing.assert_allclose(r[:, 0], zoh_filter(t, e.tau_fault[:, 0]), atol=2e-4)
    assert np.abs(r[t < 1.7, 0]).max() > 2 * P.RESET_LEVEL          # the noise is not small
    assert (P.SET_LEVEL, P.RESET_LEVEL, P.T_SET, P.T_RESET) == (9e-3, 2e-3, 0.02, 0.03)
    f = P.low_pass(t, r)
    for i, (a, b) in enumerate([(1.7, 2.0), (1.9, 2.4)]):
        spans = P.two_level_detection(t, f[:, i])
        assert len(spans) == 1, (i, spans)                       # no false alarm
        declared, cleared = spans[0]
        assert a + P.T_SET <= declared < a + 0.06, (i, declared)
        # cleared once the filtered residual has decayed below the reset level for T_reset
        assert cleared is not None and b + P.T_RESET < cleared < b + 0.3, (i, cleared)
    # unfiltered, the PWM noise keeps r1 above the reset level: the fault never clears
    assert P.two_level_detection(t, r[:, 0])[-1][1] is None


def test_two_level_detection_closed_form():
    """On a clean first-order step the times are the closed form's crossings."""
    t = np.arange(0.0, 2.0, 1e-3)
    x = 0.05 * step_response(t, 0.5, 1.0)
    (declared, cleared), = P.two_level_detection(t, x, 9e-3, 2e-3, 0.02, 0.03)
    t_up = 0.5 - np.log(1 - 9e-3 / 0.05) / K                     # crosses 9e-3 rising
    x1 = 0.05 * (1 - np.exp(-K * 0.5))
    t_down = 1.0 + np.log(x1 / 2e-3) / K                         # crosses 2e-3 falling
    assert declared == pytest.approx(t_up + 0.02, abs=2e-3)
    assert cleared == pytest.approx(t_down + 0.03, abs=2e-3)


@pytest.mark.slow
def test_ft_variant_diag_s2_1_inverse_transpose(robot):
    e = P.ft_experiment()
    t = e.t
    assert np.abs(np.sin(e.q[:, 1])).min() > 0.5              # q2 away from 0 here
    ft = P.ft_residual(robot, backend="casadi")
    rM, rF = ft.run(t, e.q, e.dq, e.tau, e.F)
    s2 = np.sin(e.q[:, 1])
    g = np.array(ft.modulation.map(t.size)(e.q.T)).T
    np.testing.assert_allclose(g, np.column_stack([s2, np.ones_like(s2)]), atol=1e-12)

    def trapezoid_filter(u):
        """K/(s+K) as the trapezoidal rule integrates a sampled (measured) input."""
        dt = t[1] - t[0]
        y = np.zeros_like(u)
        for k in range(1, len(t)):
            y[k] = (y[k - 1] * (1 - K * dt / 2) + K * dt * (u[k - 1] + u[k]) / 2) / (1 + K * dt / 2)
        return y

    # r_Fx -> sin(q2) f_Fx (-1 N on [1.8, 5.5]); r_Fy -> f_Fy (0.05 N on [1, 4]), decoupled
    ex = trapezoid_filter(s2 * e.f_F[:, 0])
    ey = trapezoid_filter(e.f_F[:, 1])
    np.testing.assert_allclose(rF[:, 0], ex, atol=1e-3 * np.abs(ex).max())
    np.testing.assert_allclose(rF[:, 1], ey, atol=1e-3 * np.abs(ey).max())
    only_y = (t > 1.0) & (t < 1.8)
    assert np.abs(rF[only_y, 0]).max() < 1e-3 * 0.05
    only_x = (t > 4.2) & (t < 5.5)
    assert np.abs(rF[only_x, 1]).max() < 1e-4
    # the momentum residual sees the emulated faults as J^T f_F (end-effector frame)
    l1, l2 = P.PARAMS["l1"], P.PARAMS["l2"]
    c2 = np.cos(e.q[:, 1])
    tau_F = np.column_stack([l1 * s2 * e.f_F[:, 0] + (l2 + l1 * c2) * e.f_F[:, 1],
                             l2 * e.f_F[:, 1]])
    m = ((t > 2.0) & (t < 4.0)) | ((t > 4.2) & (t < 5.5))    # 10 / K after each step
    np.testing.assert_allclose(rM[m], tau_F[m], atol=0.02 * np.abs(tau_F[m]).max())
    # the 2R slide's adjoint instead: both components through det J = l1 l2 sin q2
    rF_adj = P.ft_residual(robot, backend="casadi", adjugate=True).run(
        t, e.q, e.dq, e.tau, e.F)[1]
    for i in range(2):
        ea = trapezoid_filter(l1 * l2 * s2 * e.f_F[:, i])
        np.testing.assert_allclose(rF_adj[:, i], ea, atol=1e-3 * np.abs(ea).max())


def test_ft_premultiplier_bounded_where_the_inverse_is_singular(robot):
    ft = P.ft_residual(robot, backend="casadi")
    import casadi as ca

    qs = ca.SX.sym("q", 2)
    A = ca.Function("A", [qs], [planar_2r.lecture_ft_premultiplier(
        P.PARAMS["l1"], P.PARAMS["l2"])(qs, ft.J(qs))])
    q = np.array([0.3, 0.0])                                  # stretched arm: det J = 0
    J = np.array(ft.J(q))
    assert abs(np.linalg.det(J)) < 1e-15
    Aq = np.array(A(q))
    l1, l2 = P.PARAMS["l1"], P.PARAMS["l2"]
    assert np.all(np.isfinite(Aq))
    assert np.abs(Aq).max() <= 1 / l1 + 1 / l2 + 1e-12     # its bound over every q
    np.testing.assert_allclose(Aq @ J.T, np.diag([0.0, 1.0]), atol=1e-12)


def test_ft_premultiplier_that_does_not_decouple_is_refused(robot):
    import casadi as ca

    with pytest.raises(ResidualInputError, match="not diagonal"):
        fditk.ForceSensorResidual(robot, "tip", axes=(0, 2), expressed_in="sensor",
                                  premultiplier=lambda q, J: ca.SX.eye(2))
    with pytest.raises(ResidualInputError, match="must be 2x2"):
        fditk.ForceSensorResidual(robot, "tip", axes=(0, 2),
                                  premultiplier=lambda q, J: ca.SX.eye(3))
    with pytest.raises(ResidualInputError, match="premultiplier must be a callable"):
        fditk.ForceSensorResidual(robot, "tip", premultiplier="diag")


@pytest.mark.slow
def test_lecture_pendubot_example(tmp_path):
    """The example runs, writes its figures and report, and its table is the slides'."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, str(root / "examples" / "lecture_pendubot.py"),
                        str(tmp_path), "--fast"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for f in ("experiment1.png", "experiment2.png", "experiment3.png", "ft_sensor.png"):
        assert (tmp_path / f).stat().st_size > 20_000, f
    html = (tmp_path / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4
    sys.path.insert(0, str(root / "examples"))
    try:
        import lecture_pendubot
    finally:
        sys.path.pop(0)
    rows = lecture_pendubot.main(tmp_path / "again")["rows"]
    gains = [r for r in rows if r[4] != ""]
    assert len(gains) == 8 and len(rows) == 10
    for exp, fault, window, of, slide, measured, err, other, coupling in gains:
        assert measured == pytest.approx(slide, rel=0.03), (exp, fault)
        assert float(coupling) < 0.01 * abs(slide), (exp, fault, other)   # decoupled
    detections = [r for r in rows if r[4] == ""]
    for r, start in zip(detections, (1.7, 1.9)):
        declared, cleared = r[5].split("-")
        assert start + 0.02 <= float(declared) < start + 0.06       # filtered, T_set 0.02 s
        assert cleared != "on"
    assert detections[0][8].endswith("-on")                       # raw r1 never clears
