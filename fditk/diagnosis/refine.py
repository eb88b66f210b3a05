"""Refinement of the selected effects' non-linear parameters: a Stribeck velocity by a
1-D search, a shape parameter (Coulomb friction's transition velocity) by a profile.  (A payload's rotational inertia and a link's correction are linear
coordinates of the joint estimate, kept physical by its pseudo-inertia cones:
:func:`~fditk.diagnosis.estimation.solve_constrained`.)"""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.regressors import Candidate, joint_responses
from fditk.diagnosis.signals import zero_phase_lowpass

__all__ = ["refine_grid", "profile_shapes"]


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
        grid = [p for p in c.fixed if p in c.cls.grid]
        if not grid:
            continue
        par, = grid
        i = c.joints_idx[0]
        others = [s for s in S if s != k]

        def columns(logx, c=c, i=i, par=par):
            cc = Candidate(c.name, c.joint, c.cls, c.ncols, [i], {par: float(np.exp(logx))})
            return _per_log(lambda lg: zero_phase_lowpass(lg.t, joint_responses(
                dyn, [cc], lg, K, method, [i])[:, 0], K), logs)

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


def _grid_columns(dyn, logs, c, par, values, K, method):
    """Low-passed responses of candidate ``c`` on its joint at each of ``values`` of its
    shape parameter ``par``: ``(n, len(values))`` (one regressor for all of them)."""
    i = c.joints_idx[0]
    tmp = [Candidate(c.name, c.joint, c.cls, c.ncols, [i], {**c.fixed, par: float(v)})
           for v in values]
    return _per_log(lambda lg: zero_phase_lowpass(lg.t, joint_responses(
        dyn, tmp, lg, K, method, [i])[:, 0], K), logs)


def _joint_fixed(problem, S, k):
    """Candidate k's joint ``i``, the residual there with every effect of ``S`` but the
    single-joint ones on ``i`` at their fit, and those single-joint effects' responses
    (all but k's)."""
    c = problem.cands[k]
    i = c.joints_idx[0]
    cols = problem.cols(S)
    th = problem.fit(cols)
    pos = {g: n for n, g in enumerate(cols)}
    ids, R = problem.per_joint[i]
    where = {g: n for n, g in enumerate(ids)}
    local = [s for s in S if problem.cands[s].single and problem.cands[s].joints_idx == [i]]
    fixed_cols = [g for s in S if s not in local for g in problem.cands[s].cols if g in where]
    e = problem.rf[:, i].copy()
    if fixed_cols:
        e += R[:, [where[g] for g in fixed_cols]] @ th[[pos[g] for g in fixed_cols]]
    X = [R[:, [where[g] for g in problem.cands[s].cols]] for s in local if s != k]
    X = np.hstack(X) if X else np.zeros((len(e), 0))
    return i, e, X


def _sse(e, X, Rk):
    A = np.hstack([X, Rk])
    th, *_ = np.linalg.lstsq(A, -e, rcond=None)
    return float(np.sum((e + A @ th) ** 2))


def profile_shapes(problem, dyn, logs, S, K, method, only=None) -> dict:
    """Estimate the shape parameters (``cls.shape``) of the selected effects by profile.

    For each, the joint's residual is refitted with the effect's responses at every value
    of its declared grid (the joint's other single-joint effects refitted with it, the
    effects acting on several joints held at their fit); the best value and its two
    neighbours fit a parabola in ``log(value)`` whose vertex, when it fits better, is the
    estimate (within the grid's range: the parameter's plausible domain).  The responses at
    the estimate replace the candidate's, and the Gram matrices are rebuilt.

    ``only``: the candidate ids to profile (default every one of ``S`` with a shape).

    Returns
    -------
    dict
        ``{candidate id: {"parameter", "value", "grid_best", "profile"}}`` for every
        effect profiled (``profile`` the SSE at each grid value).
    """
    out = {}
    for k in S:
        c = problem.cands[k]
        if not c.single or not c.cls.shape or (only is not None and k not in only):
            continue
        for par, values in c.cls.shape.items():
            values = np.asarray(values, float)
            i, e, X = _joint_fixed(problem, S, k)
            G = _grid_columns(dyn, logs, c, par, values, K, method)
            sse = np.array([_sse(e, X, G[:, [g]]) for g in range(len(values))])
            b = int(np.argmin(sse))
            best, R_best, sse_best = values[b], G[:, [b]], sse[b]
            if 0 < b < len(values) - 1:
                x = np.log(values[b - 1:b + 2])
                a2, a1, _ = np.polyfit(x, sse[b - 1:b + 2], 2)
                if a2 > 0:
                    v = float(np.exp(np.clip(-a1 / (2 * a2), x[0], x[2])))
                    Rv = _grid_columns(dyn, logs, c, par, [v], K, method)
                    s_v = _sse(e, X, Rv)
                    if s_v < sse_best:
                        best, R_best, sse_best = v, Rv, s_v
            problem.replace_columns(i, c, R_best)
            c.fixed = {**c.fixed, par: float(best)}
            out[k] = {"parameter": par, "value": float(best), "grid_best": float(values[b]),
                      "profile": [float(x) for x in sse]}
    if out:
        problem.regram()
    return out
