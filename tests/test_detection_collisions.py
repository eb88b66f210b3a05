"""Actuator fault or collision, and on which link: the classification of an event by the
residual it added on *every* joint, on a UR5 plant made here from Pinocchio's ``aba`` (the
contact force applied as an external spatial force of Pinocchio's, not through fditk's
contact Jacobian), with measurement noise and friction the model lacks (issue 15 items 4-6).

Physics the tests pin down:

* an actuator fault adds ``a e_j``: it stays an actuator fault, and on ``wrist_1_joint`` no
  collision could imitate it (a force on a link makes torque on the joints further in too);
* a collision on ``upper_arm_link`` makes torque on ``shoulder_pan_joint`` and
  ``shoulder_lift_joint``: named right even when only one of them crosses its threshold;
* a force on ``shoulder_link`` can only make torque on ``shoulder_pan_joint``, exactly as
  its actuator does: reported as ambiguous, never as a confident actuator fault.
"""
import numpy as np
import pytest

import fditk
from fditk.fdi import FaultDetector, calibrate_thresholds
from fditk.fdi.detector import _log_evidence
from fditk.model.contact import contact_point

RATE = 500.0


def aba_log(robot, *, duration=3.0, seed=0, bias=None, collision=None, friction=0.3,
            noise_q=2e-5, noise_dq=5e-4):
    """``(t, q, dq, tau)`` of ``robot`` tracking a multi-sine under PD + inverse-dynamics
    feed-forward (Pinocchio ``rnea`` of the nominal model), integrated by RK4 of
    Pinocchio's ``aba`` (two sub-steps per sample, torque held), with viscous ``friction``
    [N m s/rad] the model lacks and white noise on q, dq.

    ``bias``: ``(joint, start, end, value)``, the actuator adds ``value`` N m.
    ``collision``: ``(link, point, start, end, F)``, a force ``F`` (world axes, N) at
    ``point`` (link frame, m), applied to ``aba`` as the spatial force it is in each
    joint's frame."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(seed)
    nv = robot.nv
    lo, hi = np.maximum(m.lowerPositionLimit, -3.0), np.minimum(m.upperPositionLimit, 3.0)
    q0, amp = 0.5 * (lo + hi), 0.25 * np.minimum(0.5 * (hi - lo), 1.2)
    f = rng.uniform(0.2, 0.5, (2, nv))
    ph = rng.uniform(0, 2 * np.pi, (2, nv))

    def ref(t):
        w = 2 * np.pi * f
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        return q0 + amp * s.sum(0), amp * (w * c).sum(0), -amp * (w ** 2 * s).sum(0)

    if collision is not None:
        link, point, c0, c1, F = collision
        fr = m.frames[m.getFrameId(link)]
        jc = fr.parentJoint

    def fext_at(q, t):
        fext = pin.StdVec_Force()
        for _ in range(m.njoints):
            fext.append(pin.Force.Zero())
        if collision is not None and c0 <= t < c1:
            pin.forwardKinematics(m, d, q)
            oMi = d.oMi[jc]
            p_w = oMi.act(fr.placement.act(np.asarray(point, float)))
            world = pin.Force(np.asarray(F, float), np.cross(p_w, F))
            fext[jc] = oMi.actInv(world)
        return fext

    def acc(q, v, tau, t):
        return pin.aba(m, d, q, v, tau - friction * v, fext_at(q, t))

    dt = 1.0 / RATE
    n = int(duration * RATE)
    q, v, _ = ref(0.0)
    T, Q, V, TAU = [], [], [], []
    kp, kd = 400.0, 40.0
    for k in range(n):
        t = k * dt
        qr, vr, ar = ref(t)
        tau = pin.rnea(m, d, q, v, ar + kp * (qr - q) + kd * (vr - v))
        T.append(t), Q.append(q.copy()), V.append(v.copy()), TAU.append(tau.copy())
        applied = tau.copy()
        if bias is not None and bias[1] <= t < bias[2]:
            applied[robot.joint_index(bias[0])] += bias[3]
        h = dt / 2
        for s in range(2):
            ts = t + s * h
            k1q, k1v = v, acc(q, v, applied, ts)
            k2q, k2v = v + h / 2 * k1v, acc(q + h / 2 * k1q, v + h / 2 * k1v, applied, ts)
            k3q, k3v = v + h / 2 * k2v, acc(q + h / 2 * k2q, v + h / 2 * k2v, applied, ts)
            k4q, k4v = v + h * k3v, acc(q + h * k3q, v + h * k3v, applied, ts)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    Q, V = np.array(Q), np.array(V)
    Q += noise_q * rng.standard_normal(Q.shape)
    V += noise_dq * rng.standard_normal(V.shape)
    return np.array(T), Q, V, np.array(TAU)


@pytest.fixture(scope="module")
def ur5():
    """The UR5, its residual (K = 50) and thresholds from a fault-free aba log."""
    robot = fditk.load_robot("ur5")
    gen = fditk.MomentumResidual(robot, 50.0, method="trapezoid")
    t, q, dq, tau = aba_log(robot, seed=1)
    thr = calibrate_thresholds(t, gen.run(t, q, dq, tau), robot.joint_names, tau=tau,
                               gain=gen.K)
    return robot, gen, FaultDetector(robot, thr)


def _events(ur5, start=1.5, **kw):
    """The events detected within 0.5 s of ``start``, and the log's ``t``, ``q``."""
    robot, gen, det = ur5
    t, q, dq, tau = aba_log(robot, seed=2, **kw)
    events = det.detect(t, gen.run(t, q, dq, tau), q)
    return [e for e in events if start - 1e-9 <= e.detected <= start + 0.5], t, q


