"""The evidence for an effect: held-out consistency, F-test with the effective sample
size of an autocorrelated residual, materiality, and parameter standard deviations."""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.signals import acf_time

__all__ = ["heldout_test", "f_test", "explained_fraction", "rms_change", "parameter_std"]


def heldout_test(d) -> float:
    """One-sided p-value that held-out SSE improvements ``d`` (one per fold) are positive.

    The smaller of a t-test and a sign test over the contiguous blocks: blocks of a
    few seconds are close to independent even when samples are not, which a
    sample-level test cannot assume.
    """
    from scipy import stats

    d = np.asarray(d, float)
    if d.size < 3:
        return 0.0 if np.all(d > 0) else 1.0
    m, sd = d.mean(), d.std(ddof=1)
    if m <= 0:
        return 1.0
    p_t = 0.0 if sd == 0 else float(stats.t.sf(m / (sd / np.sqrt(d.size)), d.size - 1))
    # the sign test is robust to one block carrying most of the excitation (a swing-up)
    p_sign = float(stats.binom.sf(int(np.sum(d > 0)) - 1, d.size, 0.5))
    return min(p_t, p_sign)


def f_test(problem, sse0, sse1, extra, S, J) -> float:
    """p-value of adding ``extra`` parameters to the set ``S`` on joints ``J``.

    The residual's effective sample size is ``n / tau`` per joint, ``tau`` its
    integrated autocorrelation time (:func:`~fditk.diagnosis.signals.acf_time`).
    """
    from scipy import stats

    if sse1 <= 0 or extra <= 0:
        return 0.0 if sse1 < sse0 else 1.0
    e = problem.current_residual(S)
    n_eff = 0.0
    for i in J:
        n_eff += e.shape[0] / acf_time(e[:, i])
    cands = problem.cands
    p_tot = sum(cands[s].ncols for s in S if set(cands[s].joints_idx) & set(J))
    dof = max(n_eff - p_tot, 1.0)
    F = ((sse0 - sse1) / extra) / (sse1 / dof)
    if F <= 0:
        return 1.0
    return float(stats.f.sf(F, extra, dof))


def explained_fraction(sse_before, sse_after, sse_nominal, J) -> float:
    """Share of the nominal residual energy of joints ``J`` an effect removes."""
    return float((sse_before[J].sum() - sse_after[J].sum()) / max(sse_nominal[J].sum(), 1e-300))


def rms_change(sse_before, sse_after, n_samples, J) -> float:
    """RMS change of the (weighted) residual on joints ``J`` an effect makes."""
    return float(np.sqrt(max(sse_before[J].sum() - sse_after[J].sum(), 0.0)
                         / (n_samples * len(J))))


def parameter_std(problem, k, S, e) -> dict:
    """One standard deviation of candidate ``k``'s reported parameters in the set ``S``.

    Autocorrelation-aware: the least-squares covariance ``sigma² (G^T G)^-1`` times the
    residual's integrated autocorrelation time on the candidate's joints; ``e`` is the
    residual with ``S`` fitted.  The effect class turns the linear coordinates' values
    into its parameters' (:meth:`~fditk.model.effects.Effect.std_from_linear`).
    """
    c = problem.cands[k]
    cols = problem.cols(S)
    pos = {g: i for i, g in enumerate(cols)}
    th = problem.fit(cols)
    m = len(cols)
    A = problem.gram(cols)
    J = c.joints_idx
    n = e.shape[0]
    sse = sum(np.sum((e[:, i] * problem.w[i]) ** 2) for i in J)
    tau_i = np.mean([acf_time(e[:, i]) for i in J])
    sigma2 = sse / max(n * len(J) - m, 1)
    try:
        cov = np.linalg.inv(A) * sigma2 * tau_i
    except np.linalg.LinAlgError:
        cov = np.full((m, m), np.inf)
    idx = [pos[g] for g in c.cols]
    sd = np.sqrt(np.maximum(np.diag(cov)[idx], 0.0))
    return c.cls.std_from_linear(th[idx], sd)
