r"""The residual recursion: one update, from which every form is made.

The residual generators of fditk (momentum residual, F/T adjoint residual) all
filter an unknown input ``w`` through ``K/(s + K)`` using a measured "momentum"
``p`` with ``dp/dt = a + w``:

    r = K (p - s),    ds/dt = a + r,    s(0) = p(0)   =>   dr/dt = K (w - r).

Discrete form
-------------
Split the drift ``a = (a - h) + h`` into the commanded part ``a - h`` (the torque,
held over a step as a zero-order hold, as a controller applies it) and the
state-dependent part ``h``.  With ``dt_k = t_k - t_{k-1}`` (non-uniform allowed)
and ``theta`` the weight of the new sample,

    s_k = s_{k-1} + dt_k [ (a_{k-1} - h_{k-1})
                           + (1 - theta) (h_{k-1} + r_{k-1}) + theta (h_k + r_k) ],
    r_k = K (p_k - s_k),

with ``theta = 0`` for ``method="euler"`` (explicit: ``s_k = s_{k-1} + dt_k
(a_{k-1} + r_{k-1})``, error first order in ``dt``) and ``theta = 1/2`` for
``method="trapezoid"`` (trapezoidal rule on ``h + r``, error second order).
The implicit ``r_k`` is solved in closed form: carrying

    u_k = a_k - theta h_k + (1 - theta) r_k,

one step is (:func:`update`)

    s_k = (s_{k-1} + dt_k [u_{k-1} + theta (h_k + K p_k)]) / (1 + theta dt_k K),
    r_k = K (p_k - s_k),                                                      (U)

started with ``s_0 = p_0`` (so ``r_0 = 0``) or a given ``s_0``; a step with
``dt = 0`` leaves ``s`` unchanged, which is how a start is written.

Forms of (U)
------------
* :func:`update` is (U) written once with arithmetic operators only, so it runs on
  NumPy arrays and on CasADi SX alike.
* :func:`step_function` builds from it the CasADi SX step
  ``(q, dq, tau, s, u, dt, K, theta, started) -> (r, s_next, u_next)`` that the
  online residual runs (CasADi virtual machine or generated C) and that the C batch
  driver (``fditk/codegen/csrc/fditk_residual.c``) loops over.
* :func:`update_function` is (U) alone as a CasADi SX function, which the batch
  driver emits for its sequential scan after the ingredients of a block of samples.
* :func:`scan` loops (U) over precomputed ``p, a, h`` in NumPy: the reference.
* :func:`scan_columns` solves the same recursion vectorised over columns: eliminating
  ``u`` and ``r`` from (U) leaves the scalar linear recursion ``s_k = alpha_k s_{k-1}
  + beta_k`` with

      alpha_k = (1 - (1 - theta) dt_k K) / (1 + theta dt_k K),
      beta_k  = dt_k [a_{k-1} - theta h_{k-1} + theta h_k
                      + K ((1 - theta) p_{k-1} + theta p_k)] / (1 + theta dt_k K),

  solved in blocks with cumulative products.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import ResidualInputError

__all__ = ["METHODS", "theta_of", "update", "step_function", "update_function", "scan",
           "scan_columns", "ColumnScan"]

#: The discretizations and their weight ``theta`` of the new sample.
METHODS = {"euler": 0.0, "trapezoid": 0.5}


def theta_of(method: str) -> float:
    """The weight ``theta`` of ``method`` (0 for ``"euler"``, 1/2 for ``"trapezoid"``).

    Raises
    ------
    ResidualInputError
        For an unknown method (a ``ValueError``).
    """
    try:
        return METHODS[method]
    except (KeyError, TypeError):
        raise ResidualInputError(f"method must be one of {list(METHODS)}, got "
                                 f"{method!r}") from None


def update(s, u, p, a, h, dt, K, theta: float) -> tuple:
    """One step (U) of the residual recursion (NumPy arrays or CasADi SX).

    Parameters
    ----------
    s, u : (nv,) arrays
        Integrator state ``s_{k-1}`` [N m s] and carried term ``u_{k-1}`` [N m].
    p, a, h : (nv,) arrays
        Momentum [N m s], drift [N m] and its state-dependent part at sample ``k``.
    dt : float, s
        ``t_k - t_{k-1}`` (0 to start from ``s``).
    K : (nv,) array, 1/s
    theta : float
        0 (Euler) or 1/2 (trapezoid).

    Returns
    -------
    r, s_next, u_next : (nv,) arrays
        ``r_k`` [N m], ``s_k`` and ``u_k``.
    """
    s_next = (s + dt * (u + theta * (h + K * p))) / (1 + theta * dt * K)
    r = K * (p - s_next)
    u_next = a - theta * h + (1 - theta) * r
    return r, s_next, u_next


def step_function(name: str, q, dq, tau, p, a, h) -> ca.Function:
    """The CasADi SX step of (U) for ingredients ``p, a, h`` given as expressions.

    Parameters
    ----------
    name : str
        Name of the Function (a C identifier: it is the generated C symbol).
    q, dq, tau : SX column vectors
        The symbols ``p``, ``a`` and ``h`` depend on (``tau`` may be any input vector,
        e.g. the measured force).
    p, a, h : SX (m,) expressions

    Returns
    -------
    casadi.Function
        ``(q, dq, tau, s, u, dt, K, theta, started) -> (r, s_next, u_next)``; with
        ``started = 0`` the input ``s`` is replaced by ``p`` (the start ``r = 0``;
        pass ``dt = 0``); a start from a given ``s_0`` is ``started = 1``, ``dt = 0``.
    """
    m = p.shape[0]
    s = ca.SX.sym("s", m)
    u = ca.SX.sym("u", m)
    dt = ca.SX.sym("dt")
    K = ca.SX.sym("K", m)
    theta = ca.SX.sym("theta")
    started = ca.SX.sym("started")
    s_prev = ca.if_else(started > 0, s, p)
    r, s_next, u_next = update(s_prev, u, p, a, h, dt, K, theta)
    return ca.Function(name, [q, dq, tau, s, u, dt, K, theta, started], [r, s_next, u_next],
                       ["q", "dq", "tau", "s", "u", "dt", "K", "theta", "started"],
                       ["r", "s_next", "u_next"])


def update_function(m: int, name: str = "fditk_update") -> ca.Function:
    """The CasADi SX form of :func:`update` alone, for ``m`` channels.

    ``(p, a, h, s, u, dt, K, theta) -> (r, s_next, u_next)``: what the C batch driver
    emits (:mod:`fditk.codegen.simd`) for its sequential scan after the ingredients of
    a block of samples; robot-independent.
    """
    p, a, h, s, u, K = (ca.SX.sym(x, m) for x in ("p", "a", "h", "s", "u", "K"))
    dt = ca.SX.sym("dt")
    theta = ca.SX.sym("theta")
    r, s_next, u_next = update(s, u, p, a, h, dt, K, theta)
    return ca.Function(name, [p, a, h, s, u, dt, K, theta], [r, s_next, u_next],
                       ["p", "a", "h", "s", "u", "dt", "K", "theta"],
                       ["r", "s_next", "u_next"])


def scan(t, p, a, K, method: str = "trapezoid", s0=None, h=None) -> np.ndarray:
    """The residual recursion (U) on precomputed ``p``, ``a``, ``h`` (NumPy reference).

    Parameters
    ----------
    t : (n,) array, s
    p, a : (n, nv) arrays
        Momentum [N m s] and drift [N m] (``dp/dt = a + tau_ext``).
    K : (nv,) array, 1/s
    method : {"trapezoid", "euler"}
    s0 : (nv,) array, optional
        Initial integrator state (default ``p_0``, so ``r_0 = 0``).
    h : (n, nv) array
        State-dependent part of ``a`` (``a`` at zero torque); needed by ``"trapezoid"``.

    Returns
    -------
    r : (n, nv) array, N m
    """
    theta = theta_of(method)
    p = np.asarray(p, float)
    a = np.asarray(a, float)
    n, nv = p.shape
    if h is None:
        if theta:
            raise ResidualInputError("method='trapezoid' needs h (the drift at zero torque); "
                                     "pass h or method='euler'", parameter="method")
        h = np.zeros_like(p)
    K = np.broadcast_to(np.asarray(K, float), (nv,))
    r = np.zeros((n, nv))
    if n == 0:
        return r
    t = np.asarray(t, float)
    s = p[0].copy() if s0 is None else np.array(s0, dtype=float).reshape(nv)
    u = np.zeros(nv)
    for k in range(n):
        dt = t[k] - t[k - 1] if k else 0.0
        r[k], s, u = update(s, u, p[k], a[k], h[k], dt, K, theta)
    return r


def _blockwise(t, K, theta) -> bool:
    """Whether every ``alpha_k`` of the log is above 0.05 (the block solution is then
    well conditioned; else the plain loop runs)."""
    d = np.diff(np.asarray(t, float))[:, None]
    Ku = np.unique(np.asarray(K, float))
    return bool(d.size == 0 or np.all((1 - (1 - theta) * d * Ku) / (1 + theta * d * Ku) > 0.05))


class ColumnScan:
    """The recursion (U) on many columns, fed one stretch of samples after another.

    The same numbers as one :func:`scan_columns` call on the whole log: the compiled
    kernel (``fditk_scan.c``, built on first use) runs the plain recursion; without a
    compiler the NumPy block solution does, and starts its blocks at the same steps when
    every stretch but the last has a multiple of ``block`` samples (the first ``1 +`` a
    multiple).  Only the last sample of a stretch is kept between calls, so a log of any
    length is scanned in memory of one stretch.

    Parameters
    ----------
    t : (n,) array, s
        The whole log's time (decides, once, between the block solution and the loop).
    K : (m,) array, 1/s
    method : {"trapezoid", "euler"}
    block : int
    """

    def __init__(self, t, K, method="trapezoid", block=64):
        self.theta = theta_of(method)
        self.K = np.asarray(K, float)
        self.block = block
        self.blockwise = _blockwise(t, self.K, self.theta)
        self._last = None        # (t, P, A, H, s) of the last sample fed

    def feed(self, t, P, A, H) -> np.ndarray:
        """The residual ``(len(t), m)`` of the next stretch ``t, P, A, H``."""
        f = _scan_kernel()
        if f is not None:
            return self._feed_c(f, t, P, A, H)
        theta, K = self.theta, self.K
        t = np.asarray(t, float)
        m = len(t)
        if self._last is None:
            s = np.empty((m, P.shape[1]))
            s[0] = P[0]
            tt, PP, AA, HH, first = t, P, A, H, 1
        else:
            lt, lP, lA, lH, ls = self._last
            tt = np.concatenate([[lt], t])
            PP, AA, HH = (np.concatenate([x[None], y]) for x, y in ((lP, P), (lA, A), (lH, H)))
            s = np.empty((m + 1, P.shape[1]))
            s[0] = ls
            first = 0
        n = len(tt)
        if n > 1:
            d = np.diff(tt)[:, None]
            den = 1 + theta * d * K
            a = (1 - (1 - theta) * d * K) / den
            u = d * (AA[:-1] - theta * HH[:-1] + theta * HH[1:]
                     + K * ((1 - theta) * PP[:-1] + theta * PP[1:])) / den
            if self.blockwise:
                prev = s[0]
                for b0 in range(0, n - 1, self.block):
                    b1 = min(b0 + self.block, n - 1)
                    cp = np.cumprod(a[b0:b1], axis=0)
                    blk = cp * (prev + np.cumsum(u[b0:b1] / cp, axis=0))
                    s[b0 + 1:b1 + 1] = blk
                    prev = blk[-1]
            else:
                for k in range(1, n):
                    s[k] = a[k - 1] * s[k - 1] + u[k - 1]
        s = s[1 - first:]
        self._last = (t[-1], P[-1].copy(), A[-1].copy(), H[-1].copy(), s[-1].copy())
        return K * (P - s)

    def _feed_c(self, f, t, P, A, H):
        """:meth:`feed` in the compiled kernel (``fditk_scan.c``: the plain recursion, the
        same numbers to rounding)."""
        from fditk.codegen.build import double_pointer as _ptr

        t, P, A, H = (np.ascontiguousarray(x, dtype=float) for x in (t, P, A, H))
        n, m = P.shape
        R = np.empty((n, m))
        K = np.ascontiguousarray(np.broadcast_to(self.K, (m,)), dtype=float)
        if self._last is None:
            s = np.empty(m)
            lt, lP, lA, lH, has = 0.0, s, s, s, 0
        else:
            lt, lP, lA, lH, s = self._last
            s = s.copy()
            has = 1
        if n:
            f(n, m, _ptr(t), _ptr(K), self.theta, _ptr(P), _ptr(A), _ptr(H), has, float(lt),
              _ptr(lP), _ptr(lA), _ptr(lH), _ptr(s), _ptr(R))
            self._last = (t[-1], P[-1].copy(), A[-1].copy(), H[-1].copy(), s)
        return R


#: The compiled scan (ctypes function), None without a compiler, loaded on first use.
_SCAN = {}


def _scan_kernel():
    """``fditk_scan_columns`` of ``fditk_scan.c`` (ctypes), or None: without a working
    compiler the NumPy path runs (the same numbers to rounding, slower)."""
    if "f" not in _SCAN:
        import ctypes

        from fditk.codegen.build import CodegenError, driver_function
        dp, i, d = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_double
        try:
            _SCAN["f"] = driver_function("fditk_scan.c", "fditk_scan_columns",
                                         [i, i, dp, dp, d, dp, dp, dp, i, d, dp, dp, dp, dp, dp])
        except (CodegenError, OSError):
            _SCAN["f"] = None
    return _SCAN["f"]


def scan_columns(t, P, A, H, K, method: str = "trapezoid", block: int = 64) -> np.ndarray:
    """The recursion (U) on many columns at once (its linear form, see the module notes).

    Parameters
    ----------
    t : (n,) array, s
    P, A, H : (n, m) arrays
        Momentum, drift and drift-at-zero-torque of each column.
    K : (m,) array
        Gain of the joint each column belongs to, 1/s.
    method : {"trapezoid", "euler"}
    block : int
        Samples per cumulative-product block (bounds the dynamic range of the products).

    Returns
    -------
    R : (n, m) array
        ``R[:, j]`` is the residual the generator returns for column ``j`` (started
        from ``s_0 = P_0``).
    """
    P, A, H = (np.asarray(x, float) for x in (P, A, H))
    n, m = P.shape
    K = np.broadcast_to(np.asarray(K, float), (m,))
    if n == 0:
        theta_of(method)
        return np.empty((0, m))
    return ColumnScan(t, K, method, block).feed(t, P, A, H)