@pytest.mark.parametrize("joint", ["shoulder_lift_joint", "wrist_1_joint"])
def test_an_actuator_fault_stays_an_actuator_fault(ur5, joint):
    (ev,), _, _ = _events(ur5, bias=(joint, 1.5, 1.9, 4.0))
    assert ev.kind == "actuator" and ev.joint == joint, ev.to_dict()
    assert ev.to_dict()["named"].startswith(f"actuator fault on {joint}")
    if joint == "wrist_1_joint":
        # a force on wrist_1_link (or further out) would also turn the joints further in
        assert not ev.ambiguous, ev.named
        assert ev.hypotheses[0]["kind"] == "actuator" and ev.hypotheses[0]["joint"] == joint
    # on shoulder_lift_joint a force on upper_arm_link through the shoulder_pan axis would
    # make the same torque: it may be named as the alternative, never instead


def point_jacobian(robot, link, point, q):
    """Pinocchio's translational Jacobian ``(3, nv)`` of ``point`` (link frame) in world
    axes: ``J_c^T F`` is the joint torque of a world force ``F`` there."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    fid = m.getFrameId(link)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
    p_w = d.oMf[fid].rotation @ np.asarray(point, float)
    return J[:3] - pin.skew(p_w) @ J[3:]


def test_a_collision_where_several_joints_respond_is_named_right(ur5):
    """The force on upper_arm_link is chosen to make 8 N m on shoulder_lift_joint and
    0.8 N m on shoulder_pan_joint, below that joint's 1.2 N m threshold: one joint crosses,
    yet the pan joint's sub-threshold residual names the collision (the gap the issue
    measured: such collisions were named actuator faults)."""
    robot = ur5[0]
    link = "upper_arm_link"
    p = contact_point(robot, link)
    t, q, _, _ = aba_log(robot, seed=2)
    J = point_jacobian(robot, link, p, q[int(1.6 * RATE)])
    F = np.linalg.pinv(J[:, :2].T) @ np.array([0.8, 8.0])
    (ev,), t, q = _events(ur5, collision=(link, p, 1.5, 1.9, F))
    assert ev.joints == ["shoulder_lift_joint"]
    assert ur5[2].thresholds.values["shoulder_pan_joint"] > 1.0
    assert ev.kind == "collision" and ev.link == link and not ev.ambiguous, ev.to_dict()
    # the torque the event added is what Pinocchio's force made, within 10 % of its size
    Jk = point_jacobian(robot, link, p, q[int(np.argmin(np.abs(t - ev.peak_time)))])
    true = Jk.T @ F
    assert np.abs(np.array(ev.torque) - true).max() < 0.1 * np.abs(true).max(), (ev.torque,
                                                                                 true)
    # and the force estimate makes that torque
    assert np.abs(Jk.T @ np.array(ev.force) - true).max() < 0.1 * np.abs(true).max()


def test_a_collision_on_the_shoulder_is_ambiguous_not_a_confident_actuator_fault(ur5):
    robot = ur5[0]
    link = "shoulder_link"
    p = contact_point(robot, link)
    F = np.array([-60.0, 0.0, 0.0])          # tangential at the point: torque on joint 1
    (ev,), _, _ = _events(ur5, collision=(link, p, 1.5, 1.9, F))
    assert ev.joints == ["shoulder_pan_joint"]
    assert ev.ambiguous, ev.to_dict()
    plausible = {h.get("joint") or h.get("link") for h in ev.hypotheses if h["plausible"]}
    assert {"shoulder_pan_joint", "shoulder_link"} <= plausible
    assert "shoulder_pan_joint" in ev.named and "shoulder_link" in ev.named
    # the two hypotheses are the same direction e_1: the same evidence
    ev_of = {h.get("joint") or h.get("link"): h["log_evidence"] for h in ev.hypotheses}
    assert ev_of["shoulder_pan_joint"] == pytest.approx(ev_of["shoulder_link"], abs=1e-6)
    # the JSON keeps every earlier key and adds the new ones, all plain JSON
    import json

    d = json.loads(json.dumps(ev.to_dict(), allow_nan=False))
    assert {"start", "end", "detected", "kind", "joints", "link", "peak", "force",
            "fit_error", "level", "peak_time", "candidates", "alternatives", "link_text",
            "force_sd", "via"} <= set(d)
    assert d["ambiguous"] is True and d["named"] == ev.named and len(d["torque"]) == 6
    assert abs(sum(h["probability"] for h in d["hypotheses"]) - 1.0) < 1e-9


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "much"])
def test_relative_error_must_be_a_number_at_least_zero(ur5, bad):
    from fditk.errors import DetectionError

    robot, _, det = ur5
    with pytest.raises(DetectionError, match=r"relative_error=.*must be a finite number >= 0"):
        FaultDetector(robot, det.thresholds, relative_error=bad)


def test_log_evidence_is_the_maximised_gaussian_marginal_likelihood():
    """Against the closed form: ``N(y; 0, I + s2 B B^T)`` maximised over ``s2`` by a
    bounded scalar search (scipy), not the SVD grid of the code."""
    from scipy.optimize import minimize_scalar
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(3)
    for k in (1, 2, 3):
        B = rng.normal(size=(6, k))
        y = B @ rng.normal(size=k) * 5 + rng.normal(size=6)

        def nll(ls2):
            return -multivariate_normal(np.zeros(6), np.eye(6) + np.exp(ls2) * B @ B.T
                                        ).logpdf(y)

        best = minimize_scalar(nll, bounds=(-15, 25), method="bounded")
        assert _log_evidence(y, B) == pytest.approx(-best.fun, abs=0.02)
    # no direction to fit: the likelihood of pure noise
    y = rng.normal(size=4)
    assert _log_evidence(y, np.zeros((4, 1))) == pytest.approx(
        multivariate_normal(np.zeros(4), np.eye(4)).logpdf(y))


def test_occam_an_extra_free_direction_costs_evidence():
    """``y`` along ``e_1`` only: the hypothesis that could also have put torque on joint 2
    (a collision whose force would have to avoid it) is less probable than the one that
    could not, by about ``log(signal / noise)``; with torque on joint 2 it wins."""
    e1 = np.array([[1.0], [0.0], [0.0]])
    B2 = np.array([[1.0, 0.3], [0.0, 1.0], [0.0, 0.0]])
    y = np.array([50.0, 0.0, 0.0])
    gap = _log_evidence(y, e1) - _log_evidence(y, B2)
    assert np.log(10) < gap < np.log(50) + 1
    y2 = np.array([50.0, 20.0, 0.0])
    assert _log_evidence(y2, B2) > _log_evidence(y2, e1) + 50


def test_contact_point_off_the_own_axis():
    """The UR5's shoulder_link has its centre of mass on the shoulder_pan axis (a force
    there makes no torque on any joint); the default contact point is moved off the axis by
    the radius of gyration sqrt(I_zz / m) towards the next joint (+y); links whose centre
    of mass is off their axis keep it."""
    robot = fditk.load_robot("ur5")
    I = robot.link_inertias["shoulder_link"]
    p = contact_point(robot, "shoulder_link")
    rg = np.sqrt(np.asarray(I.inertia)[2, 2] / I.mass)
    assert p == pytest.approx([0.0, rg, 0.0], abs=1e-12)
    assert contact_point(robot, "upper_arm_link") == pytest.approx(
        robot.link_inertias["upper_arm_link"].lever)
    panda = fditk.load_robot("panda")
    assert contact_point(panda, "panda_link2") == pytest.approx(
        panda.link_inertias["panda_link2"].lever)
