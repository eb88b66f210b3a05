"""Thresholds that follow the model's error: the state terms and their fit on nominal data.

A model's error grows with what it gets wrong: inertia errors with the acceleration,
friction with the velocity, gain errors with the torque.  The threshold of joint ``j`` is

    T_j(k) = margin * (c0 + c1 F1_j(k) + c2 F2_j(k) + c3 F3_j(k)),     c >= 0

with the terms ``F = (|q̈_j|, |q̇_j|, |τ_j|)`` passed through the residual's own first-order
filter ``K/(s + K)`` (the model error reaches ``r`` through it, and
``|K/(s+K) e| <= K/(s+K) |e|``), ``q̈`` estimated causally from ``q̇`` (backward difference of
``q̇`` low-passed at :data:`ACCELERATION_BANDWIDTH`).  The coefficients are the **tightest
envelope** of the nominal residual: the ``c >= 0`` with the smallest mean threshold over the
nominal samples such that every (spike-filtered) ``|r_j|`` lies below it — a linear
programme.  A fast motion phase raises the threshold by what the nominal data showed it
needs; quiet phases keep the constant alone.
"""
from __future__ import annotations

import numpy as np

from fditk.errors import DetectionError

__all__ = ["FEATURES", "ACCELERATION_BANDWIDTH", "threshold_features", "fit_envelope",
           "spike_filter"]

#: Names of the state terms of an adaptive threshold (after the constant).
FEATURES = ("|ddq|", "|dq|", "|tau|")
#: Bandwidth of the velocity low-pass before the acceleration is differenced [1/s].
ACCELERATION_BANDWIDTH = 30.0


def _lowpass(t, x, gain):
    from fditk.residuals.filtered import lowpass

    return lowpass(t, x, gain)


def threshold_features(t, dq, tau, gain) -> np.ndarray:
    """The state terms ``(n, nv, 3)``: filtered ``|q̈|`` [rad/s²], ``|q̇|`` [rad/s], ``|τ|`` [N m].

    Parameters
    ----------
    t : (n,) array, s
    dq, tau : (n, nv) arrays
    gain : float or (nv,) array, 1/s
        The residual's bandwidth (the terms are filtered by ``gain/(s + gain)``).
    """
    t = np.asarray(t, float)
    dq = np.asarray(dq, float)
    tau = np.asarray(tau, float)
    v = _lowpass(t, dq, ACCELERATION_BANDWIDTH)
    acc = np.zeros_like(v)
    if len(t) > 1:
        acc[1:] = np.diff(v, axis=0) / np.diff(t)[:, None]
    g = np.broadcast_to(np.asarray(gain, float), (dq.shape[1],))
    return np.stack([_lowpass(t, np.abs(x), g) for x in (acc, dq, tau)], axis=2)


def spike_filter(x: np.ndarray, width: int) -> np.ndarray:
    """Causal running median of ``width`` samples along axis 0 (``width = 1``: unchanged).

    A single-sample spike (e.g. of a velocity differentiated from encoder counts) is gone
    for ``width >= 3``; a fault lasting ``width`` samples is delayed by ``width // 2``.
    """
    width = int(width)
    if width <= 1 or x.shape[0] == 0:
        return x
    pad = np.concatenate([np.repeat(x[:1], width - 1, axis=0), x], axis=0)
    win = np.lib.stride_tricks.sliding_window_view(pad, width, axis=0)
    return np.median(win, axis=-1)


#: Envelopes already solved, by a digest of their data (the automatic design calibrates the
#: same nominal data at several margins): at most this many kept.
_SOLVED_MAX = 256
_solved: dict = {}


def fit_envelope(y: np.ndarray, F: np.ndarray, *, floor: float = 0.0) -> np.ndarray:
    """The tightest non-negative envelope ``c0 + F c >= y`` (smallest mean), ``(1 + m,)``.

    The same programme is solved once: a later call with the same ``y`` and ``F`` returns a
    copy of the solution when it is also this ``floor``'s (the same floor, or the earlier
    optimum's constant lay above its floor and above this one: the bound was not active,
    so the optimum is the same).

    Parameters
    ----------
    y : (n,) array
        ``|r|`` of one joint on the nominal data (spike-filtered), N m.
    F : (n, m) array
        Its state terms.
    floor : float
        Least constant ``c0``.

    Raises
    ------
    DetectionError
        When the programme cannot be solved (it always can: ``c0 = max y`` is feasible).
    """
    import hashlib

    y = np.ascontiguousarray(y, float)
    F = np.ascontiguousarray(F, float)
    key = hashlib.blake2b(y.tobytes() + F.tobytes() + str(F.shape).encode(),
                          digest_size=16).digest()
    for c, c0, f0 in _solved.get(key, ()):
        if floor == f0 or (c0 > f0 and c0 >= floor):
            return c.copy()
    if len(_solved) >= _SOLVED_MAX:
        _solved.pop(next(iter(_solved)))
    c, c0 = _solve_envelope(y, F, floor)
    _solved.setdefault(key, []).append((c, c0, float(floor)))
    return c.copy()


def _solve_envelope(y, F, floor):
    """The linear programme of :func:`fit_envelope`: ``(c, c0)``, ``c0`` the programme's
    own constant (before the lift that covers the samples left out)."""
    from scipy.optimize import linprog

    n, m = F.shape
    # scale the columns so that the programme is well conditioned
    s = np.maximum(F.max(axis=0), 1e-12)
    X = np.column_stack([np.ones(n), F / s])
    ym = max(float(y.max()), 1e-300)
    # keep the fit cheap on long logs: samples near their local maxima carry the envelope
    idx = np.arange(n)
    if n > 6000:
        idx = np.unique(np.concatenate([np.argsort(y)[-3000:],
                                        np.linspace(0, n - 1, 3000).astype(int)]))
    res = linprog(X.mean(axis=0), A_ub=-X[idx], b_ub=-y[idx] / ym,
                  bounds=[(floor / ym, None)] + [(0, None)] * m, method="highs")
    if not res.success:
        raise DetectionError(f"the adaptive threshold could not be fitted: {res.message}")
    c = res.x * ym
    c[1:] /= s
    c0 = float(c[0])
    # the sub-sampled programme may leave a sample above the envelope: lift the constant
    gap = float(np.max(y - np.column_stack([np.ones(n), F]) @ c))
    if gap > 0:
        c[0] += gap
    return c, c0
