"""A robot plant whose physics changes at a given time: Pinocchio's ``aba`` forward dynamics
of a copy of the model, RK4, under computed-torque tracking of a multi-sine with the
nominal model (``rnea``); noisy q/dq.  Nothing of fditk's own dynamics, residual or
simulation is used (as :mod:`plants.computed_torque`, with the change switched on at
``t_on``)."""
import numpy as np

from fditk.io import RobotLog
from plants.computed_torque import with_payload


def switched_log(robot, *, t_on, duration=20.0, rate=1000.0, seed=0, payload=None,
                 friction=None, gains=None, bias=None, contact=None, amplitude=0.7,
                 noise_q=2e-5, noise_dq=2e-3, v_transition=0.01, base_fv=0.0):
    """A log of ``robot`` whose plant changes at ``t_on`` [s].

    From ``t_on`` on: ``payload`` ``(mass, com, inertia about com 3x3)`` is carried by the
    last body (picked up); ``friction`` joint -> ``(fc, fv)`` more Coulomb [N m] and
    viscous [N m s/rad] friction (the Coulomb term turns over as ``tanh(dq /
    v_transition)``); ``gains`` joint -> delivered/commanded torque; ``bias`` joint ->
    a torque offset [N m] the actuator adds.  ``contact``: ``(link, t0, t1, F)`` a world
    force ``F`` [N] at the origin of frame ``link`` between ``t0`` and ``t1`` (a transient
    collision), applied as ``J^T F`` with Pinocchio's frame Jacobian.  ``base_fv``: viscous
    friction [N m s/rad] on every joint throughout (before the change too): an error of the
    model the detection calibrates on, not a change.
    """
    import pinocchio as pin

    nom = robot.model
    plant = with_payload(nom, payload)
    dn, d0, d1 = nom.createData(), nom.createData(), plant.createData()
    rng = np.random.default_rng(seed)
    nv = robot.nv
    names = robot.joint_names
    fc, fv, g, b = np.zeros(nv), np.zeros(nv), np.ones(nv), np.zeros(nv)
    for jn, (c_, v_) in (friction or {}).items():
        fc[names.index(jn)], fv[names.index(jn)] = c_, v_
    for jn, k in (gains or {}).items():
        g[names.index(jn)] = k
    for jn, x in (bias or {}).items():
        b[names.index(jn)] = x
    if contact is not None:
        link, c0, c1, F = contact
        fid = nom.getFrameId(link)
    lo = np.maximum(nom.lowerPositionLimit, -3.0)
    hi = np.minimum(nom.upperPositionLimit, 3.0)
    q0 = 0.5 * (lo + hi)
    amp = amplitude * np.minimum(0.5 * (hi - lo), 1.2) / 3.0
    f = rng.uniform(0.15, 0.5, (3, nv))
    ph = rng.uniform(0, 2 * np.pi, (3, nv))

    def ref(t):
        w = 2 * np.pi * f
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        return q0 + amp * s.sum(0), amp * (w * c).sum(0), -amp * (w**2 * s).sum(0)

    def acc(q, dq, tau, on, ext):
        ext = ext - base_fv * dq
        if not on:
            return pin.aba(nom, d0, q, dq, tau + ext)
        applied = g * tau + b - fv * dq - fc * np.tanh(dq / v_transition) + ext
        return pin.aba(plant, d1, q, dq, applied)

    dt = 1.0 / rate
    n = int(round(duration * rate))
    q, dq, _ = ref(0.0)
    T, Q, DQ, TAU = (np.empty(n), np.empty((n, nv)), np.empty((n, nv)), np.empty((n, nv)))
    for k in range(n):
        t = k * dt
        qr, dqr, ddqr = ref(t)
        tau = pin.rnea(nom, dn, q, dq, ddqr + 400.0 * (qr - q) + 40.0 * (dqr - dq))
        T[k], Q[k], DQ[k], TAU[k] = t, q, dq, tau
        on = t >= t_on - 1e-12
        ext = np.zeros(nv)
        if contact is not None and c0 <= t < c1:
            J = pin.computeFrameJacobian(nom, dn, q, fid, pin.LOCAL_WORLD_ALIGNED)
            ext = J[:3].T @ np.asarray(F, float)
        h = dt / 2
        for _ in range(2):
            k1q, k1v = dq, acc(q, dq, tau, on, ext)
            k2q, k2v = dq + h / 2 * k1v, acc(q + h / 2 * k1q, dq + h / 2 * k1v, tau, on, ext)
            k3q, k3v = dq + h / 2 * k2v, acc(q + h / 2 * k2q, dq + h / 2 * k2v, tau, on, ext)
            k4q, k4v = dq + h * k3v, acc(q + h * k3q, dq + h * k3v, tau, on, ext)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    Q = Q + noise_q * rng.standard_normal(Q.shape)
    DQ = DQ + noise_dq * rng.standard_normal(DQ.shape)
    return RobotLog(T, Q, DQ, TAU, names)
