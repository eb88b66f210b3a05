"""The model's systematic error, learned on nominal runs and taken off the residual.

What a rigid-body model gets wrong is mostly linear in a few physical terms: a mass or
inertia error in the accelerations and the gravity torque, friction in ``q̇`` and
``tanh(q̇ / v)``, an actuator gain error in ``τ``, an offset.  On fault-free runs the residual
is that error seen through the observer (``K/(s+K)``, or ``K K2/((s+K)(s+K2))``), so

    r_j ≈ H_j(s) Φ_j θ_j,      Φ_j = [q̈_j, q̇_j, tanh(q̇_j / v), τ_j, g_j(q), 1]

(the joint's own terms, ``g`` the model's gravity torque; cross-joint terms are collinear
on one trajectory and do not transfer to another)

with ``H`` the observer and ``θ`` per joint fitted by ridge-regularised least squares on the
nominal runs (their known fault windows and start-ups left out).  The monitored residual
becomes ``r - H Φ θ``: a motion phase the model gets wrong on every run (the acrobot's
2.9-3.9 s) stops looking like a fault, and what remains is closer to the noise.

The thresholds must be set on what the compensation leaves on data it was *not* fitted on:
:func:`cross_fitted` predicts each nominal log with ``θ`` fitted on the others (two halves
of the log when there is one), so the thresholds see the out-of-sample error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fditk.errors import DetectionError

__all__ = ["ModelErrorCompensator", "cross_fitted", "VELOCITY_SCALE", "RIDGE_GRID", "StateErrorTable"]

#: Ridge weights tried by the validation.
RIDGE_GRID = (1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)
#: Velocity scale of the Coulomb-like regressor ``tanh(q̇ / v)`` [rad/s].
VELOCITY_SCALE = 0.05


@dataclass
class ModelErrorCompensator:
    """Fitted prediction of the residual's model error (see the module).

    Parameters
    ----------
    robot : Robot
        The model the residual runs on.
    gain, filter_gain : float or (nv,) array, 1/s
        The observer's ``K`` (and ``K2``); the regressors pass through the same filter
        (the slowest joint's gain when they differ per joint).
    ridge : float, optional
        Ridge weight, relative to the mean squared regressor; default: chosen per joint
        from :data:`RIDGE_GRID` by two-fold validation on the two halves of the data.

    Attributes
    ----------
    theta_ : (m, nv) array
        Coefficients per joint (after :meth:`fit`), in the order of Φ.
    """

    robot: object
    gain: object = 50.0
    filter_gain: object = None
    ridge: float | None = None

    def regressors(self, t, q, dq, tau) -> np.ndarray:
        """``(n, 6, nv)`` regressors ``H_j Φ_j`` filtered by each joint's observer."""
        import pinocchio as pin

        from fditk.fdi.adaptive import ACCELERATION_BANDWIDTH
        from fditk.residuals.filtered import lowpass

        t = np.asarray(t, float)
        q, dq, tau = (np.asarray(x, float) for x in (q, dq, tau))
        v = lowpass(t, dq, ACCELERATION_BANDWIDTH)
        acc = np.zeros_like(v)
        if len(t) > 1:
            acc[1:] = np.diff(v, axis=0) / np.diff(t)[:, None]
        model = self.robot.model
        data = model.createData()
        grav = np.array([np.array(pin.computeGeneralizedGravity(model, data, qk))
                         for qk in q]) if len(t) else np.zeros_like(q)
        nv = q.shape[1]
        ones = np.ones(len(t))
        out = np.empty((len(t), 6, nv))
        for jj in range(nv):
            # the joint's own terms: cross-joint terms are collinear on one trajectory
            # and do not transfer to another
            phi = np.column_stack([acc[:, jj], dq[:, jj], np.tanh(dq[:, jj] / VELOCITY_SCALE),
                                   tau[:, jj], grav[:, jj], ones])
            K = np.broadcast_to(np.asarray(self.gain, float), (nv,))[jj]
            K2 = (None if self.filter_gain is None else
                  np.broadcast_to(np.asarray(self.filter_gain, float), (nv,))[jj])
            y = lowpass(t, phi, float(K))
            out[:, :, jj] = y if K2 is None else lowpass(t, y, float(K2))
        return out

    def fit(self, parts) -> "ModelErrorCompensator":
        """Fit on nominal data.

        Parameters
        ----------
        parts : sequence of (Phi, r, keep)
            Per log: :meth:`regressors` ``(n, m)``, the residual ``(n, nv)`` and the samples
            to use ``(n,)`` bool.

        Returns
        -------
        self
        """
        X = np.concatenate([p[0][p[2]] for p in parts])       # (N, m, nv)
        Y = np.vstack([p[1][p[2]] for p in parts])             # (N, nv)
        N, m, nv = X.shape
        if N < 2 * m:
            raise DetectionError(f"too little nominal data to learn the model's error: "
                                 f"{N} samples for {m} regressors")
        self.theta_ = np.zeros((m, nv))
        self.ridge_ = np.zeros(nv)
        half = np.arange(N) < N // 2
        for jj in range(nv):
            Xj = X[:, :, jj]
            s = np.sqrt(np.mean(Xj ** 2, axis=0)) + 1e-12
            Xs = Xj / s
            y = Y[:, jj]
            # the ridge weight by two-fold validation on contiguous halves (the motion's
            # phases): collinear regressors fit one trajectory perfectly and transfer badly
            grid = [self.ridge] if self.ridge is not None else list(RIDGE_GRID)
            best = None
            for lam in grid:
                err = 0.0
                for a in (half, ~half):
                    A = Xs[a].T @ Xs[a] + lam * a.sum() * np.eye(m)
                    th = np.linalg.solve(A, Xs[a].T @ y[a])
                    err += float(np.sum((y[~a] - Xs[~a] @ th) ** 2))
                if best is None or err < best[0]:
                    best = (err, lam)
            lam = best[1]
            A = Xs.T @ Xs + lam * N * np.eye(m)
            self.theta_[:, jj] = np.linalg.solve(A, Xs.T @ y) / s
            self.ridge_[jj] = lam
        return self

    def predict(self, Phi) -> np.ndarray:
        """``(n, nv)`` predicted model error on the residual [N m]."""
        return np.einsum("nmj,mj->nj", Phi, self.theta_)


def cross_fitted(comp: ModelErrorCompensator, parts) -> list:
    """Each log's residual minus the error predicted by a fit on the *other* logs (with one
    log: each half predicted from the other half).  Returns the compensated residuals."""
    if len(parts) >= 2:
        out = []
        for u in range(len(parts)):
            c = ModelErrorCompensator(comp.robot, comp.gain, comp.filter_gain, comp.ridge)
            c.fit([p for v, p in enumerate(parts) if v != u])
            out.append(parts[u][1] - c.predict(parts[u][0]))
        return out
    Phi, r, keep = parts[0]
    n = len(keep)
    half = np.arange(n) < n // 2
    out = np.empty_like(r)
    for a in (half, ~half):
        c = ModelErrorCompensator(comp.robot, comp.gain, comp.filter_gain, comp.ridge)
        c.fit([(Phi, r, keep & ~a)])
        out[a] = r[a] - c.predict(Phi[a])
    return [out]


class StateErrorTable:
    """The model's error on the residual as a table over the state: the mean nominal
    residual of the ``n_neighbors`` nearest nominal samples in a feature space of the joint
    angles (as cos, sin), velocities and the observer-filtered velocities and torques
    (:meth:`features_of`).  Non-parametric where :class:`ModelErrorCompensator` is linear
    in physical terms: it captures an error of any shape that repeats in the same motion
    phase (the issue's "table over state regions"), at the price of needing nominal runs
    that visit the monitored states.

    Parameters
    ----------
    n_neighbors : int
        >= 1.
    """

    def __init__(self, n_neighbors: int = 10):
        self.n_neighbors = n_neighbors

    @staticmethod
    def features_of(t, q, dq, tau, gain, filter_gain=None) -> np.ndarray:
        """``(n, 4 nv + nv)`` features: cos q, sin q, dq / 5, and dq / 5, tau through the
        observer's overall time constant (``K K2 / (K + K2)`` for the second-order one)."""
        from fditk.residuals.filtered import lowpass

        k = float(np.min(gain))
        if filter_gain is not None:
            k2 = float(np.min(filter_gain))
            k = k * k2 / (k + k2)
        q, dq, tau = (np.asarray(x, float) for x in (q, dq, tau))
        return np.column_stack([np.cos(q), np.sin(q), dq / 5.0, lowpass(t, dq, k) / 5.0,
                                lowpass(t, tau, k)])

    def fit(self, parts) -> "StateErrorTable":
        """``parts``: per nominal log ``(features, r, keep)``; returns ``self``."""
        from scipy.spatial import cKDTree

        if int(self.n_neighbors) != self.n_neighbors or self.n_neighbors < 1:
            raise DetectionError(f"n_neighbors must be an integer >= 1 (e.g. 10), got "
                                 f"{self.n_neighbors!r}")
        X = np.vstack([p[0][p[2]] for p in parts])
        Y = np.vstack([p[1][p[2]] for p in parts])
        if X.shape[0] < self.n_neighbors:
            raise DetectionError(f"too little nominal data for the state table: "
                                 f"{X.shape[0]} samples for {self.n_neighbors} neighbours")
        self.tree_ = cKDTree(X)
        self.values_ = Y
        return self

    def predict(self, features) -> np.ndarray:
        """``(n, nv)`` predicted model error on the residual [N m]."""
        _, i = self.tree_.query(np.asarray(features, float), int(self.n_neighbors))
        i = np.asarray(i).reshape(len(features), -1)
        return self.values_[i].mean(axis=1)
