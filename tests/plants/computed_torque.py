"""An independent robot plant for the diagnosis tests and benchmark: Pinocchio's ``aba``
forward dynamics of a copy of the model (with whatever the model lacks), RK4, under
computed-torque tracking of a multi-sine with the nominal model (``rnea``); noisy q/dq.
Nothing of fditk's own dynamics, residual or simulation is used."""
import numpy as np

from fditk.io import RobotLog

def ct_log(robot, *, duration=8.0, rate=500.0, seed=0, friction=None, gains=None,
           payload=None, armature=None, amplitude=0.7, noise_q=2e-5, noise_dq=2e-3,
           v_transition=0.01, disturbance=None):
    """A log of ``robot`` tracking a multi-sine under computed-torque control.

    The plant is Pinocchio's ``aba`` on a copy of the model, integrated by RK4 (two
    sub-steps per sample, torque held); the controller uses the nominal model
    (``rnea``), so whatever the plant has beyond it (``friction``: joint -> (fc, fv),
    ``gains``: joint -> delivered/commanded, ``payload``: (mass, com, inertia about com
    as 3x3) on the last body, ``armature``: joint -> reflected rotor inertia [kg m²],
    Pinocchio's own ``model.armature``) shows in the log as the model's error.  Logged: t, q and
    dq with white noise, and the commanded torque.

    The plant's Coulomb friction turns over as ``fc tanh(dq / v_transition)``
    (``v_transition`` rad/s); ``disturbance(k, t, q, dq)``, if given, is a further torque
    ``(nv,)`` [N m] on the joints, held over sample ``k`` (colored torque noise, a ripple, a
    friction term of another shape: whatever the model class lacks).
    """
    import pinocchio as pin

    nom = robot.model
    plant = with_payload(nom, payload)
    for jn, a in (armature or {}).items():
        plant.armature[plant.joints[robot.joint_index(jn) + 1].idx_v] += a
    dn, dp = nom.createData(), plant.createData()
    rng = np.random.default_rng(seed)
    nv = robot.nv
    names = robot.joint_names
    fc = np.zeros(nv)
    fv = np.zeros(nv)
    g = np.ones(nv)
    for jn, (c_, v_) in (friction or {}).items():
        fc[names.index(jn)], fv[names.index(jn)] = c_, v_
    for jn, k in (gains or {}).items():
        g[names.index(jn)] = k
    lo = np.maximum(nom.lowerPositionLimit, -3.0)
    hi = np.minimum(nom.upperPositionLimit, 3.0)
    q0 = 0.5 * (lo + hi)
    span = 0.5 * (hi - lo)
    amp = amplitude * np.minimum(span, 1.2) / 3.0
    f = rng.uniform(0.15, 0.5, (3, nv))
    ph = rng.uniform(0, 2 * np.pi, (3, nv))

    def ref(t):
        w = 2 * np.pi * f
        s = np.sin(w * t + ph)
        c = np.cos(w * t + ph)
        return (q0 + amp * s.sum(0), amp * (w * c).sum(0), -amp * (w**2 * s).sum(0))

    def acc(q, dq, tau, extra):
        applied = g * tau - fv * dq - fc * np.tanh(dq / v_transition) + extra
        return pin.aba(plant, dp, q, dq, applied)

    dt = 1.0 / rate
    n = int(duration * rate)
    q, dq, _ = ref(0.0)
    T, Q, DQ, TAU = [], [], [], []
    for k in range(n):
        t = k * dt
        qr, dqr, ddqr = ref(t)
        a_cmd = ddqr + 400.0 * (qr - q) + 40.0 * (dqr - dq)
        tau = pin.rnea(nom, dn, q, dq, a_cmd)
        T.append(t)
        Q.append(q.copy())
        DQ.append(dq.copy())
        TAU.append(tau.copy())
        h = dt / 2
        ex = np.zeros(nv) if disturbance is None else np.asarray(disturbance(k, t, q, dq), float)
        for _ in range(2):
            k1q, k1v = dq, acc(q, dq, tau, ex)
            k2q, k2v = dq + h / 2 * k1v, acc(q + h / 2 * k1q, dq + h / 2 * k1v, tau, ex)
            k3q, k3v = dq + h / 2 * k2v, acc(q + h / 2 * k2q, dq + h / 2 * k2v, tau, ex)
            k4q, k4v = dq + h * k3v, acc(q + h * k3q, dq + h * k3v, tau, ex)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    Q, DQ = np.array(Q), np.array(DQ)
    Q = Q + noise_q * rng.standard_normal(Q.shape)
    DQ = DQ + noise_dq * rng.standard_normal(DQ.shape)
    return RobotLog(np.array(T), Q, DQ, np.array(TAU), names)


def with_payload(model, payload=None):
    """A copy of the Pinocchio ``model`` with ``payload = (mass, com, inertia)`` added to its
    last body (None: a plain copy)."""
    import pinocchio as pin

    plant = pin.Model(model)
    if payload is not None:
        m, c, Ic = payload
        j = plant.njoints - 1
        plant.inertias[j] = plant.inertias[j] + pin.Inertia(m, np.asarray(c, float),
                                                            np.asarray(Ic, float))
    return plant
