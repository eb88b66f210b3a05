"""The output-error model class: outputs predicted from the input history alone.

Beside the paper's RBF form ``dy/dt = f(y) + g(y) u`` (:mod:`~fditk.bank.rbf`), a plant
whose outputs lag its commands by more than the observer can bridge (pneumatic
chambers, long tubes) is better described by a predictor of the outputs from the
recent input history (an output-error / NARX model with no output feedback)::

    zhat(t) = W' phi(t),   phi = [1; ubar_j(t - d_l); ubar_i ubar_j (t - d_l); ubar_j^3 (t - d_l)]

with ``ubar = lag_tau(v)`` the normalised inputs through a first-order filter of time
constant ``tau`` [s], delays ``d_l = 0, dd, 2 dd, ..., D`` [s] and the products up to
``degree`` (1: linear; 2: + pairwise products; 3: + cubes).  ``W`` is ridge least
squares on a mode's logs, so a mode's model from several logs is the solution of their
summed normal equations (the merge), and a model without one log (for the
leave-one-out thresholds) is that sum minus the log's share.

The FI "observer" of a mode is its predictor (an output-error model has no state to
correct), and its FI signal is the bank's ``1/T int sum_i |e_i| / s_i`` with
``e = zhat - z`` and ``s_i`` the output's held-out prediction noise (so an output the
models predict well counts more than a noisy one).

:func:`choose_spec` picks ``tau``, ``dd``, ``D`` and ``degree`` by leave-logs-out
cross-validation of the prediction error within each mode.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement

import numpy as np

from fditk.bank.inputdyn import _delayed, _filter

__all__ = ["OESpec", "features", "normal_equations", "solve", "choose_spec", "SPEC_GRID"]


@dataclass(frozen=True)
class OESpec:
    """Input-history features: filter ``tau`` [s], delay step ``step`` [s], longest
    delay ``max_delay`` [s], polynomial ``degree`` (1-3)."""

    tau: float = 0.2
    step: float = 0.25
    max_delay: float = 2.5
    degree: int = 3

    @property
    def delays(self) -> np.ndarray:
        return np.arange(0.0, self.max_delay + 1e-9, self.step)

    @property
    def warmup(self) -> float:
        """Start of a log [s] before the input history the features need is in it."""
        return self.max_delay + 3.0 * self.tau

    def to_dict(self) -> dict:
        return {"tau": self.tau, "step": self.step, "max_delay": self.max_delay,
                "degree": int(self.degree)}


def features(spec: OESpec, t, V) -> np.ndarray:
    """``phi`` of every sample, ``(n, q)``: ``V`` (n, m) normalised effective inputs."""
    t = np.asarray(t, float)
    V = np.asarray(V, float)
    n, m = V.shape
    Ub = np.column_stack([_filter(t, V[:, j], 0.0, spec.tau) for j in range(m)])
    cols = [np.ones(n)]
    pairs = list(combinations_with_replacement(range(m), 2))
    for d in spec.delays:
        Ud = np.column_stack([_delayed(t, Ub[:, j], d) for j in range(m)])
        cols.extend(Ud.T)
        if spec.degree >= 2:
            cols.extend(Ud[:, i] * Ud[:, j] for i, j in pairs)
        if spec.degree >= 3:
            cols.extend(Ud.T ** 3)
    return np.column_stack(cols)


def normal_equations(spec, t, V, Z, keep=None, stride=1, Phi=None):
    """``(A, b)`` = ``(Phi' Phi, Phi' Z)`` over the samples ``keep`` (after the warm-up
    by default), every ``stride``-th."""
    if Phi is None:
        Phi = features(spec, t, V)
    if keep is None:
        keep = (np.asarray(t) - t[0]) >= spec.warmup
    idx = np.flatnonzero(keep)[::stride]
    X = Phi[idx]
    return X.T @ X, X.T @ np.asarray(Z)[idx]


def solve(A, b, ridge=1e-3) -> np.ndarray:
    """Ridge solution ``(A + ridge mean(diag A) I)^-1 b``, ``(q, p)``."""
    lam = ridge * float(np.mean(np.diag(A))) + 1e-12
    return np.linalg.solve(A + lam * np.eye(A.shape[0]), b)


#: Candidate feature sets of :func:`choose_spec` (filter, delay step, longest delay, degree).
SPEC_GRID = tuple(OESpec(tau, step, D, deg) for tau in (0.1, 0.3) for step in (0.25,)
                  for D in (1.5, 2.5) for deg in (1, 2, 3))


def choose_spec(data_by_mode, ridge=1e-3, grid=SPEC_GRID, max_logs=4, stride=4):
    """The feature set with the least leave-one-log-out prediction error.

    Parameters
    ----------
    data_by_mode : dict ``{mode: [(t, V, Z), ...]}``
        Normalised effective inputs and outputs of the training logs.

    Returns
    -------
    spec : OESpec
    scores : list of ``(spec dict, held-out RMS)`` (normalised output units, pooled over
        the modes and outputs), best first.
    """
    scores = []
    for spec in grid:
        sse, cnt = 0.0, 0
        for logs in data_by_mode.values():
            logs = logs[:max_logs]
            phis = [features(spec, t, V) for t, V, Z in logs]
            eqs = [normal_equations(spec, t, V, Z, stride=stride, Phi=P)
                   for (t, V, Z), P in zip(logs, phis)]
            A = sum(e[0] for e in eqs)
            b = sum(e[1] for e in eqs)
            for (t, V, Z), P, (Aj, bj) in zip(logs, phis, eqs):
                W = solve(A - Aj, b - bj, ridge)
                idx = np.flatnonzero((t - t[0]) >= spec.warmup)[::stride]
                r = P[idx] @ W - Z[idx]
                sse += float(np.sum(r ** 2))
                cnt += r.size
        scores.append((spec, np.sqrt(sse / cnt)))
    scores.sort(key=lambda s: s[1])
    return scores[0][0], [(s.to_dict(), float(r)) for s, r in scores]


def fit_oe(bank, logs_by_mode):
    """Fit the output-error class on ``bank``'s normalised training logs.

    Returns
    -------
    spec : OESpec (chosen by :func:`choose_spec`)
    scores : list (see :func:`choose_spec`)
    eqs : dict ``{mode: [(A, b), ...]}`` per log (for the leave-one-out models)
    weights : dict ``{mode: (q, p) array}``
    error_scale : (p,) array
        Held-out prediction RMS of every output (normalised units), pooled over the
        modes: the noise the FI signal is measured in.
    """
    data = {m: [(lg.t, bank.normalized_inputs(bank.effective_inputs(lg)),
                 bank.normalized_outputs(lg.y)) for lg in logs]
            for m, logs in logs_by_mode.items()}
    spec, scores = choose_spec(data, bank.ridge)
    eqs, weights, sq, cnt = {}, {}, 0.0, 0
    for m, logs in data.items():
        phis = [features(spec, t, V) for t, V, Z in logs]
        eqs[m] = [normal_equations(spec, t, V, Z, Phi=P) for (t, V, Z), P in zip(logs, phis)]
        A = sum(e[0] for e in eqs[m])
        b = sum(e[1] for e in eqs[m])
        weights[m] = solve(A, b, bank.ridge)
        for (t, V, Z), P, (Aj, bj) in zip(logs, phis, eqs[m]):
            keep = (t - t[0]) >= spec.warmup
            r = P[keep] @ solve(A - Aj, b - bj, bank.ridge) - Z[keep]
            sq = sq + np.sum(r ** 2, axis=0)
            cnt += int(keep.sum())
    error_scale = np.sqrt(sq / max(cnt, 1))
    return spec, scores, eqs, weights, np.maximum(error_scale, 1e-9)


def held_out_weights(bank, mode, j) -> np.ndarray:
    """The model of ``mode`` learned without its training log ``j``."""
    eqs = bank.oe_equations_[mode]
    A = sum(e[0] for k, e in enumerate(eqs) if k != j)
    b = sum(e[1] for k, e in enumerate(eqs) if k != j)
    return solve(A, b, bank.ridge)


def oe_signals(bank, t, y, u, weights, T):
    """FI signals of output-error models ``weights`` (list of K (q, p) arrays) on a log:
    ``(signals (n, K), valid (n,), errors (n, K, p))`` with the errors in units of
    each output's prediction noise and the signal their mean over the outputs,
    averaged over the window ``T`` [s] (NaN where not valid: before a full window or
    within the features' warm-up)."""
    from fditk.bank.observers import moving_average

    t = np.asarray(t, float)
    Z = bank.normalized_outputs(y)
    Phi = features(bank.oe_spec_, t, bank.normalized_inputs(u))
    K, p = len(weights), Z.shape[1]
    e = ((Phi @ np.hstack(weights)).reshape(len(t), K, p) - Z[:, None, :]) / bank.error_scale_
    sig, valid = moving_average(t, np.abs(e).mean(axis=2), T)
    valid &= (t - t[0]) >= bank.oe_spec_.warmup
    sig[~valid] = np.nan
    return sig, valid, e
