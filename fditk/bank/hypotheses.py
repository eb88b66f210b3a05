"""Sensor-fault hypotheses beside the learned modes: an unknown constant offset
``y_i = x_i + b_i`` or scale ``y_i = (1 + s_i) x_i`` of a group of outputs.

On the nominal model, the correction ``beta`` of each FI window minimises the squared
observer error ``e0_k + J_k beta`` (linearised at ``beta = 0``; ``J`` the sensitivity of
the error to the correction, propagated through the observer); the hypothesis's FI
signal is the windowed ``||e0 + J beta||_1``.
"""
from __future__ import annotations

import numpy as np

from fditk.bank.observers import full_windows, observer_scan
from fditk.bank.rbf import features_u
from fditk.errors import BankError

__all__ = ["sensor_kinds", "make_hypotheses", "hypothesis_signals"]

KINDS = ("offset", "scale")


def sensor_kinds(sensor_faults) -> list:
    """``sensor_faults`` (None, a kind or kinds) as a list of kinds (not checked)."""
    if sensor_faults is None:
        return []
    return [sensor_faults] if isinstance(sensor_faults, str) else list(sensor_faults)


def make_hypotheses(sensor_faults, sensor_groups, modes, y_names) -> list:
    """The hypotheses ``[{"name", "kind", "channels"}, ...]``, kinds outer, groups inner.

    Parameters
    ----------
    sensor_faults : None, str or sequence of {"offset", "scale"}
    sensor_groups : None or sequence of sequences of output names
        Default: each output on its own.  Names may carry the ``y_`` prefix.
    modes : list of str
        The learned modes (must hold ``"nominal"`` when there are hypotheses).
    y_names : list of str
        The outputs; ``channels`` are indices into them.
    """
    kinds = sensor_kinds(sensor_faults)
    if not kinds:
        return []
    if "nominal" not in modes:
        raise BankError("ObserverBank: sensor_faults need a 'nominal' mode (the sensor "
                        "hypotheses use the fault-free model)")
    groups = sensor_groups
    if groups is None:
        groups = [[n] for n in y_names]
    hyps = []
    for kind in kinds:
        for g in groups:
            g = [str(x)[2:] if str(x).startswith("y_") else str(x) for x in g]
            bad = [x for x in g if x not in y_names]
            if bad or not g:
                raise BankError(f"ObserverBank: sensor group {g!r} names outputs {bad} "
                                f"that the logs do not have (outputs {y_names})")
            idx = [y_names.index(x) for x in g]
            hyps.append({"name": f"{kind}(" + ",".join(f"y_{x}" for x in g) + ")",
                         "kind": kind, "channels": idx})
    return hyps


def _model_jacobian(S, Z, V, W, lattice):
    """``d model / d z`` at each sample, (n, p, p): ``dS_i/dz_d = -2 (z_d - c_id) / eta_d^2 S_i``."""
    n, p = Z.shape
    grid = lattice.center_grid()
    M = np.zeros((n, p, p))
    for d, i in enumerate(lattice.inputs):
        gd = -2.0 * (Z[:, i:i + 1] - grid[None, :, d]) / lattice.eta[d] ** 2
        M[:, :, i] += features_u(S * gd, V) @ W
    return M


def _sensitivity(M, R, phi, hold):
    """``J = Sig + R``: the observer error's sensitivity to the correction, (n, p, q)."""
    n, p, q = R.shape
    Sig = np.empty((n, p, q))
    Sig[0] = -R[0]
    for k in range(n - 1):
        Sig[k + 1] = phi[k] * Sig[k] - (1 - phi[k]) * R[k] - hold[k] * (M[k] @ R[k])
    return Sig + R


