"""The FI observers (eq. 12) and their FI signals, on whole logs and as a CasADi step.

In the bank's normalised coordinates ``z = (y - y_center) / y_scale`` and
``v = (u - u_center) / u_scale``, the observer of mode ``k`` is

    dzbar^k/dt = -a (zbar^k - z) + W^k' Phi(z, v),   Phi = [1; v] (x) S(z),

with ``a`` the observer gain [1/s] (``observer_gain``; not the residual ``gain`` of
:mod:`fditk.residuals`), held inputs over each sample interval (exact discretisation),
and the FI signal ``||e^k||_1(t) = 1/T int_{t-T}^t sum_i |zbar_i^k - z_i|``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["observer_scan", "moving_average", "full_windows", "fi_signals", "generic_step",
           "bank_step"]


def observer_scan(t, Z, model, observer_gain) -> np.ndarray:
    """The observers over a log, ``zbar_0 = z_0`` and
    ``zbar_{k+1} = phi_k zbar_k + (1 - phi_k) z_k + (1 - phi_k) / a model_k``,
    ``phi_k = exp(-a dt_k)``.

    Parameters
    ----------
    t : (n,) array, s
    Z : (n, p) array
        Normalised outputs.
    model : (n, K, p) array
        ``W^k' Phi`` of each of ``K`` observers at each sample, 1/s (normalised).
    observer_gain : float, 1/s
        ``a``.

    Returns
    -------
    (n, K, p) array
        ``zbar`` (uniform steps use a linear filter; same numbers).
    """
    a = observer_gain
    n, K, p = model.shape
    dt = np.diff(t)
    phi = np.exp(-a * dt)
    hold = (1 - phi) / a
    drive = (1 - phi)[:, None, None] * Z[:-1, None, :] + hold[:, None, None] * model[:-1]
    zb = np.empty((n, K, p))
    zb[0] = Z[0]
    if n > 1 and np.ptp(dt) <= 1e-9 * dt.mean():
        from scipy.signal import lfilter
        x = drive.reshape(n - 1, -1)
        zi = (phi[0] * np.broadcast_to(Z[0], (K, p)).reshape(-1))[None, :]
        zb[1:] = lfilter([1.0], [1.0, -phi[0]], x, axis=0, zi=zi)[0].reshape(n - 1, K, p)
    else:
        for k in range(n - 1):
            zb[k + 1] = phi[k] * zb[k] + drive[k]
    return zb


def full_windows(t, T) -> np.ndarray:
    """``(n,)`` bool: samples whose window ``[t - T, t]`` lies in the log and holds no
    gap over ``T/2`` (``t`` in s, ``T`` the FI window in s)."""
    valid = (t - t[0]) >= T - 1e-9
    big = np.flatnonzero(np.diff(t) > T / 2)
    if big.size:
        ends = t[big + 1]
        k = np.searchsorted(ends, t, side="right") - 1
        last_end = np.where(k >= 0, ends[np.clip(k, 0, None)], -np.inf)
        valid &= ~(last_end > t - T)
    return valid


def moving_average(t, x, T):
    """``1/T int_{t-T}^t x`` for samples ``x`` (n, k): trapezoidal integrand, the
    integral interpolated at ``t - T``.

    Returns
    -------
    out : (n, k) array
        NaN where the window is not full (:func:`full_windows`).
    valid : (n,) bool
    """
    dt = np.diff(t)
    inc = 0.5 * (x[1:] + x[:-1]) * dt[:, None]
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(inc, axis=0)])
    tq = t - T
    c_at = np.column_stack([np.interp(tq, t, c[:, i]) for i in range(x.shape[1])])
    out = (c - c_at) / T
    valid = full_windows(t, T)
    out[~valid] = np.nan
    return out, valid


def fi_signals(t, Z, V, lattice, weights, observer_gain, T):
    """FI signals of observers with the given weights on one log.

    Parameters
    ----------
    t : (n,) array, s
    Z : (n, p) array
        Normalised outputs.
    V : (n, m) array
        Normalised inputs (after the input dynamics).
    lattice : fditk.bank.rbf.RBFLattice
    weights : sequence of K (N (1 + m), p) arrays
        Weights of each observer (f block first, then one block per input).
    observer_gain : float, 1/s
    T : float, s
        FI window.

    Returns
    -------
    signals : (n, K) array
        ``||e^k||_1`` (NaN before a full window).
    valid : (n,) bool
    e : (n, K, p) array
        Observer errors ``zbar^k - z`` (normalised).
    """
    t = np.asarray(t, float)
    n, p = Z.shape
    S = lattice.features(Z)
    m = V.shape[1]
    N = S.shape[1]
    Wst = np.stack(weights)  # (K, nq, p)
    K = Wst.shape[0]
    # model = sum_j v_j S W_j  with W_j the rows of input j (j = 0 the f block)
    Wr = Wst.reshape(K, 1 + m, N, p).transpose(2, 0, 1, 3).reshape(N, -1)
    SW = (S @ Wr).reshape(n, K, 1 + m, p)
    vv = np.hstack([np.ones((n, 1)), V])
    model = np.einsum("nkjp,nj->nkp", SW, vv)
    zb = observer_scan(t, Z, model, observer_gain)
    e = zb - Z[:, None, :]
    l1 = np.abs(e).sum(axis=2)
    sig, valid = moving_average(t, l1, T)
    sig[~valid] = np.nan
    return sig, valid, e


def generic_step(lattice, p: int, m: int, K: int, observer_gain: float):
    """The observers of ``K`` modes over one sample interval, weights and scalings as
    inputs (MX, so generated C loops over them): one compiled library serves every bank
    of the same shapes.

    ``fi_observer_bank_generic(zbar[p x K], y_prev[p], u_prev[m], dt, y[p],
    W[nq x p K], scaling[2 p + 2 m]) -> (zbar_next[p x K], l1[K])`` with ``nq = N (1 + m)``,
    ``W`` the modes' weights side by side, ``scaling`` = y centre, y scale, u centre,
    u scale (physical units), ``dt`` in s, ``l1_k = sum_i |zbar_next_i^k - z_i|``.
    """
    import casadi as ca

    a = observer_gain
    nq = lattice.n_neurons * (1 + m)
    zb = ca.MX.sym("zbar", p, K)
    yp = ca.MX.sym("y_prev", p)
    up = ca.MX.sym("u_prev", m)
    dt = ca.MX.sym("dt")
    y = ca.MX.sym("y", p)
    W = ca.MX.sym("W", nq, p * K)
    sc = ca.MX.sym("scaling", 2 * p + 2 * m)
    yc, ys = sc[:p], sc[p:2 * p]
    uc, us = sc[2 * p:2 * p + m], sc[2 * p + m:]
    zp = (yp - yc) / ys
    z = (y - yc) / ys
    v = (up - uc) / us
    Phi = ca.kron(ca.vertcat(1, v), lattice.casadi(zp))
    model = ca.reshape(ca.mtimes(W.T, Phi), p, K)
    phi = ca.exp(-a * dt)
    zn = phi * zb + (1 - phi) * ca.repmat(zp, 1, K) + (1 - phi) / a * model
    l1 = ca.sum1(ca.fabs(zn - ca.repmat(z, 1, K))).T
    return ca.Function("fi_observer_bank_generic", [zb, yp, up, dt, y, W, sc], [zn, l1],
                       ["zbar", "y_prev", "u_prev", "dt", "y", "W", "scaling"],
                       ["zbar_next", "l1"])


def bank_step(bank, modes=None):
    """:meth:`ObserverBank.casadi_step`: the generic step with the weights of ``modes``
    (default all) and the bank's scaling as constants,
    ``fi_observer_bank_step(zbar, y_prev, u_prev, dt, y) -> (zbar_next, l1)``."""
    import casadi as ca

    modes = bank.modes_ if modes is None else list(modes)
    g = generic_step(bank.lattice_, len(bank.y_names_), len(bank.u_names_), len(modes),
                     bank.gain_)
    args = g.mx_in()[:5]
    W = ca.DM(np.hstack([bank.weights_[mm] for mm in modes]))
    zn, l1 = g.call(args + [W, ca.DM(bank.scaling())])
    return ca.Function("fi_observer_bank_step", args, [zn, l1],
                       ["zbar", "y_prev", "u_prev", "dt", "y"], ["zbar_next", "l1"])
