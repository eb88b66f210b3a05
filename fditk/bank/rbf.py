"""Gaussian RBF networks for dynamics learning: lattice, adaptive identifier, merging.

The learned model class is the soft-trunk paper's (Zhang et al., eqs. 5-7)::

    dy/dt = f(y) + g(y) u,     f(y) ~ W1^T S(y),   g(y) u ~ sum_j (W2_j^T S(y)) u_j

with ``S(y)`` a Gaussian lattice ``S_i(y) = exp(-sum_d ((y_d - c_id) / eta_d)^2)``.
Everything runs in normalised coordinates ``z = (y - y_center) / y_scale`` (each
output to about [-1, 1]) and ``v = u / u_scale``; the weights are stacked as one
matrix ``W`` of shape ``(N (1 + m), p)`` acting on ``Phi = [1; v] kron S(z)``.

* :class:`RBFLattice` - centres, widths, features (NumPy and CasADi, separable).
* :func:`learn_local` - the adaptive identifier (6) run over each log, with the
  constant weights (7) as the time average over a window after the transient: a
  hand-written C kernel (``fditk/csrc/fditk_rbf.c``, logs in parallel threads) or
  NumPy; :func:`identifier_step` is the same step as a CasADi graph (the reference
  the tests hold both to).
* :func:`learn_batch` - constant weights by regularised least squares instead.
* :func:`merge` - the maximum-excitation weighting (11) of local models.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["RBFLattice", "LocalModel", "learn_local", "learn_batch", "merge", "select_inputs",
           "excitation_levels",
           "identifier_step"]


class RBFLattice:
    """A Gaussian RBF lattice on a box in normalised coordinates.

    Parameters
    ----------
    lo, hi : (d,) arrays
        Box corners (normalised units).
    n : int or (d,) ints
        Centres per dimension (at least 2).
    width : float
        Width ``eta_d`` as a multiple of the centre spacing (default 1).
    inputs : sequence of int, optional
        Which components of the (normalised) output vector the lattice reads, one per
        lattice dimension (default the first ``len(lo)``, i.e. all of them).
    """

    def __init__(self, lo, hi, n, width=1.0, inputs=None):
        lo = np.atleast_1d(np.asarray(lo, float))
        hi = np.atleast_1d(np.asarray(hi, float))
        n = np.broadcast_to(np.asarray(n, int), lo.shape).copy()
        if np.any(n < 2):
            raise ValueError(f"RBF lattice: need at least 2 centres per dimension, got {n}")
        if np.any(hi <= lo):
            raise ValueError("RBF lattice: every hi must exceed lo")
        self.lo, self.hi, self.n = lo, hi, n
        self.width = float(width)
        self.centers = [np.linspace(a, b, k) for a, b, k in zip(lo, hi, n)]
        self.eta = np.array([self.width * (c[1] - c[0]) for c in self.centers])
        self.inputs = np.arange(len(lo)) if inputs is None else np.asarray(inputs, int)
        if self.inputs.shape != lo.shape:
            raise ValueError("RBF lattice: one input index per dimension")

    @property
    def dim(self) -> int:
        return len(self.n)

    @property
    def n_neurons(self) -> int:
        return int(np.prod(self.n))

    def center_grid(self) -> np.ndarray:
        """All centres, ``(N, d)``, first dimension slowest (the feature order)."""
        mesh = np.meshgrid(*self.centers, indexing="ij")
        return np.column_stack([m.ravel() for m in mesh])

    def features(self, Z) -> np.ndarray:
        """``S(z)`` for samples ``Z`` of shape ``(n, d)``: ``(n, N)``."""
        Z = np.atleast_2d(np.asarray(Z, float))
        out = np.ones((Z.shape[0], 1))
        for d in range(self.dim):
            i = self.inputs[d]
            s = np.exp(-((Z[:, i:i + 1] - self.centers[d][None, :]) / self.eta[d]) ** 2)
            out = (out[:, :, None] * s[:, None, :]).reshape(Z.shape[0], -1)
        return out

    def casadi(self, z):
        """``S(z)`` as a CasADi column (``z`` an SX/MX column of length d)."""
        out = None
        for d in range(self.dim):
            c = ca.DM(self.centers[d])
            s = ca.exp(-((z[int(self.inputs[d])] - c) / self.eta[d]) ** 2)
            out = s if out is None else ca.kron(out, s)
        return out

    def to_dict(self) -> dict:
        return {"lo": self.lo, "hi": self.hi, "n": self.n, "width": self.width,
                "inputs": self.inputs}

    @classmethod
    def from_dict(cls, d) -> "RBFLattice":
        return cls(d["lo"], d["hi"], d["n"], float(d["width"]), d.get("inputs"))


def features_u(S, V) -> np.ndarray:
    """``Phi = [1; v] kron S`` per sample: ``(n, N (1 + m))`` from S ``(n, N)``, V ``(n, m)``."""
    ones = np.ones((S.shape[0], 1))
    uu = np.hstack([ones, V])
    return (uu[:, :, None] * S[:, None, :]).reshape(S.shape[0], -1)


def excitation_levels(lattice: RBFLattice, Z) -> np.ndarray:
    """Maximum excitation of each neuron over a log: ``max_t S_i(z(t))``, ``(N,)``."""
    rho = np.zeros(lattice.n_neurons)
    for k in range(0, len(Z), 4096):
        rho = np.maximum(rho, lattice.features(Z[k:k + 4096]).max(axis=0))
    return rho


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


class LocalModel:
    """The constant weights learned from one log (eq. 7) and what went into them.

    Attributes
    ----------
    W : (N (1 + m), p) array
        Time-averaged weights (normalised units).
    rho : (N,) array
        Maximum excitation of each neuron on the log (for eq. 11).
    drift : float
        Relative change between the averages of the first and second half of the
        averaging window (``|W_a - W_b| / |W|``); large values mean the weights
        had not settled.
    source : str
    """

    def __init__(self, W, rho, drift, source=""):
        self.W, self.rho, self.drift, self.source = W, rho, float(drift), source


_KERNEL = {}


def _kernel():
    """The compiled identifier kernel (ctypes), or None (NumPy fallback, one warning)."""
    if "f" not in _KERNEL:
        import ctypes
        import warnings

        from fditk.codegen.build import CodegenError, build_driver
        try:
            lib = ctypes.CDLL(str(build_driver("fditk_rbf.c")))
            f = lib.fditk_rbf_identify
            dp = ctypes.POINTER(ctypes.c_double)
            ip = ctypes.POINTER(ctypes.c_int)
            i, d = ctypes.c_int, ctypes.c_double
            f.argtypes = [i, ip, ip, dp, dp, i, i, d, d, d, d, d, i, dp, dp, dp, dp, dp, dp, dp,
                          dp, dp, dp]
            f.restype = ctypes.c_int
            _KERNEL["f"] = f
        except (CodegenError, OSError) as exc:
            warnings.warn(f"{exc}; the RBF identifier runs in NumPy (same numbers, slower)",
                          RuntimeWarning, stacklevel=3)
            _KERNEL["f"] = None
    return _KERNEL["f"]


def _ptr(a):
    import ctypes
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _identify_c(lattice, t, Z, V, w, wh, a, g, gs):
    import ctypes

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
        raise ValueError(f"RBF identifier: at most 64 outputs are supported, got {p}")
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
        The compiled kernel (``fditk/csrc/fditk_rbf.c``; default where a compiler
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
            raise ValueError(f"learn_local: t, Z, V have {len(t)}, {len(Z)}, {len(V)} rows")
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


def merge(models, *, rule="excitation", m=None):
    """Merge local models into one global model (eq. 11).

    ``W_i = sum_j rho_i^j W_i^j / sum_j rho_i^j`` per neuron ``i`` (its rows for ``f`` and
    for every input of ``g``), 0 where no log excited the neuron.  ``rule="mean"`` is the
    plain average (for comparison), ``rule="first"`` the first log's model alone (the
    observer without merging, as in the authors' earlier work).

    Returns
    -------
    W : (N (1 + m), p) array
    rho : (N,) array
        Summed excitation ``rho_i = sum_j rho_i^j``.
    """
    models = list(models)
    if not models:
        raise ValueError("merge: no local models")
    N = models[0].rho.shape[0]
    nq = models[0].W.shape[0]
    reps = nq // N
    rho = np.sum([lm.rho for lm in models], axis=0)
    if rule == "first":
        return models[0].W.copy(), models[0].rho.copy()
    if rule == "mean":
        return np.mean([lm.W for lm in models], axis=0), rho
    if rule != "excitation":
        raise ValueError(f"merge rule {rule!r}: choose 'excitation', 'mean' or 'first'")
    num = np.zeros_like(models[0].W)
    for lm in models:
        num += np.tile(lm.rho, reps)[:, None] * lm.W
    den = np.tile(rho, reps)[:, None]
    W = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return W, rho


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


def select_inputs(logs, z_of, v_of, *, max_dims, n_centers=3, min_gain=0.05, bandwidth=2.0):
    """Choose which outputs feed the RBF lattice: greedy forward selection.

    Starting from none (a model affine in the inputs), the output whose coarse lattice
    (``n_centers`` per selected output) lowers the held-out misfit most is added, while
    the misfit falls by more than ``min_gain`` and at most ``max_dims`` are chosen.
    Misfit: the model ``dz/dt = W' ([1; v] kron S(z_sel))`` fitted on every other log
    and scored on the rest, both sides low-passed at ``bandwidth`` Hz.

    Parameters
    ----------
    logs : list of IOLog (at least 2)
    z_of, v_of : callables (the bank's normalisation)
    max_dims : int

    Returns
    -------
    (list of int, list of float)
        The chosen output indices in the order chosen, and the misfit after each step
        (the first entry: no output).
    """
    from scipy.signal import butter, filtfilt

    p = logs[0].y.shape[1]
    dt0 = float(np.median(np.diff(logs[0].t)))
    bb, aa = butter(2, min(0.9, 2 * bandwidth * dt0))
    pad = int(round(1.0 / dt0))
    dec = max(1, int(0.1 / (bandwidth * dt0)))
    data = []
    for lg in logs:
        Z = z_of(lg.y)
        V = v_of(lg.u)
        Y = filtfilt(bb, aa, (Z[1:] - Z[:-1]) / np.diff(lg.t)[:, None], axis=0)[pad:-pad:dec]
        data.append((Z[:-1], V[:-1], Y))

    def misfit(sel):
        if sel:
            lat = RBFLattice(-1.2 * np.ones(len(sel)), 1.2 * np.ones(len(sel)), n_centers,
                             inputs=sel)

        def block(Z, V):
            S = lat.features(Z) if sel else np.ones((len(Z), 1))
            return filtfilt(bb, aa, features_u(S, V), axis=0)[pad:-pad:dec]
        return heldout_misfit([(block(Z, V), Y) for Z, V, Y in data])

    chosen, history = [], [misfit([])]
    while len(chosen) < min(max_dims, p):
        best = min((misfit(chosen + [i]), i) for i in range(p) if i not in chosen)
        if not best[0] < (1 - min_gain) * history[-1]:
            break
        chosen.append(best[1])
        history.append(best[0])
    return chosen, history


def heldout_misfit(blocks, ridge=1e-3) -> float:
    """Least squares fitted on every other ``(X, Y)`` block, squared misfit on the rest."""
    G, r, test = 0.0, 0.0, []
    for i, (X, Y) in enumerate(blocks):
        if i % 2 == 0:
            G = G + X.T @ X
            r = r + X.T @ Y
        else:
            test.append((X, Y))
    G = G + ridge * np.trace(G) / G.shape[0] * np.eye(G.shape[0])
    W = np.linalg.solve(G, r)
    return float(sum(np.sum((Y - X @ W) ** 2) for X, Y in test))
