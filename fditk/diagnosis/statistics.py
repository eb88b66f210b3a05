"""The evidence for an effect: held-out consistency, F-test with the effective sample
size of an autocorrelated residual, materiality, and parameter standard deviations."""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.signals import acf_time

__all__ = ["heldout_test", "f_test", "explained_fraction", "rms_change", "parameter_std",
           "hac_variance", "batch_means_variance", "interval_factor"]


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
    r"""One standard deviation of candidate ``k``'s reported parameters in the set ``S``.

    Robust to a colored residual (the low-passed momentum residual always is) and to a
    model class that is not the plant's (what no candidate explains is then a function
    of the motion: neither white, nor of one level over the log, nor independent of the
    responses): a heteroskedasticity- and autocorrelation-consistent (HAC) sandwich.  With
    ``G_t`` the weighted responses of the columns of ``S`` at sample ``t``,
    ``A = sum_t G_t^T G_t``, ``e_t`` the weighted residual with ``S`` fitted (``e`` is that
    residual, ``(n, nv)`` N m) and the scores ``s_t = G_t^T e_t`` (they sum to zero at the
    estimate),

    .. math::  \operatorname{cov}\hat\theta = A^{-1}\,\Omega\,A^{-1}, \qquad
               \Omega = \operatorname{var}\Big(\sum_t s_t\Big)

    with :math:`\Omega` from overlapping batch means of the projected scores
    :math:`A^{-1} s_t` (:func:`hac_variance`: the Bartlett-kernel Newey-West estimate,
    its bandwidth set by the scores' and the residual's autocorrelation, see there).  The
    value returned is the half-width of the 95 % interval divided by 1.96 (the batch
    means' Student factor, :func:`interval_factor`, is in it), so that ``value +- 1.96 std``
    is that interval however few independent stretches the log holds.  A white residual
    and a right model give back the least-squares ``sigma^2 A^{-1}``.

    The effect class turns the linear coordinates' values into its parameters'
    (:meth:`~fditk.model.effects.Effect.std_from_linear`).
    """
    c = problem.cands[k]
    cols = problem.cols(S)
    pos = {g: i for i, g in enumerate(cols)}
    th = problem.fit(cols)
    idx = [pos[g] for g in c.cols]
    H = _inverse_rows(problem.gram(cols), idx)                  # (p, m) rows of A^-1
    if not np.all(np.isfinite(H)):
        return c.cls.std_from_linear(th[idx], np.full(len(idx), np.inf))
    n = e.shape[0]
    z = np.zeros((n, len(idx)))                                 # projected scores A^-1 s_t
    for i, (ids, R) in enumerate(problem.per_joint):
        loc = [j for j, g in enumerate(ids) if g in pos]
        if not loc:
            continue
        Hi = H[:, [pos[ids[j]] for j in loc]]
        z += (problem.w[i] ** 2 * e[:, i])[:, None] * (R[:, loc] @ Hi.T)
    z -= z.mean(axis=0)
    tau = max([acf_time(z[:, j]) for j in range(z.shape[1])]
              + [acf_time(e[:, i]) for i in c.joints_idx])
    var, dof = hac_variance(z, tau)
    sd = np.sqrt(np.maximum(var * n / max(n - len(cols), 1), 0.0)) * interval_factor(dof)
    return c.cls.std_from_linear(th[idx], sd)


#: The smallest HAC bandwidth, in integrated autocorrelation times (see hac_variance).
HAC_BATCHES = 4.0
#: The largest HAC bandwidth, as a fraction of the log (at least 10 batches' worth).
HAC_MAX_FRACTION = 0.1


def hac_variance(z, tau=1.0):
    """The variance of ``sum_t z_t`` per column, and the bandwidth that gave it.

    Parameters
    ----------
    z : (n, p) array
        Centred scores.
    tau : float
        Their integrated autocorrelation time (samples,
        :func:`~fditk.diagnosis.signals.acf_time`).

    Returns
    -------
    var : (p,) array
        The largest overlapping-batch-means estimate (:func:`batch_means_variance`) over
        the bandwidths ``HAC_BATCHES * tau`` and every power of two up to
        ``HAC_MAX_FRACTION * n``.  A bandwidth below the scores' correlation
        underestimates; the largest over the grid does not, also when the residual has
        two time scales (a fast oscillation whose autocorrelation turns negative early,
        so that ``tau`` is set by it, and a slow component the responses pick up, which
        sets the variance that matters).
    dof : (p,) array
        Its degrees of freedom: ``1.5 (B - 1)`` for ``B`` batches of that bandwidth
        (Meketon and Schmeiser), with ``B`` the batches' effective number
        ``3 (sum S_j^2)^2 / sum S_j^4`` (``S_j`` the sums of the non-overlapping batches,
        Satterthwaite) when fewer carry the variance: a score made of a few bursts (a
        disturbance that grows with speed, a log that moves in a few strokes) holds fewer
        independent pieces than batches.
    """
    n = z.shape[0]
    top = max(int(n * HAC_MAX_FRACTION), 1)
    grid = {int(min(max(np.ceil(HAC_BATCHES * tau), 1), top))}
    grid = np.array(sorted(grid | {2 ** j for j in range(int(np.log2(top)) + 1)}))
    est = np.array([batch_means_variance(z, g) for g in grid])     # (len(grid), p)
    best = np.argmax(est, axis=0)
    dof = np.empty(z.shape[1])
    for j, g in enumerate(grid[best]):
        m = n // g
        S2 = z[:m * g, j].reshape(m, g).sum(axis=1) ** 2
        eff = min(m, 3 * S2.sum() ** 2 / max(np.sum(S2 ** 2), 1e-300)) if S2.any() else m
        dof[j] = max(1.5 * (eff - 1.0), 1.0)
    return est[best, np.arange(z.shape[1])], dof


def interval_factor(dof):
    """``t_0.975(dof) / z_0.975``: the factor of a 95 % interval's half-width over 1.96 SD
    for a variance with ``dof`` degrees of freedom (scalar or array)."""
    from scipy import stats

    dof = np.maximum(np.asarray(dof, float), 1.0)
    return stats.t.ppf(0.975, dof) / stats.norm.ppf(0.975)


def _inverse_rows(A, idx):
    """Rows ``idx`` of ``A^-1`` (``inf`` where ``A`` is singular)."""
    E = np.zeros((A.shape[0], len(idx)))
    E[idx, np.arange(len(idx))] = 1.0
    try:
        return np.linalg.solve(A, E).T
    except np.linalg.LinAlgError:
        return np.full((len(idx), A.shape[0]), np.inf)


def batch_means_variance(z, b) -> np.ndarray:
    """Variance of ``sum_t z_t`` from overlapping batch means of length ``b``, per column.

    ``z : (n, p)``, centred; returns ``(p,)``: the overlapping-batch-means estimate of
    Meketon and Schmeiser (1984), ``n^2 / (b (n - b + 1) (n - b))`` times the sum of the
    squared sums of every window of ``b`` consecutive samples (``b = 1``: the white
    ``n / (n - 1) sum z_t^2``), the Bartlett-kernel HAC estimate with the bias of the
    centring removed, in ``O(n p)``.
    """
    n = z.shape[0]
    b = int(min(max(b, 1), n - 1))
    cs = np.vstack([np.zeros((1, z.shape[1])), np.cumsum(z, axis=0)])
    win = cs[b:] - cs[:-b]                                      # (n - b + 1, p)
    return np.sum(win ** 2, axis=0) * n * n / (b * (n - b + 1) * (n - b))
