"""Least squares of the residual on effect responses, with block cross-validation.

With ``G`` the responses of the selected columns, the model with the effects has
the residual ``r(theta) = r + G theta``.  The log is cut into ``folds`` contiguous
blocks; per block and joint the Gram matrices of the weighted responses are kept,
so that every fit and held-out score of a set of candidates is a few small solves.
"""
from __future__ import annotations

import numpy as np

__all__ = ["solve", "FitProblem"]


def solve(A, b):
    """``theta = argmin |r + G theta|²`` from ``A = G^T G``, ``b = G^T r`` (tiny ridge)."""
    m = A.shape[0]
    ridge = 1e-10 * (np.trace(A) / max(m, 1) + 1e-300)
    return -np.linalg.solve(A + ridge * np.eye(m), b)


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
    """

    def __init__(self, cands, per_joint, rf, w, folds):
        self.cands = cands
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
        return solve(A, b)

    def gram(self, cols):
        """``G^T G`` of the weighted responses of ``cols`` over the whole log."""
        cols = np.asarray(cols, dtype=int)
        return self.A_tot[:, cols][:, :, cols].sum(axis=0)

    def scores_folds(self, S):
        """Held-out SSE per fold and joint ``(folds, nv)``, train SSE per joint, theta."""
        cols = self.cols(S)
        F = self.folds
        if cols.size == 0:
            return self.c.copy(), self.c.sum(axis=0), np.zeros(0)
        At = self.A_tot[:, cols][:, :, cols]               # (F, m, m)
        bt = self.b_tot[:, cols]                           # (F, m)
        Aall, ball = At.sum(axis=0), bt.sum(axis=0)
        th_f = np.stack([solve(Aall - At[f], ball - bt[f]) for f in range(F)])   # (F, m)
        Aij = self.A[:, :, cols][:, :, :, cols]            # (F, nv, m, m)
        bij = self.b[:, :, cols]                           # (F, nv, m)
        cv = (self.c + 2 * np.einsum("fim,fm->fi", bij, th_f)
              + np.einsum("fm,fimn,fn->fi", th_f, Aij, th_f))
        th = solve(Aall, ball)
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
