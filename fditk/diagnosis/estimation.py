"""Least squares of the residual on effect responses, with block cross-validation.

With ``G`` the responses of the selected columns, the model with the effects has
the residual ``r(theta) = r + G theta``.  The log is cut into ``folds`` contiguous
blocks; per block and joint the Gram matrices of the weighted responses are kept,
so that every fit and held-out score of a set of candidates is a few small solves.
"""
from __future__ import annotations

import logging

import numpy as np

from fditk.model.effects_inertial import pseudo_inertia_min_eig

__all__ = ["solve", "solve_constrained", "certify", "FitProblem"]

logger = logging.getLogger("fditk")

#: Margin of the pseudo-inertia eigenvalues kept by the conic solve [kg m^2 / kg m / kg].
_PSD_MARGIN = 1e-9
#: Weight of the prior toward the URDF's inertial values, relative to the data (see _conic).
_PRIOR = 1e-3
#: Tolerance of the certificate on bounds and pseudo-inertia eigenvalues (relative).
_CERT_TOL = 1e-6
#: Ridge of the scaled (unit-diagonal) normal equations.
_RIDGE = 1e-10


def solve(A, b):
    """``theta = argmin |r + G theta|²`` from ``A = G^T G``, ``b = G^T r`` (tiny ridge)."""
    m = A.shape[0]
    ridge = 1e-10 * (np.trace(A) / max(m, 1) + 1e-300)
    return -np.linalg.solve(A + ridge * np.eye(m), b)


def _scaled(A, b):
    """Columns scaled to unit diagonal: ``A_s = D A D``, ``b_s = D b``, ``theta = D z``
    (``A (..., m, m)``, ``b (..., m)``: a stack of problems is scaled each on its own)."""
    d = np.sqrt(np.maximum(np.diagonal(A, axis1=-2, axis2=-1), 0.0))
    d = np.where(d > 1e-300, d, 1.0)
    return A / (d[..., :, None] * d[..., None, :]), b / d, 1.0 / d


def _bodies_ok(theta, bodies) -> bool:
    return all(pseudo_inertia_min_eig(base + theta[cols]) >= 0.0 for cols, base in bodies)


def solve_constrained(A, b, lo=None, hi=None, bodies=()):
    """The joint constrained least-squares estimate of every selected effect.

    ``theta = argmin theta^T A theta + 2 b^T theta`` subject to ``lo <= theta <= hi`` (each
    effect's domain: friction >= 0, armature >= 0, fs - fc >= 0, an actuator gain in its
    plausible band, a payload's mass >= 0) and, per inertial body ``(cols, base)``, the
    pseudo-inertia of ``base + theta[cols]`` positive semi-definite (Wensing, Kim and Slotine
    2017), with a weak prior toward ``base`` (the URDF's values) in directions the log does
    not determine.  Columns are scaled to a unit diagonal first, so logs of any size and
    parameters of any unit are equally conditioned.

    Bounds only: a bounded-variable least squares (exact, ``scipy.optimize.lsq_linear``,
    method ``bvls``).  With bodies whose pseudo-inertia that solution leaves indefinite: the
    convex problem (least squares + bounds + 4x4 PSD cones) solved by the interior-point
    conic solver Clarabel, called directly (a modelling layer such as cvxpy costs a
    compilation per solve, and a diagnosis solves hundreds of these small problems).

    Returns
    -------
    theta : (m,) array
    """
    m = A.shape[0]
    if m == 0:
        return np.zeros(0)
    As, bs, D = _scaled(A, b)
    lo = np.full(m, -np.inf) if lo is None else np.asarray(lo, float)
    hi = np.full(m, np.inf) if hi is None else np.asarray(hi, float)
    z = -np.linalg.solve(As + _RIDGE * np.eye(m), bs)
    th = D * z
    if np.any(th < lo) or np.any(th > hi):
        from scipy.optimize import lsq_linear

        R = np.linalg.cholesky(As + _RIDGE * np.eye(m)).T          # As = R^T R
        t = -np.linalg.solve(R.T, bs)
        res = lsq_linear(R, t, bounds=(lo / D, hi / D), method="bvls")
        th = D * res.x
    th = np.clip(th, lo, hi)
    if bodies and not _bodies_ok(th, bodies):
        th = _conic(As, bs, D, lo, hi, bodies)
    return th


