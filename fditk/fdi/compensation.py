"""The model's systematic error, learned on nominal runs and taken off the residual.

What a rigid-body model gets wrong is mostly linear in a few physical terms: a mass or
inertia error in the accelerations and the gravity torque, friction in ``q̇`` and
``tanh(q̇ / v)``, an actuator gain error in ``τ``, an offset.  On fault-free runs the residual
is that error seen through the observer (``K/(s+K)``, or ``K K2/((s+K)(s+K2))``), so

    r ≈ H(s) Φ θ

with ``H`` the observer and ``θ`` fitted by ridge-regularised least squares on the nominal
runs (their known fault windows and start-ups left out).  Two sets of terms Φ
(``ModelErrorCompensator(terms=...)``):

``"joint"`` (the default)
    Each joint's own terms, ``Φ_j = [q̈_j, q̇_j, tanh(q̇_j / v), τ_j, g_j(q), 1]`` (``g`` the
    model's gravity torque), with ``θ_j`` per joint: a curve fit that does not know how the
    joints couple.
``"regressor"``
    A re-identification of the model's parameters: the robot's full inertial-parameter
    regressor ``Y(q, q̇, q̈)`` (``pin.computeJointTorqueRegressor``, ``τ = Y π`` for the 10
    standard parameters ``π`` of every body), whose ``θ`` is *one* correction ``Δπ`` shared
    by all joints, plus per joint a rotor inertia (``q̈_j``), viscous and Coulomb friction
    (``q̇_j``, ``tanh(q̇_j / v)`` at the scales of :data:`FRICTION_SCALES`), an offset and,
    by default, an actuator gain error (``τ_j``; :data:`DEFAULT_EXTRA`, other
    non-rigid-body terms in :data:`EXTRA_TERMS`).  ``q̇`` and ``q̈`` in ``Y`` are the
    low-passed velocity and its derivative (as for the joint's terms), ``q`` as logged.
    Columns that are zero or collinear on the nominal data (the parameters the motion
    cannot tell apart: only the base parameters are identifiable) are dropped (pivoted QR);
    each joint's rows are weighted by 1 / the RMS of its residual; the ridge shrinks the
    rigid-body correction, hardly the per-joint terms (:data:`PER_JOINT_PENALTY`).  Being
    the model's own structure, the correction transfers to another trajectory **as far as
    the nominal runs excited the parameters it corrects**: fitted on a slow motion near one
    posture, the offsets and friction terms can take the place of a gravity error (they are
    nearly collinear there), which then does not transfer.

The monitored residual becomes ``r - H Φ θ``: a motion phase the model gets wrong on every
run (the acrobot's 2.9-3.9 s) stops looking like a fault, and what remains is closer to the
noise.

The thresholds must be set on what the compensation leaves on data it was *not* fitted on:
:func:`cross_fitted` predicts each nominal log with ``θ`` fitted on the others (two halves
of the log when there is one), so the thresholds see the out-of-sample error.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fditk.errors import DetectionError

__all__ = ["ModelErrorCompensator", "cross_fitted", "compensation_learner", "held_out_errors", "VELOCITY_SCALE", "RIDGE_GRID",
           "FRICTION_SCALES", "TERMS", "EXTRA_TERMS", "DEFAULT_EXTRA", "PER_JOINT_PENALTY",
           "StateErrorTable"]

#: Ridge weights tried by the validation.
RIDGE_GRID = (1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)
#: Velocity scale of the Coulomb-like regressor ``tanh(q̇ / v)`` of ``terms="joint"`` [rad/s].
VELOCITY_SCALE = 0.05
#: Velocity scales of the two Coulomb-like regressors of ``terms="regressor"`` [rad/s]: a
#: sharp one (Coulomb friction) and a wide one (a friction that saturates slowly, Stribeck).
FRICTION_SCALES = (0.05, 0.5)
#: The sets of terms (see the module).
TERMS = ("joint", "regressor")
#: Non-rigid-body terms ``terms="regressor"`` may add per joint (``extra=``): ``"tau"`` an
#: actuator gain error (``τ_j``), ``"dtau"`` a torque lag (``dτ_j/dt``), ``"drag"`` a
#: quadratic damping (``q̇_j |q̇_j|``).
EXTRA_TERMS = ("tau", "dtau", "drag")
#: The extra terms of ``terms="regressor"`` when ``extra`` is not given: the actuator gain
#: (on the real pendubot the drivers report 0.87-0.89 of the command delivered, and the
#: term lowers the held-out error, peaks most: ``benchmarks/bench_compensation.py``).
DEFAULT_EXTRA = ("tau",)
#: Ridge weight on the per-joint terms of ``terms="regressor"`` (rotor inertia, friction,
#: offset, gain) relative to the one on the rigid-body correction: they are few and well
#: determined, so they explain what they can and the correction of the inertial parameters
#: the rest.  With the same weight on all columns the ridge spreads an error the gain alone
#: explains (the simulated UR5's links all 15 % heavier: the error is 0.15 x the model's own
#: torque) over ~60 rigid-body columns, and that does not transfer to another trajectory
#: (``benchmarks/bench_compensation.py --arm``: 0.115 instead of 0.007 N m on
#: shoulder_lift_joint).  Not 0: the matrix stays well conditioned.
PER_JOINT_PENALTY = 1e-6
#: Relative size below which a column of the scaled regressor counts as zero, or as a
#: combination of the columns before it (pivoted QR).
COLLINEAR_TOL = 1e-8


@dataclass
class ModelErrorCompensator:
    """Fitted prediction of the residual's model error (see the module).

    Parameters
    ----------
    robot : Robot
        The model the residual runs on.
    gain, filter_gain : float or (nv,) array, 1/s
        The observer's ``K`` (and ``K2``); each joint's regressors pass through its filter.
    ridge : float, optional
        Ridge weight, relative to the mean squared regressor; default: chosen from
        :data:`RIDGE_GRID` by two-fold validation on the two halves of the data (per joint
        for ``terms="joint"``, once for the shared ``θ`` of ``terms="regressor"``).
    terms : {"joint", "regressor"}
        The terms Φ (see the module): each joint's own terms (default), or the robot's
        inertial-parameter regressor with friction and offsets per joint.
    extra : sequence of str, optional
        With ``terms="regressor"``: non-rigid-body terms per joint from
        :data:`EXTRA_TERMS`; default :data:`DEFAULT_EXTRA` (the actuator gain), ``()`` for
        the rigid bodies, rotor inertia, friction and offsets alone.

    Attributes
    ----------
    theta_ : (m, nv) array
        Coefficients per joint (after :meth:`fit`), in the order of :attr:`names_` (with
        ``terms="regressor"`` every column is the same shared ``θ``; dropped columns 0).
    names_ : list of str
        The m terms (after :meth:`regressors`).
    kept_ : (m,) bool array
        ``terms="regressor"``: the columns the fit kept (not zero nor collinear).
    """

    robot: object
    gain: object = 50.0
    filter_gain: object = None
    ridge: float | None = None
    terms: str = "joint"
    extra: tuple | None = None

    def _check(self) -> tuple:
        """The checked options; returns the extra terms in use."""
        if self.terms not in TERMS:
            raise DetectionError(f"terms must be one of {', '.join(map(repr, TERMS))}, got "
                                 f"{self.terms!r}")
        if self.extra is None:
            return DEFAULT_EXTRA if self.terms == "regressor" else ()
        extra = tuple(self.extra)
        bad = [x for x in extra if x not in EXTRA_TERMS]
        if bad or (extra and self.terms != "regressor"):
            raise DetectionError(f"extra: give terms among {', '.join(map(repr, EXTRA_TERMS))} "
                                 f"with terms='regressor', got {extra!r} with "
                                 f"terms={self.terms!r}")
        return extra

    def term_names(self) -> list:
        """The names of the m terms of :meth:`regressors`, in order."""
        extra = self._check()
        joints = list(self.robot.joint_names)
        if self.terms == "joint":
            return ["ddq", "dq", f"tanh(dq/{VELOCITY_SCALE:g})", "tau", "gravity", "offset"]
        model = self.robot.model
        par = ("m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz")
        names = [f"{model.names[i]}.{p}" for i in range(1, model.njoints) for p in par]
        per = (["rotor inertia", "viscous"] + [f"tanh(dq/{v:g})" for v in FRICTION_SCALES]
               + ["offset"] + [{"tau": "gain", "dtau": "dtau/dt", "drag": "dq|dq|"}[x]
                               for x in extra])
        return names + [f"{j}.{p}" for j in joints for p in per]

    def regressors(self, t, q, dq, tau) -> np.ndarray:
        """``(n, m, nv)`` regressors ``H_j Φ_j`` filtered by each joint's observer (column
        ``k`` for joint ``j``: what term ``k`` of :meth:`term_names` adds to joint ``j``'s
        torque)."""
        import pinocchio as pin

        from fditk.fdi.adaptive import ACCELERATION_BANDWIDTH
        from fditk.residuals.filtered import lowpass

        extra = self._check()
        t = np.asarray(t, float)
        q, dq, tau = (np.asarray(x, float) for x in (q, dq, tau))
        v = lowpass(t, dq, ACCELERATION_BANDWIDTH)
        acc = np.zeros_like(v)
        if len(t) > 1:
            acc[1:] = np.diff(v, axis=0) / np.diff(t)[:, None]
        model = self.robot.model
        data = model.createData()
        n, nv = q.shape
        if self.terms == "joint":
            grav = np.array([np.array(pin.computeGeneralizedGravity(model, data, qk))
                             for qk in q]) if n else np.zeros_like(q)
            ones = np.ones(n)
            # the joint's own terms
            phi = np.stack([np.column_stack([acc[:, jj], dq[:, jj],
                                             np.tanh(dq[:, jj] / VELOCITY_SCALE), tau[:, jj],
                                             grav[:, jj], ones]) for jj in range(nv)], axis=2)
        else:
            # tau = Y(q, v, a) pi for the standard parameters of every body; the low-passed
            # velocity and its derivative, as the acceleration is estimated above
            qc = self.robot.configuration(q) if n else q      # continuous joints: cos, sin
            Y = np.array([pin.computeJointTorqueRegressor(model, data, qc[k], v[k], acc[k])
                          for k in range(n)]).reshape(n, nv, 10 * (model.njoints - 1))
            per = [acc, dq] + [np.tanh(dq / s) for s in FRICTION_SCALES] + [np.ones_like(dq)]
            for x in extra:
                if x == "tau":
                    per.append(tau)
                elif x == "dtau":
                    dtau = np.zeros_like(tau)
                    if n > 1:
                        dtau[1:] = np.diff(tau, axis=0) / np.diff(t)[:, None]
                    per.append(dtau)
                else:
                    per.append(dq * np.abs(dq))
            P = len(per)
            joint_terms = np.zeros((n, nv * P, nv))
            for jj in range(nv):
                for k, x in enumerate(per):
                    joint_terms[:, jj * P + k, jj] = x[:, jj]
            phi = np.concatenate([np.transpose(Y, (0, 2, 1)), joint_terms], axis=1)
        for jj in range(nv):                   # in place: phi is (n, m, nv), m up to ~16 nv
            K = np.broadcast_to(np.asarray(self.gain, float), (nv,))[jj]
            K2 = (None if self.filter_gain is None else
                  np.broadcast_to(np.asarray(self.filter_gain, float), (nv,))[jj])
            y = lowpass(t, phi[:, :, jj], float(K))
            phi[:, :, jj] = y if K2 is None else lowpass(t, y, float(K2))
        self.names_ = self.term_names()
        return phi

    def fit(self, parts) -> "ModelErrorCompensator":
        """Fit on nominal data.

        Parameters
        ----------
        parts : sequence of (Phi, r, keep)
            Per log: :meth:`regressors` ``(n, m, nv)``, the residual ``(n, nv)`` and the
            samples to use ``(n,)`` bool.

        Returns
        -------
        self
        """
        self._check()
        X = np.concatenate([p[0][p[2]] for p in parts])       # (N, m, nv)
        Y = np.vstack([p[1][p[2]] for p in parts])             # (N, nv)
        N, m, nv = X.shape
        self.names_ = self.term_names()
        if self.terms == "regressor":
            return self._fit_shared(X, Y)
        if N < 2 * m:
            raise DetectionError(f"too little nominal data to learn the model's error: "
                                 f"{N} samples for {m} regressors")
        self.theta_ = np.zeros((m, nv))
        self.ridge_ = np.zeros(nv)
        half = np.arange(N) < N // 2
        for jj in range(nv):
            Xj = X[:, :, jj]
            s = np.sqrt(np.mean(Xj ** 2, axis=0)) + 1e-12
            th, lam = _ridge(Xj / s, Y[:, jj], half, self.ridge)
            self.theta_[:, jj] = th / s
            self.ridge_[jj] = lam
        return self

    def _fit_shared(self, X, Y) -> "ModelErrorCompensator":
        """One ``θ`` for all joints: the joints' rows stacked (each weighted by 1 / the RMS
        of its residual), zero and collinear columns dropped (pivoted QR of the scaled
        columns), ridge by two-fold validation on the rigid-body correction
        (:data:`PER_JOINT_PENALTY` of it on the per-joint terms)."""
        from scipy.linalg import qr

        N, m, nv = X.shape
        # each joint's rows weighted by 1 / the RMS of its residual: a wrist's error counts as
        # much as a shoulder's 10 times larger one (unweighted, the shared correction fits the
        # large joints and leaves the small ones worse than their own terms would)
        rms = np.sqrt(np.mean(Y ** 2, axis=0))
        w = 1.0 / np.where(rms > 0, rms, 1.0)               # a joint with no error: as is
        X = X * w[None, None, :]
        Y = Y * w[None, :]
        A = np.transpose(X, (0, 2, 1)).reshape(N * nv, m)       # rows: (sample, joint)
        b = Y.reshape(N * nv)
        s = np.sqrt(np.mean(A ** 2, axis=0))
        kept = s > COLLINEAR_TOL * max(float(s.max(initial=0.0)), 1e-300)
        idx = np.flatnonzero(kept)
        if idx.size:
            R, piv = qr(A[:, idx] / s[idx], mode="r", pivoting=True)
            d = np.abs(np.diag(R))
            good = piv[d > COLLINEAR_TOL * d[0]]
            kept[:] = False
            kept[idx[good]] = True
        idx = np.flatnonzero(kept)
        if N < 2 * max(idx.size, 1):
            raise DetectionError(f"too little nominal data to learn the model's error: "
                                 f"{N} samples for {idx.size} regressors")
        half = np.repeat(np.arange(N) < N // 2, nv)
        # the ridge shrinks the rigid-body correction only: the few per-joint terms are
        # fitted freely and the correction of the inertial parameters takes what they leave
        pen = np.where(idx < 10 * (self.robot.model.njoints - 1), 1.0, PER_JOINT_PENALTY)
        th, lam = _ridge(A[:, idx] / s[idx], b, half, self.ridge, pen)
        theta = np.zeros(m)
        theta[idx] = th / s[idx]
        self.theta_ = np.repeat(theta[:, None], nv, axis=1)
        self.kept_ = kept
        self.ridge_ = np.full(nv, lam)
        return self

    def predict(self, Phi) -> np.ndarray:
        """``(n, nv)`` predicted model error on the residual [N m]."""
        return np.einsum("nmj,mj->nj", Phi, self.theta_)


def _ridge(Xs, y, half, ridge=None, pen=None):
    """Ridge fit of ``y`` on the scaled columns ``Xs``; the weight (relative to the mean
    squared column, 1 after scaling; times ``pen`` per column if given) by two-fold
    validation on the contiguous halves ``half`` / ``~half`` (the motion's phases):
    collinear regressors fit one trajectory perfectly and transfer badly.  Returns
    ``(theta, weight)``."""
    m = Xs.shape[1]
    P = np.eye(m) if pen is None else np.diag(pen)
    grid = [ridge] if ridge is not None else list(RIDGE_GRID)
    # each half's normal equations once (not once per weight)
    halves = [(Xs[a].T @ Xs[a], Xs[a].T @ y[a], int(a.sum())) for a in (half, ~half)]
    best = None
    for lam in grid:
        err = 0.0
        for (G, c, na), b in zip(halves, (~half, half)):
            th = np.linalg.solve(G + lam * na * P, c)
            err += float(np.sum((y[b] - Xs[b] @ th) ** 2))
        if best is None or err < best[0]:
            best = (err, lam)
    lam = best[1]
    A = Xs.T @ Xs + lam * len(y) * P
    return np.linalg.solve(A, Xs.T @ y), lam


def cross_fitted(comp: ModelErrorCompensator, parts) -> list:
    """Each log's residual minus the error predicted by a fit on the *other* logs (with one
    log: each half predicted from the other half).  Returns the compensated residuals."""
    if len(parts) >= 2:
        out = []
        for u in range(len(parts)):
            c = replace(comp)
            c.fit([p for v, p in enumerate(parts) if v != u])
            out.append(parts[u][1] - c.predict(parts[u][0]))
        return out
    Phi, r, keep = parts[0]
    n = len(keep)
    half = np.arange(n) < n // 2
    out = np.empty_like(r)
    for a in (half, ~half):
        c = replace(comp)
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


def compensation_learner(robot, kind, gain, filter_gain=None):
    """How a kind of compensation learns: ``(features, new)``.

    Parameters
    ----------
    robot : Robot
    kind : True, "joint", "regressor" or "table"
        ``True``/``"joint"``: :class:`ModelErrorCompensator` on each joint's own terms;
        ``"regressor"``: on the inertial-parameter regressor; ``"table"``:
        :class:`StateErrorTable`.
    gain, filter_gain : (nv,) arrays, 1/s
        The observer's ``K`` (and ``K2``).

    Returns
    -------
    features : callable
        ``features(t, q, dq, tau)``: what the model predicts from, for one log.
    new : callable
        ``new()``: an unfitted model (``fit(parts)``, ``predict(features)``).
    """
    if kind == "table":
        def features(t, q, dq, tau):
            return StateErrorTable.features_of(t, q, dq, tau, gain, filter_gain)
        return features, StateErrorTable
    comp = ModelErrorCompensator(robot, gain, filter_gain,
                                 terms="regressor" if kind == "regressor" else "joint")
    return comp.regressors, lambda: replace(comp)


def held_out_errors(new, parts) -> list:
    """Each part's residual minus the error a model fitted on the *other* parts predicts
    (one part: each half from the other, :func:`cross_fitted`); ``parts`` as for ``fit``."""
    if len(parts) >= 2:
        return [p[1] - new().fit([x for v, x in enumerate(parts) if v != u]).predict(p[0])
                for u, p in enumerate(parts)]
    return cross_fitted(new(), parts)
