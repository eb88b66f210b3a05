"""The adaptive RBF identifier (eq. 6) and its constant weights (eq. 7), or batch least
squares, one local model per log.

* :func:`learn_local` - the adaptive identifier run over each log, with the constant
  weights as the time average over a window after the transient: a hand-written C
  kernel (``fditk/codegen/csrc/fditk_rbf.c``, logs in parallel threads) or NumPy;
  :func:`identifier_step` is the same step as a CasADi graph (the reference the tests
  hold both to).
* :func:`learn_batch` - constant weights by regularised least squares instead.

``a`` [1/s] is the identifier's (and the observers') gain, the bank's ``observer_gain``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.bank.rbf import LocalModel, RBFLattice, excitation_levels, features_u
from fditk.errors import BankError

__all__ = ["identifier_step", "learn_local", "learn_batch"]


def identifier_step(lattice: RBFLattice, m: int, p: int, a: float, gamma, sigma):
    """One sample of the adaptive identifier (6), as a CasADi function.

    ``step(state, z, z_next, v, dt, w) -> state`` with ``state = [vec(W); vec(A); zhat]``,
    ``W`` ``(N(1+m), p)`` the weights and ``A`` the running integral of ``w dt W``
    (for the time average (7)).  The observer part is integrated exactly for a
    zero-order hold of ``z`` and the model over the step::

        zhat+ = phi zhat + (1 - phi) z + (1 - phi) / a * W^T Phi,   phi = exp(-a dt)
        W+    = W - dt Gamma Phi (zhat+ - z+)^T - dt Gamma sigma W

    The weights move with the error the step just made (``z+`` the next sample): the
    semi-implicit form of (6); explicit Euler with ``zhat - z`` makes the learning loop
    (an oscillator of frequency ``sqrt(Gamma |Phi|^2)``) unstable for moderate Gamma.

    ``dt = 0`` leaves the state unchanged (used to pad logs of unequal length).
    """
    N = lattice.n_neurons
    nq = N * (1 + m)
    gam = np.concatenate([np.full(N, float(gamma[0])), np.full(N * m, float(gamma[1]))])
    gsig = np.concatenate([np.full(N, float(gamma[0]) * float(sigma[0])),
                           np.full(N * m, float(gamma[1]) * float(sigma[1]))])
    state = ca.MX.sym("state", 2 * nq * p + p)
    z = ca.MX.sym("z", p)
    zn = ca.MX.sym("z_next", p)
    v = ca.MX.sym("v", m)
    dt = ca.MX.sym("dt")
    w = ca.MX.sym("w")
    W = ca.reshape(state[:nq * p], nq, p)
    A = ca.reshape(state[nq * p:2 * nq * p], nq, p)
    zh = state[2 * nq * p:]
    S = lattice.casadi(z)
    Phi = ca.kron(ca.vertcat(1, v), S)
    model = ca.mtimes(W.T, Phi)
    phi = ca.exp(-a * dt)
    zh_next = phi * zh + (1 - phi) * z + (1 - phi) / a * model
    e = zh_next - zn
    W_next = W - dt * ca.mtimes(ca.DM(gam) * Phi, e.T) - dt * (ca.DM(gsig) @ ca.DM.ones(1, p)) * W
    A_next = A + w * dt * W_next
    out = ca.vertcat(ca.vec(W_next), ca.vec(A_next), zh_next)
    return ca.Function("rbf_identifier_step", [state, z, zn, v, dt, w], [out],
                       ["state", "z", "z_next", "v", "dt", "w"], ["state_next"])


_KERNEL = {}


def _kernel():
    """The compiled identifier kernel (ctypes), or None (NumPy fallback, one warning)."""
    if "f" not in _KERNEL:
        import ctypes
        import warnings

        from fditk.codegen.build import CodegenError, driver_function
        dp = ctypes.POINTER(ctypes.c_double)
        ip = ctypes.POINTER(ctypes.c_int)
        i, d = ctypes.c_int, ctypes.c_double
        try:
            _KERNEL["f"] = driver_function(
                "fditk_rbf.c", "fditk_rbf_identify",
                [i, ip, ip, dp, dp, i, i, d, d, d, d, d, i, dp, dp, dp, dp, dp, dp, dp, dp, dp,
                 dp])
        except (CodegenError, OSError) as exc:
            warnings.warn(f"{exc}; the RBF identifier runs in NumPy (same numbers, slower)",
                          RuntimeWarning, stacklevel=3)
            _KERNEL["f"] = None
    return _KERNEL["f"]


def _identify_c(lattice, t, Z, V, w, wh, a, g, gs):
    import ctypes

    from fditk.codegen.build import double_pointer as _ptr

    f = _kernel()
    p, m = Z.shape[1], V.shape[1]
    nq = lattice.n_neurons * (1 + m)
    W = np.zeros((nq, p))
    A = np.zeros((nq, p))
    Ah = np.zeros((nq, p))
    zhat = np.ascontiguousarray(Z[0], dtype=float).copy()
    work = np.zeros(lattice.n_neurons + int(lattice.n.max()))
    nc = np.ascontiguousarray(lattice.n, dtype=np.intc)
    sel = np.ascontiguousarray(lattice.inputs, dtype=np.intc)
    cent = np.ascontiguousarray(np.concatenate(lattice.centers))
    eta = np.ascontiguousarray(lattice.eta, dtype=float)
    args = [np.ascontiguousarray(x, dtype=float) for x in (t, Z, V, w, wh)]
    ipt = ctypes.POINTER(ctypes.c_int)
    rc = f(lattice.dim, nc.ctypes.data_as(ipt), sel.ctypes.data_as(ipt), _ptr(cent), _ptr(eta),
           p, m, a, g[0], g[1], g[0] * gs[0], g[1] * gs[1], len(t), *map(_ptr, args),
           _ptr(W), _ptr(A), _ptr(Ah), _ptr(zhat), _ptr(work))
    if rc != 0:
        raise BankError(f"RBF identifier: at most 64 outputs are supported, got {p}")
    return W, A, Ah


def _identify_numpy(lattice, t, Z, V, w, wh, a, g, gs):
    p, m = Z.shape[1], V.shape[1]
    N = lattice.n_neurons
    nq = N * (1 + m)
    W = np.zeros((nq, p))
    A = np.zeros((nq, p))
    Ah = np.zeros((nq, p))
    gam = np.concatenate([np.full(N, g[0]), np.full(N * m, g[1])])
    gsig = np.concatenate([np.full(N, g[0] * gs[0]), np.full(N * m, g[1] * gs[1])])
    zh = Z[0].astype(float).copy()
    S_all = lattice.features(Z)
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        Phi = np.kron(np.concatenate([[1.0], V[k]]), S_all[k])
        model = Phi @ W
        phi = np.exp(-a * dt)
        zh = phi * zh + (1 - phi) * Z[k] + (1 - phi) / a * model
        e = zh - Z[k + 1]
        W = (1 - dt * gsig)[:, None] * W - dt * (gam * Phi)[:, None] * e[None, :]
        if w[k]:
            A += w[k] * dt * W
        if wh[k]:
            Ah += wh[k] * dt * W
    return W, A, Ah


def learn_local(lattice: RBFLattice, logs, *, a=2.0, gamma=(20.0, 20.0), sigma=(1e-3, 1e-3),
                window=(0.5, 1.0), backend="auto", workers=None, progress=None):
    """Run the adaptive identifier (6) over each log and average its weights (7).

    Parameters
    ----------
    lattice : RBFLattice
    logs : sequence of (t, Z, V)
        ``t`` (n,) s, ``Z`` (n, p) normalised outputs, ``V`` (n, m) normalised inputs.
    a : float, 1/s
        Identifier gain.
    gamma, sigma : pairs of float
        Learning rates ``Gamma_1, Gamma_2`` and sigma-modification ``sigma_1, sigma_2``.
    window : (float, float)
        Averaging window ``[t1, t2]`` as fractions of each log's duration.
    backend : {"auto", "c", "numpy"}
        The compiled kernel (``fditk/codegen/csrc/fditk_rbf.c``; default where a compiler
        exists) or NumPy.  Both give the numbers of :func:`identifier_step`.
    workers : int, optional
        Logs learned in parallel (default: the number of CPUs).
    progress : callable(done, total), optional

    Returns
    -------
    list of LocalModel
    """
    import os
    from concurrent.futures import ThreadPoolExecutor

    logs = list(logs)
    g = (float(gamma[0]), float(gamma[1]))
    gs = (float(sigma[0]), float(sigma[1]))
    p_out = np.asarray(logs[0][1]).shape[1] if logs else 0
    use_c = backend in ("auto", "c") and p_out <= 64 and _kernel() is not None
    if backend == "c" and not use_c:
        raise RuntimeError("backend='c' but the RBF kernel could not be compiled")
    run = _identify_c if use_c else _identify_numpy

    def one(lg):
        t, Z, V = lg
        t = np.asarray(t, float)
        if not (len(t) == len(Z) == len(V)):
            raise BankError(f"learn_local: t, Z, V have {len(t)}, {len(Z)}, {len(V)} rows")
        t1 = t[0] + window[0] * (t[-1] - t[0])
        t2 = t[0] + window[1] * (t[-1] - t[0])
        tm = 0.5 * (t1 + t2)
        tk = t[1:]
        w = ((tk > t1) & (tk <= t2)).astype(float)
        wh = ((tk > t1) & (tk <= tm)).astype(float)
        W, A, Ah = run(lattice, t, np.asarray(Z, float), np.asarray(V, float), w, wh,
                       float(a), g, gs)
        dt = np.diff(t)
        Tw, Th = float(np.sum(dt * w)), float(np.sum(dt * wh))
        Wbar = A / max(Tw, 1e-300)
        if Th > 0 and Tw - Th > 0:
            drift = np.linalg.norm(Ah / Th - (A - Ah) / (Tw - Th)) / max(
                np.linalg.norm(Wbar), 1e-300)
        else:
            drift = float("nan")
        return LocalModel(Wbar, excitation_levels(lattice, np.asarray(Z, float)), drift)

    workers = workers or os.cpu_count() or 1
    out = []
    if workers > 1 and len(logs) > 1 and use_c:
        with ThreadPoolExecutor(max_workers=workers) as ex:
            for k, lm in enumerate(ex.map(one, logs)):
                out.append(lm)
                if progress is not None:
                    progress(k + 1, len(logs))
    else:
        for k, lg in enumerate(logs):
            out.append(one(lg))
            if progress is not None:
                progress(k + 1, len(logs))
    return out


def learn_batch(lattice: RBFLattice, logs, *, a=2.0, ridge=1e-3, progress=None):
    """Constant weights of each log by regularised least squares (the batch alternative).

    The weights that make the constant-weight observer exact on the log: with the
    observer's discretisation (see :func:`identifier_step`) its error stays 0 when
    ``W^T Phi_k = (z_{k+1} - z_k) / gain_k``, ``gain_k = (1 - exp(-a dt_k)) / a``; that
    is solved in the least-squares sense with a ridge term
    ``ridge * trace(Phi^T Phi) / n_weights`` that keeps neurons the log never excites
    at zero (as the adaptive law's sigma-modification does).

    Returns
    -------
    list of LocalModel (``drift`` 0: nothing to settle)
    """
    out = []
    for k, (t, Z, V) in enumerate(logs):
        t = np.asarray(t, float)
        Z = np.asarray(Z, float)
        V = np.asarray(V, float)
        dt = np.diff(t)
        gain = (1 - np.exp(-a * dt)) / a
        S = lattice.features(Z[:-1])
        Phi = features_u(S, V[:-1])
        target = (Z[1:] - Z[:-1]) / gain[:, None]
        G = Phi.T @ Phi
        lam = ridge * np.trace(G) / G.shape[0]
        G[np.diag_indices_from(G)] += lam
        try:
            W = np.linalg.solve(G, Phi.T @ target)
        except np.linalg.LinAlgError:
            W = np.linalg.lstsq(G, Phi.T @ target, rcond=None)[0]
        out.append(LocalModel(W, excitation_levels(lattice, Z), 0.0))
        if progress is not None:
            progress(k + 1, len(logs))
    return out
