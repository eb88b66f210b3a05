"""Refinements of the selected effects: fixed non-linear parameters (a Stribeck
velocity) by a 1-D search, a payload's own rotational inertia by a fixed point, and a
physically consistent link-inertia correction."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.diagnosis.regressors import Candidate, joint_responses, regressor_function
from fditk.diagnosis.signals import lowpass
from fditk.model.effects import Payload

__all__ = ["refine_grid", "refine_payload", "consistent_link"]


def _per_log(fn, logs):
    return np.concatenate([fn(lg) for lg in logs], axis=0)


def refine_grid(problem, dyn, logs, S, K, method) -> bool:
    """Refine each selected candidate's fixed non-linear parameter (declared ``grid``).

    The best grid value on the whole log brackets a bounded 1-D search of the
    parameter's logarithm; the responses at the refined value replace the grid's, so
    every later estimate uses it.  Returns True if a candidate was refined (the Gram
    matrices are then rebuilt).
    """
    from scipy.optimize import minimize_scalar

    changed = False
    for k in S:
        c = problem.cands[k]
        if not c.fixed:
            continue
        (par, _), = c.fixed.items()
        i = c.joints_idx[0]
        others = [s for s in S if s != k]

        def columns(logx, c=c, i=i, par=par):
            cc = Candidate(c.name, c.joint, c.cls, c.ncols, [i], {par: float(np.exp(logx))})
            f = regressor_function(dyn, [cc])
            return _per_log(lambda lg: lowpass(lg.t, joint_responses(
                f, lg, K, method, c.ncols, [i])[:, 0], K), logs)

        def sse_for(logx, i=i, others=others):
            R = columns(logx)
            e = problem.current_residual(others)[:, i]
            th, *_ = np.linalg.lstsq(R, -e, rcond=None)
            return float(np.sum((e + R @ th) ** 2))

        g = np.log(np.asarray(c.cls.grid[par], float))
        b = int(np.argmin([sse_for(x) for x in g]))     # best on the whole log
        lo, hi = g[max(b - 1, 0)], g[min(b + 1, len(g) - 1)]
        res = minimize_scalar(sse_for, bounds=(lo, hi), method="bounded",
                              options={"xatol": 0.01})
        problem.replace_columns(i, c, columns(res.x))
        c.fixed = {par: float(np.exp(res.x))}
        changed = True
    if changed:
        problem.regram()
    return changed


def refine_payload(problem, dyn, logs, S, K, method, iterations=5):
    """Add a point-mass payload's own rotational inertia to its fit (fixed point).

    The payload's linear coordinates (m, m c) leave out the rotational inertia of
    the point mass about the link origin, ``(|h|² I - h h^T) / m``; its response is
    linear in those 6 entries, so each iteration moves it to the target side and
    refits.
    """
    ks = [k for k in S if issubclass(problem.cands[k].cls, Payload)]
    if not ks:
        return
    k = ks[0]
    nv = dyn.nv
    I6 = ca.SX.sym("I6", 6)
    pe, fe = Payload.body_terms(dyn, [0.0, 0.0, 0.0, 0.0], [I6[i] for i in range(6)])
    Jf = ca.jacobian(fe, I6)
    f = ca.Function("rot", [dyn.q, dyn.dq, dyn.tau],
                    [ca.densify(ca.jacobian(pe, I6)), ca.densify(Jf),
                     ca.densify(ca.substitute(Jf, dyn.tau, ca.SX.zeros(nv)))])
    Rrot = _per_log(lambda lg: lowpass(lg.t, joint_responses(f, lg, K, method, 6,
                                                             range(nv)), K), logs)
    rf0 = problem.rf.copy()
    c = problem.cands[k]
    for _ in range(iterations):
        cols = problem.cols(S)
        th = problem.fit(cols)
        pos = {g: i for i, g in enumerate(cols)}
        m, h = th[pos[c.cols[0]]], th[[pos[g] for g in c.cols[1:]]]
        if abs(m) < 1e-9:
            break
        Io = (h @ h * np.eye(3) - np.outer(h, h)) / m
        i6 = np.array([Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]])
        problem.rf = rf0 + Rrot @ i6
        problem.regram()


def _pseudo(x):
    m, h = x[0], x[1:4]
    a = x[4:]
    Io = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
    P = np.zeros((4, 4))
    P[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    P[:3, 3] = P[3, :3] = h
    P[3, 3] = m
    return P


def consistent_link(robot, joint, theta, A):
    """A physically consistent link-inertia correction with the same fit.

    ``theta`` (10 linear coordinates) holds only what the log determines (the base
    parameters; the rest is zero).  The corrected body (URDF + correction) must have a
    positive-definite pseudo-inertia ``[[tr(I)/2 1 - I, m c], [(m c)^T, m]]``
    (positive mass, inertia obeying the triangle inequality).  If it does not, a
    consistent body is searched along the directions the log cannot see (the null
    space of the responses, ``A`` their Gram matrix), which leaves the fit unchanged;
    failing that, the body is projected (eigenvalues clipped).

    Returns
    -------
    theta : (10,) array
    note : str or None
        What was done, when the estimate was changed.
    """
    from scipy.optimize import minimize

    jid = robot.model.getJointId(joint)
    nom = robot.model.inertias[jid]
    m0 = float(nom.mass)
    c0 = np.array(nom.lever)
    I0 = np.array(nom.inertia) + m0 * (c0 @ c0 * np.eye(3) - np.outer(c0, c0))
    base = np.concatenate([[m0], m0 * c0, [I0[0, 0], I0[0, 1], I0[0, 2], I0[1, 1],
                                           I0[1, 2], I0[2, 2]]])
    eps = 1e-6 * max(m0, 1e-3)
    total = base + theta
    if float(np.sum(np.minimum(np.linalg.eigvalsh(_pseudo(total)) - eps, 0.0) ** 2)) == 0.0:
        return theta, None
    w, V = np.linalg.eigh(A)
    N = V[:, w < 1e-9 * max(w.max(), 1e-300)]
    if N.shape[1]:
        # lambda_min of the pseudo-inertia is concave along the null space: push it
        # above a margin with the smallest move
        target = 1e-3 * max(m0, 1e-3) * max(np.trace(I0), 1e-6)
        sc = max(np.abs(base).max(), 1e-3)

        def obj(z):
            lam = np.linalg.eigvalsh(_pseudo(total + N @ z)).min()
            return 1e4 * max(0.0, target - lam) ** 2 / target**2 + 1e-6 * (z @ z) / sc**2

        z = np.zeros(N.shape[1])
        for _ in range(3):
            z = minimize(obj, z, method="Powell",
                         options={"xtol": 1e-12, "ftol": 1e-14, "maxiter": 40000}).x
        cand = total + N @ z
        if np.linalg.eigvalsh(_pseudo(cand)).min() > 0:
            return cand - base, (
                f"link_inertia@{joint}: among the corrections this log cannot tell apart, "
                "the physically consistent one was chosen (positive mass, triangle "
                "inequality); only its base parameters are determined")
    wP, VP = np.linalg.eigh(_pseudo(total))
    Pc = (VP * np.maximum(wP, eps)) @ VP.T
    Sc = Pc[:3, :3]
    Ic = np.trace(Sc) * np.eye(3) - Sc
    proj = np.concatenate([[Pc[3, 3]], Pc[:3, 3], [Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1],
                                                    Ic[1, 2], Ic[2, 2]]])
    return proj - base, (
        f"link_inertia@{joint}: no physically consistent body fits this log exactly; the "
        "estimate was projected to the nearest consistent one (the error after is larger "
        "than the unconstrained fit)")