#: svec of the pseudo-inertia (Clarabel's PSD triangle: upper triangle by columns,
#: off-diagonals times sqrt 2) as a linear map of ``(m, hx, hy, hz, ixx, ixy, ixz, iyy, iyz,
#: izz)``: J = [[tr(I)/2 - I, h], [h^T, m]].
_R2 = np.sqrt(2.0)
_SVEC = np.zeros((10, 10))
for _row, _coef in enumerate([
        {4: -0.5, 7: 0.5, 9: 0.5},          # J00
        {5: -_R2},                           # J01
        {4: 0.5, 7: -0.5, 9: 0.5},          # J11
        {6: -_R2},                           # J02
        {8: -_R2},                           # J12
        {4: 0.5, 7: 0.5, 9: -0.5},          # J22
        {1: _R2},                            # J03
        {2: _R2},                            # J13
        {3: _R2},                            # J23
        {0: 1.0}]):                          # J33
    for _col, _v in _coef.items():
        _SVEC[_row, _col] = _v
_SVEC_EYE = np.array([1.0, 0, 1.0, 0, 0, 1.0, 0, 0, 0, 1.0])


def _csc(M):
    """``scipy.sparse.csc_matrix(M)`` of a dense ``M`` (the same arrays: its non-zeros by
    column, rows ascending), built from them directly (a tenth of the time)."""
    from scipy import sparse

    nz = M.T != 0
    indptr = np.zeros(M.shape[1] + 1, dtype=np.int32)
    np.cumsum(nz.sum(axis=1), out=indptr[1:])
    return sparse.csc_matrix((M.T[nz], np.nonzero(nz)[1].astype(np.int32), indptr),
                             shape=M.shape)


def _conic(As, bs, D, lo, hi, bodies):
    """Least squares + bounds + pseudo-inertia PSD cones, solved by Clarabel.

    In the scaled coordinates ``z`` (``theta = D z``): minimise ``z^T A_s z + 2 b_s^T z``
    plus a weak prior ``mu |theta_I|²`` on each body's rotational-inertia correction (it
    decides only directions the log leaves free), subject to ``lo <= D z <= hi`` and
    ``svec(J(base + D z)) - margin svec(1)`` in the PSD cone.
    """
    import clarabel

    m = As.shape[0]
    P = As + _RIDGE * np.eye(m)
    # the prior, per group of a body's parameters (mass, first moment, inertia): a weight of
    # _PRIOR times the best-determined direction of the group, so it decides only the
    # directions the log leaves (nearly) free, and pulls them to the URDF's values
    info = 1.0 / D ** 2                               # diag of A: data information
    for cols, _ in bodies:
        cols = np.asarray(cols)
        for grp in (cols[:1], cols[1:4], cols[4:10]):
            lam = _PRIOR * info[grp].max()
            P[grp, grp] += lam * D[grp] ** 2
    rows_A, rows_b, cones = [], [], []
    fin_lo, fin_hi = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    for idx, sign, bound in ((fin_lo, -1.0, lo), (fin_hi, 1.0, hi)):
        if idx.size:
            Ab = np.zeros((idx.size, m))
            Ab[np.arange(idx.size), idx] = sign * D[idx]
            rows_A.append(Ab)
            rows_b.append(sign * bound[idx])
    if rows_A:
        cones.append(clarabel.NonnegativeConeT(sum(len(r) for r in rows_b)))
    for cols, base in bodies:
        cols = np.asarray(cols)
        Ab = np.zeros((10, m))
        Ab[:, cols] = -_SVEC * D[cols]
        rows_A.append(Ab)
        rows_b.append(_SVEC @ base - _PSD_MARGIN * _SVEC_EYE)
        cones.append(clarabel.PSDTriangleConeT(4))
    A = _csc(np.vstack(rows_A))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(_csc(np.triu(2.0 * P)), 2.0 * bs, A,
                                    np.concatenate(rows_b), cones, settings)
    sol = solver.solve()
    x = np.asarray(sol.x, float)
    if x.size != m or not np.all(np.isfinite(x)):
        logger.debug("conic solve failed: %s", sol.status)
        return np.clip(D * np.linalg.lstsq(As, -bs, rcond=None)[0], lo, hi)
    return np.clip(D * x, lo, hi)


def certify(theta, lo, hi, bodies) -> list:
    """What keeps an estimate from being physical: each bound it violates and each body
    whose pseudo-inertia has a negative eigenvalue (empty: certified)."""
    th = np.asarray(theta, float)
    out = []
    tol = _CERT_TOL * np.maximum(1.0, np.abs(th))
    for i in np.flatnonzero((th < lo - tol) | (th > hi + tol)):
        out.append(f"coordinate {i} = {th[i]:.4g} outside [{lo[i]:g}, {hi[i]:g}]")
    for cols, base in bodies:
        x = base + th[cols]
        lam = pseudo_inertia_min_eig(x)
        if lam < -_CERT_TOL * max(abs(x[0]) + abs(x[4:]).sum(), 1e-9):
            out.append(f"pseudo-inertia eigenvalue {lam:.3g} < 0")
    return out


