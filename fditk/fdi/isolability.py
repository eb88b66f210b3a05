"""Structural isolability and isolation logic for non-concurrent faults, from a
residual-fault incidence (signature) table.

With more candidate faults than a residual set can isolate when faults may occur
together (at most n for an n-dof robot), assuming non-concurrency (one fault at a
time) still isolates them when their binary signatures differ.  From a signature
table ``fault -> (0/1 per residual)``:

* a pattern produced by exactly one fault isolates it;
* ``0...0`` is "no fault";
* a pattern no single fault produces but a combination (logical OR) of faults does
  is ``NC``: not isolable, faults concurrent;
* any other pattern is ``NA``: not admissible (no fault explains it: a model error,
  a sensor glitch).

:func:`structural_analysis` tells which faults are detectable and which pairs are
isolable with the residuals at hand (after FaultDetectionTools.jl ``fditspec`` /
``fdisspec``).
"""
from __future__ import annotations

import itertools

import numpy as np

from fditk.fdi.thresholds import DetectionError, hysteresis

__all__ = ["isolation_matrix", "IsolationLogic", "structural_analysis",
           "signatures_from_gains", "robot_signatures", "LECTURE_2R_SIGNATURES"]

#: The lecture's 2R table: residuals (r11, r12, r21, r22) = (momentum r_M, adjoint r_F).
LECTURE_2R_SIGNATURES = {
    "f_tau1": (1, 0, 1, 1),
    "f_tau2": (0, 1, 1, 1),
    "f_Fx": (1, 1, 1, 0),
    "f_Fy": (1, 1, 0, 1),
}


def isolation_matrix(signatures: dict) -> dict:
    """Every binary residual pattern mapped to a fault, ``"no fault"``, ``"NC"`` or ``"NA"``."""
    sig = {f: tuple(int(bool(x)) for x in s) for f, s in signatures.items()}
    m = len(next(iter(sig.values())))
    if any(len(s) != m for s in sig.values()):
        raise DetectionError("every signature needs one entry per residual")
    single = {}
    for f, s in sig.items():
        single.setdefault(s, []).append(f)
    unions = set()
    faults = list(sig)
    for k in range(2, len(faults) + 1):
        for combo in itertools.combinations(faults, k):
            unions.add(tuple(int(any(sig[f][i] for f in combo)) for i in range(m)))
    out = {}
    for pat in itertools.product((1, 0), repeat=m):
        if not any(pat):
            out[pat] = "no fault"
        elif pat in single:
            out[pat] = single[pat][0] if len(single[pat]) == 1 else "NC"
        elif pat in unions:
            out[pat] = "NC"
        else:
            out[pat] = "NA"
    return out


def structural_analysis(signatures: dict) -> dict:
    """Detectability and isolability of each fault with the residuals at hand.

    Returns
    -------
    dict
        ``detectable``: fault -> bool (some residual responds);
        ``isolable``: fault -> bool (its signature is unique, so non-concurrent isolation
        works); ``isolability``: fault -> fault -> bool (the pair can be told apart);
        ``concurrent_isolable``: bool (every combination of faults gives a distinct
        pattern, i.e. isolation without the non-concurrency assumption).
    """
    sig = {f: tuple(int(bool(x)) for x in s) for f, s in signatures.items()}
    faults = list(sig)
    det = {f: any(sig[f]) for f in faults}
    iso = {f: det[f] and all(sig[f] != sig[g] for g in faults if g != f) for f in faults}
    pair = {f: {g: sig[f] != sig[g] for g in faults} for f in faults}
    m = len(next(iter(sig.values())))
    seen = set()
    conc = True
    for k in range(1, len(faults) + 1):
        for combo in itertools.combinations(faults, k):
            pat = tuple(int(any(sig[f][i] for f in combo)) for i in range(m))
            if pat in seen:
                conc = False
            seen.add(pat)
    return {"detectable": det, "isolable": iso, "isolability": pair, "concurrent_isolable": conc}


def signatures_from_gains(gains: dict, states, tol=1e-9) -> dict:
    """Binary signatures from how each fault enters each residual at generic states.

    Parameters
    ----------
    gains : dict fault -> callable(state) -> (m,) array
        The residual's steady response to a unit fault at ``state``.
    states : sequence
        Random generic states; a residual responds if it does at any of them.
    """
    out = {}
    for f, g in gains.items():
        resp = np.max([np.abs(np.asarray(g(s), float)) for s in states], axis=0)
        out[f] = tuple(int(x > tol * max(resp.max(), 1.0)) for x in resp)
    return out


