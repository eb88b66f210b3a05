"""The residual recursion on precomputed ingredients (NumPy): one sample at a time
(:func:`scan`) and many columns at once (:func:`scan_columns`)."""
from __future__ import annotations

import numpy as np

__all__ = ["scan", "scan_columns"]


def scan(t, p, a, K, method="euler", s0=None, h=None) -> np.ndarray:
    """The residual recursion on precomputed ``p`` and ``a`` (NumPy reference).

    Parameters
    ----------
    t : (n,) array, s
    p, a : (n, nv) arrays
        Momentum and drift (``dp/dt = a + tau_ext``).
    K : (nv,) array, 1/s
    method : {"euler", "trapezoid"}
    s0 : (nv,) array, optional
    h : (n, nv) array
        State-dependent part of ``a`` (needed by ``"trapezoid"``).

    Returns
    -------
    r : (n, nv) array
    """
    n, nv = p.shape
    r = np.zeros((n, nv))
    s = p[0].copy() if s0 is None else np.array(s0, dtype=float)
    r[0] = K * (p[0] - s)
    dt = np.diff(t)
    for k in range(1, n):
        if method == "trapezoid":
            s = (s + dt[k - 1] * (a[k - 1] - 0.5 * h[k - 1] + 0.5 * h[k] + 0.5 * r[k - 1]
                                  + 0.5 * K * p[k])) / (1.0 + 0.5 * dt[k - 1] * K)
        else:
            s = s + dt[k - 1] * (a[k - 1] + r[k - 1])
        r[k] = K * (p[k] - s)
    return r


def scan_columns(t, P, A, H, K, method="trapezoid", block=64):
    """The residual generator's linear map on many columns at once.

    Parameters
    ----------
    t : (n,) array, s
    P, A, H : (n, m) arrays
        Momentum, drift and drift-at-zero-torque of each column.
    K : (m,) array
        Gain of the joint each column belongs to.
    method : {"euler", "trapezoid"}

    Returns
    -------
    R : (n, m) array
        ``R[:, j]`` is the residual the generator returns for column ``j``.

    Notes
    -----
    Both forms are first-order recursions ``s_k = a_k s_{k-1} + u_k``
    (trapezoid: ``a_k = (1 - dt K/2) / (1 + dt K/2)``; Euler: ``a_k = 1 - dt K``),
    solved in blocks with cumulative products, vectorised over columns and time.
    """
    P, A, H = (np.asarray(x, float) for x in (P, A, H))
    n, m = P.shape
    K = np.broadcast_to(np.asarray(K, float), (m,))
    d = np.diff(t)[:, None]
    if method == "trapezoid":
        x = 0.5 * d * K
        a = (1 - x) / (1 + x)
        u = d * (A[:-1] - 0.5 * H[:-1] + 0.5 * H[1:] + 0.5 * K * (P[:-1] + P[1:])) / (1 + x)
    else:
        a = 1 - d * K
        u = d * (A[:-1] + K * P[:-1])
    s = np.empty((n, m))
    s[0] = P[0]
    if n > 1 and np.all(a > 0.05):
        prev = s[0]
        for b0 in range(0, n - 1, block):
            b1 = min(b0 + block, n - 1)
            cp = np.cumprod(a[b0:b1], axis=0)
            blk = cp * (prev + np.cumsum(u[b0:b1] / cp, axis=0))
            s[b0 + 1:b1 + 1] = blk
            prev = blk[-1]
    else:
        for k in range(1, n):
            s[k] = a[k - 1] * s[k - 1] + u[k - 1]
    return K * (P - s)
