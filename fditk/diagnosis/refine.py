"""Refinement of the selected effects' fixed non-linear parameters (a Stribeck velocity)
by a 1-D search.  (A payload's rotational inertia and a link's correction are linear
coordinates of the joint estimate, kept physical by its pseudo-inertia cones:
:func:`~fditk.diagnosis.estimation.solve_constrained`.)"""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.regressors import Candidate, joint_responses, regressor_function
from fditk.diagnosis.signals import lowpass

__all__ = ["refine_grid"]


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