class IsolationLogic:
    """Binary patterns of thresholded residuals over time, mapped through the isolation matrix.

    Parameters
    ----------
    signatures : dict fault -> tuple
    thresholds : (m,) array
    t_set, t_reset : float, s
        Dynamic filtering of each residual's exceedance.
    """

    def __init__(self, signatures, thresholds, t_set=0.02, t_reset=0.03):
        self.signatures = signatures
        self.matrix = isolation_matrix(signatures)
        self.thresholds = np.asarray(thresholds, float)
        self.t_set = t_set
        self.t_reset = t_reset

    def run(self, t, residuals):
        """Labels per sample and the segments ``[(start, end, label), ...]`` (labels != no fault)."""
        R = np.asarray(residuals, float)
        states = np.array([hysteresis(t, np.abs(R[:, i]) > self.thresholds[i], self.t_set,
                                      self.t_reset)[0] for i in range(R.shape[1])]).T
        labels = [self.matrix[tuple(int(x) for x in row)] for row in states]
        segments = []
        k0 = None
        for k in range(len(t) + 1):
            lab = labels[k] if k < len(t) else None
            if k0 is not None and (lab != labels[k0]):
                if labels[k0] != "no fault":
                    segments.append((float(t[k0]), float(t[k - 1]), labels[k0]))
                k0 = None
            if k0 is None and k < len(t):
                k0 = k
        return labels, segments


def robot_signatures(robot, ft_frame: str | None = None, ft_axes=(0, 2), n_states: int = 5,
                     rng=0) -> tuple[list, dict]:
    """Signatures of actuator faults, collisions on each link and F/T-sensor faults.

    Residuals: the momentum residual ``r_M`` (one per joint) and, with ``ft_frame``, the
    adjoint residual ``r_F`` (one per sensor axis).  Computed from the generators' gains at
    random generic states: an actuator fault ``e_i`` gives ``(e_i, adj(J^T) e_i)``, a
    collision force ``F`` on a link (at its centre of mass) ``(J_c^T F, adj(J^T) J_c^T F)``,
    a sensor fault ``e_k`` ``(J^T e_k, det(J) e_k)``.

    Parameters
    ----------
    robot : Robot
    ft_frame : str, optional
        Frame of a force sensor.
    ft_axes : sequence of int
        Measured world force axes (0 = x, 1 = y, 2 = z), one per joint.
    n_states : int
        Number of random states.
    rng : int or numpy Generator

    Returns
    -------
    names : list of str
        Residual names, ``r_M[joint]`` then ``r_F[axis]``.
    signatures : dict fault -> tuple of 0/1
    """
    import casadi as ca

    from fditk.model.contact import body_frame_of_joint, contact_jacobian
    from fditk.residuals.ftsensor import ForceSensorResidual, adjugate

    gen = np.random.default_rng(rng)
    joints = robot.joint_names
    nv = robot.nv
    ft_axes = tuple(ft_axes)
    if ft_frame is not None and (len(ft_axes) != nv or not set(ft_axes) <= {0, 1, 2}):
        raise DetectionError(f"ft_axes={ft_axes}: the F/T adjoint residual needs one world "
                             f"force axis (0, 1, 2 for x, y, z) per joint, {nv} for robot "
                             f"{robot.name!r}", parameter="ft_axes")
    states = [robot.random_state(gen)[0] for _ in range(n_states)]
    ft = adj = None
    if ft_frame is not None:
        ft = ForceSensorResidual(robot, ft_frame, ft_axes)
        qs = ca.SX.sym("q", nv)
        adj = ca.Function("adjJT", [qs], [adjugate(ft.J(qs).T)], ["q"], ["adj"])
    names = [f"r_M[{j}]" for j in joints]
    if ft is not None:
        names += [f"r_F[{'xyz'[a]}]" for a in ft_axes]

    def with_ft(vM, q):
        if ft is None:
            return vM
        return np.concatenate([vM, np.array(adj(q)) @ vM])

    gains = {}
    for i, j in enumerate(joints):
        gains[f"actuator@{j}"] = (lambda q, i=i: with_ft(np.eye(nv)[i], q))
    F = gen.normal(size=3)
    for j in joints:
        link = body_frame_of_joint(robot, j)
        fn = contact_jacobian(robot, link)
        gains[f"collision@{link}"] = (lambda q, fn=fn: with_ft(np.array(fn(q)).T @ F, q))
    if ft is not None:
        for k, a in enumerate(ft_axes):
            def g(q, k=k):
                J = np.array(ft.J(q))
                e = np.eye(len(ft_axes))[k]
                return np.concatenate([J.T @ e, np.linalg.det(J) * e])
            gains[f"sensor@{'xyz'[a]}"] = g
    return names, signatures_from_gains(gains, states)