class FitProblem:
    """The working data of one diagnosis: candidates, responses, weights and Gram matrices.

    Parameters
    ----------
    cands : list of Candidate
        With their global column ids set.
    per_joint : list of (ids, R)
        Per joint, the column ids acting on it and their low-passed responses ``(n, len(ids))``.
    rf : (n, nv) array, N m
        The low-passed residual being explained.
    w : (nv,) array, 1/(N m)
        Joint weights (inverse residual RMS).
    folds : int
        Contiguous blocks for cross-validation.
    bodies : list of (cols, base), optional
        Inertial bodies (global column ids of ``m, m c, I_origin`` and the body's own
        parameters) whose pseudo-inertia every estimate keeps PSD.

    Every estimate is the joint constrained one (:func:`solve_constrained`): within each
    effect's bounds and with every body physical.
    """

    def __init__(self, cands, per_joint, rf, w, folds, bodies=None):
        self.cands = cands
        P = sum(c.ncols for c in cands)
        self.lo, self.hi = np.full(P, -np.inf), np.full(P, np.inf)
        for c in cands:
            lo, hi = c.cls.linear_bounds(**c.fixed)
            if c.band is not None:       # a band set by the robot and the log (armature)
                lo, hi = np.maximum(lo, c.band[0]), np.minimum(hi, c.band[1])
            self.lo[c.cols], self.hi[c.cols] = lo, hi
        #: inertial bodies: (global column ids, base parameters)
        self.bodies = list(bodies or [])
        self.per_joint = per_joint
        self.rf = rf
        self.w = w
        self.folds = folds
        self.n_samples = rf.shape[0]
        self.regram()

    def regram(self):
        """Per fold and joint, the Gram matrices of the weighted responses, embedded in the
        global column space: ``A (F, nv, P, P)``, ``b (F, nv, P)``, ``c (F, nv)``."""
        n, nv = self.rf.shape
        F = self.folds
        P = sum(c.ncols for c in self.cands)
        edges = np.linspace(0, n, F + 1).astype(int)
        A = np.zeros((F, nv, P, P))
        b = np.zeros((F, nv, P))
        c = np.zeros((F, nv))
        for i, (ids, R) in enumerate(self.per_joint):
            w = self.w[i]
            for f in range(F):
                lo, hi = edges[f], edges[f + 1]
                Rf, rf = R[lo:hi] * w, self.rf[lo:hi, i] * w
                A[f, i][np.ix_(ids, ids)] = Rf.T @ Rf
                b[f, i, ids] = Rf.T @ rf
                c[f, i] = rf @ rf
        self.A, self.b, self.c = A, b, c
        self.A_tot = A.sum(axis=1)          # (F, P, P): all joints
        self.b_tot = b.sum(axis=1)
        self._cos = {}
        self._scores = {}

    def solve(self, cols, A, b):
        """The constrained estimate of the global columns ``cols`` from their Gram data."""
        cols = np.asarray(cols, dtype=int)
        return solve_constrained(A, b, self.lo[cols], self.hi[cols], self.local_bodies(cols))

    def solve_many(self, cols, A, b):
        """:meth:`solve` of each ``A[f], b[f]`` (``(F, m, m)``, ``(F, m)``): the unconstrained
        solutions in one batched solve (the same LAPACK calls, the same numbers), the
        constrained one only where they leave the bounds or a body indefinite."""
        cols = np.asarray(cols, dtype=int)
        lo, hi = self.lo[cols], self.hi[cols]
        As, bs, D = _scaled(A, b)
        th = D * -np.linalg.solve(As + _RIDGE * np.eye(cols.size), bs[..., None])[..., 0]
        bodies = self.local_bodies(cols)
        out = np.empty_like(th)
        for f in range(th.shape[0]):
            if (np.any(th[f] < lo) or np.any(th[f] > hi)
                    or (bodies and not _bodies_ok(th[f], bodies))):
                out[f] = self.solve(cols, A[f], b[f])
            else:
                out[f] = th[f]
        return out

    def is_body(self, k) -> bool:
        """Whether candidate k's columns form an inertial body (pseudo-inertia kept PSD)."""
        cols = set(self.cands[k].cols)
        return any(set(bc) <= cols for bc, _ in self.bodies)

    def local_bodies(self, cols):
        pos = {g: i for i, g in enumerate(cols)}
        return [(np.array([pos[g] for g in bc]), base) for bc, base in self.bodies
                if all(g in pos for g in bc)]

    def unconstrained(self, cols):
        """The plain least-squares estimate of ``cols`` (for findings outside a domain)."""
        cols = np.asarray(cols, dtype=int)
        return solve(self.A_tot[:, cols][:, :, cols].sum(axis=0), self.b_tot[:, cols].sum(axis=0))

    def cols(self, S):
        """Global column ids of the candidates ``S``."""
        return np.array([g for k in S for g in self.cands[k].cols], dtype=int)

    def fit(self, cols):
        """Least squares over the whole log: theta for the global columns ``cols``."""
        cols = np.asarray(cols, dtype=int)
        if cols.size == 0:
            return np.zeros(0)
        A = self.A_tot[:, cols][:, :, cols].sum(axis=0)
        b = self.b_tot[:, cols].sum(axis=0)
        return self.solve(cols, A, b)

    def gram(self, cols):
        """``G^T G`` of the weighted responses of ``cols`` over the whole log."""
        cols = np.asarray(cols, dtype=int)
        return self.A_tot[:, cols][:, :, cols].sum(axis=0)

    def scores_folds(self, S, constrained=True):
        """Held-out SSE per fold and joint ``(folds, nv)``, train SSE per joint, theta
        (``constrained=False``: of the plain least squares, for findings).

        Remembered per ordered set until the Gram matrices change (a diagnosis scores the
        same sets again: the selection's current set, the rejected candidates, the
        shares)."""
        key = (tuple(int(k) for k in S), bool(constrained))
        if key not in self._scores:
            if constrained:
                self._scores[key] = self._scores_folds(S)
            else:
                lo, hi, bodies = self.lo, self.hi, self.bodies
                self.lo, self.hi = np.full_like(lo, -np.inf), np.full_like(hi, np.inf)
                self.bodies = []
                try:
                    self._scores[key] = self._scores_folds(S)
                finally:
                    self.lo, self.hi, self.bodies = lo, hi, bodies
        return tuple(x.copy() for x in self._scores[key])

    def _scores_folds(self, S):
        cols = self.cols(S)
        F = self.folds
        if cols.size == 0:
            return self.c.copy(), self.c.sum(axis=0), np.zeros(0)
        At = self.A_tot[:, cols][:, :, cols]               # (F, m, m)
        bt = self.b_tot[:, cols]                           # (F, m)
        Aall, ball = At.sum(axis=0), bt.sum(axis=0)
        th_f = self.solve_many(cols, Aall[None] - At, ball[None] - bt)        # (F, m)
        Aij = self.A[:, :, cols][:, :, :, cols]            # (F, nv, m, m)
        bij = self.b[:, :, cols]                           # (F, nv, m)
        cv = (self.c + 2 * np.einsum("fim,fm->fi", bij, th_f)
              + np.einsum("fm,fimn,fn->fi", th_f, Aij, th_f))
        th = self.solve(cols, Aall, ball)
        tr = (self.c.sum(axis=0) + 2 * bij.sum(axis=0) @ th
              + np.einsum("m,imn,n->i", th, Aij.sum(axis=0), th))
        return cv, tr, th

    def scores(self, S):
        """Held-out SSE per joint (summed over folds), train SSE per joint, theta."""
        cv_f, tr, th = self.scores_folds(S)
        return cv_f.sum(axis=0), tr, th

    def current_residual(self, S):
        """The low-passed residual with the candidates ``S`` at their fit, ``(n, nv)``."""
        cols = list(self.cols(S))
        th = self.fit(cols)
        pos = {g: k for k, g in enumerate(cols)}
        e = self.rf.copy()
        for i, (ids, R) in enumerate(self.per_joint):
            loc = [k for k, g in enumerate(ids) if g in pos]
            if loc:
                e[:, i] += R[:, loc] @ th[[pos[ids[k]] for k in loc]]
        return e

    def cos(self, k1, k2):
        """Largest |cosine| between two single-joint candidates' responses (cached)."""
        key = (min(k1, k2), max(k1, k2))
        if key not in self._cos:
            c1, c2 = self.cands[k1], self.cands[k2]
            i = c1.joints_idx[0]
            ids, R = self.per_joint[i]
            where = {g: j for j, g in enumerate(ids)}
            qx, _ = np.linalg.qr(R[:, [where[g] for g in c1.cols]])
            qy, _ = np.linalg.qr(R[:, [where[g] for g in c2.cols]])
            self._cos[key] = float(np.linalg.svd(qx.T @ qy, compute_uv=False).max())
        return self._cos[key]

    def replace_columns(self, i, cand, R_new):
        """Replace the responses of ``cand`` on joint ``i`` (e.g. at a refined ``vs``)."""
        ids, R = self.per_joint[i]
        where = {g: j for j, g in enumerate(ids)}
        R[:, [where[g] for g in cand.cols]] = R_new
        self._scores = {}