def hypothesis_signals(t, y, Z, V, W, lattice, hypotheses, y_scale, observer_gain, T):
    """FI signals of the sensor hypotheses on one log, with the nominal weights.

    Parameters
    ----------
    t : (n,) array, s
    y : (n, p) array
        Outputs in physical units (a scale acts on them).
    Z, V : (n, p), (n, m) arrays
        Normalised outputs and (effective) inputs.
    W : (N (1 + m), p) array
        Nominal weights.
    lattice : fditk.bank.rbf.RBFLattice
    hypotheses : list of dict
        From :func:`make_hypotheses`.
    y_scale : (p,) array
        Output half-ranges (normalisation), units of ``y``.
    observer_gain : float, 1/s
    T : float, s
        FI window.

    Returns
    -------
    signals : (n, H) array
        NaN where the window is not full.
    correction : (n, H) array
        Size of the estimated correction (offsets over ``y_scale``, or relative scales).
    """
    H = len(hypotheses)
    t = np.asarray(t, float)
    n, p = Z.shape
    S = lattice.features(Z)
    Phi = features_u(S, V)
    zb = observer_scan(t, Z, (Phi @ W)[:, None, :], observer_gain)[:, 0, :]
    e0 = zb - Z
    M = _model_jacobian(S, Z, V, W, lattice)
    dt = np.diff(t)
    phi = np.exp(-observer_gain * dt)
    hold = (1 - phi) / observer_gain
    out = np.full((n, H), np.nan)
    bnorm = np.full((n, H), np.nan)
    start = np.searchsorted(t, t - T, side="left")
    valid = full_windows(t, T)
    wq = np.zeros(n)          # trapezoid weights of each sample's two half-intervals
    wq[:-1] += 0.5 * dt
    wq[1:] += 0.5 * dt
    for h, hyp in enumerate(hypotheses):
        ch = hyp["channels"]
        q = len(ch)
        R = np.zeros((n, p, q))          # dz_true / d beta = -R
        for c, i in enumerate(ch):
            R[:, i, c] = (1.0 / y_scale[i]) if hyp["kind"] == "offset" else y[:, i] / y_scale[i]
        J = _sensitivity(M, R, phi, hold)
        # cumulative windowed normal equations (sample weights wq)
        JJ = np.einsum("npq,npr->nqr", J, J) * wq[:, None, None]
        Je = np.einsum("npq,np->nq", J, e0) * wq[:, None]
        cJJ = np.concatenate([np.zeros((1, q, q)), np.cumsum(JJ, axis=0)])
        cJe = np.concatenate([np.zeros((1, q)), np.cumsum(Je, axis=0)])
        ks = np.flatnonzero(valid)
        if not ks.size:
            continue
        j0 = start[ks]
        A = cJJ[ks + 1] - cJJ[j0]
        bvec = cJe[ks + 1] - cJe[j0]
        A = A + 1e-9 * (np.trace(A, axis1=1, axis2=2)[:, None, None] / q + 1e-300) * \
            np.eye(q)[None]
        beta = -np.linalg.solve(A, bvec[:, :, None])[:, :, 0]        # (nk, q)
        wb = np.array([1.0 / y_scale[i] if hyp["kind"] == "offset" else 1.0 for i in ch])
        bnorm[ks, h] = np.linalg.norm(beta * wb[None, :], axis=1)
        L = int(np.max(ks - j0)) + 1
        off = np.arange(-L + 1, 1)
        for c0 in range(0, len(ks), 2000):      # bounded memory on long logs
            kc, jc, bc = ks[c0:c0 + 2000], j0[c0:c0 + 2000], beta[c0:c0 + 2000]
            idx = kc[:, None] + off[None, :]                          # (nk, L)
            inwin = idx >= jc[:, None]
            idc = np.clip(idx, 0, None)
            ek = e0[idc] + np.einsum("nlpq,nq->nlp", J[idc], bc)
            l1 = np.abs(ek).sum(axis=2)
            tw = t[idc]
            seg = 0.5 * (l1[:, 1:] + l1[:, :-1]) * np.diff(tw, axis=1)
            seg = np.where(inwin[:, 1:] & inwin[:, :-1], seg, 0.0)
            span = t[kc] - t[jc]
            with np.errstate(invalid="ignore", divide="ignore"):
                out[kc, h] = np.where(span > 0, seg.sum(axis=1) / span, np.nan)
    return out, bnorm
