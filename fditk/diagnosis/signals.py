"""Signal helpers of the diagnosis: low-pass, autocorrelation time, binned means,
cross-correlation, the stretches where a residual is large, and joining logs.

Time runs along axis 0 everywhere: ``(n_samples, n_joints)``.
"""
from __future__ import annotations

import functools

import numpy as np

from fditk.io import RobotLog

__all__ = ["zero_phase_lowpass", "acf_time", "cross_correlation", "binned", "large_windows",
           "worst_windows", "concatenate_logs", "residual_diagnostics"]


def zero_phase_lowpass(t, x, K):
    """Zero-phase 4th-order Butterworth at ``min(K) / 2 pi`` Hz (mean sample rate).

    Parameters
    ----------
    t : (n,) array, s
    x : (n, ...) array
    K : float or (nv,) array, 1/s
        Residual gains; the cut-off is the residual's own bandwidth.

    Returns
    -------
    (n, ...) array
        ``x`` itself when the cut-off is above 0.45 times the sample rate.
    """
    from scipy.signal import sosfiltfilt

    fs = float((len(t) - 1) / (t[-1] - t[0]))
    fc = float(np.min(K)) / (2 * np.pi)
    if fc >= 0.45 * fs:
        return x
    return sosfiltfilt(_butter4(fc, fs).copy(), x, axis=0)


@functools.lru_cache(maxsize=64)
def _butter4(fc, fs):
    """The 4th-order Butterworth low-pass at ``fc`` Hz (sample rate ``fs``), as SOS (a
    diagnosis filters many blocks at the same cut-off: designed once)."""
    from scipy.signal import butter

    sos = butter(4, fc, fs=fs, output="sos")
    sos.flags.writeable = False          # shared: each caller filters with a copy
    return sos


def acf_time(x, max_lag=None) -> float:
    """Integrated autocorrelation time (samples) with Geyer's initial positive sequence.

    Parameters
    ----------
    x : (n,) array
    max_lag : int, optional
        Default ``n // 4``.

    Returns
    -------
    float
        ``1 + 2 sum_k rho_k`` over the initial positive lags, at most ``n / 20``.
    """
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    if n < 4 or not np.any(x):
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf /= acf[0]
    max_lag = n // 4 if max_lag is None else max_lag
    tau = 1.0
    for k in range(1, max_lag):
        if acf[k] <= 0.0:
            break
        tau += 2 * acf[k]
    return float(min(tau, n / 20.0))


def cross_correlation(r, x, max_lag):
    """Normalised cross-correlation ``corr(r[k], x[k - lag])`` for lags ``-max_lag..max_lag``.

    Returns
    -------
    lags : (2 max_lag + 1,) int array, samples
    c : (2 max_lag + 1,) array, in [-1, 1]
    """
    r = np.asarray(r, float) - np.mean(r)
    x = np.asarray(x, float) - np.mean(x)
    den = np.sqrt(np.sum(r * r) * np.sum(x * x))
    lags = np.arange(-max_lag, max_lag + 1)
    if den == 0:
        return lags, np.zeros(lags.size)
    # sum_k r[k] x[k - lag] for every lag at once: the circular correlation of the two
    # zero-padded signals (no wrap-around for |lag| < n_fft - n), O(n log n)
    n_fft = 1 << int(np.ceil(np.log2(r.size + max_lag + 1)))
    cc = np.fft.irfft(np.fft.rfft(r, n_fft) * np.conj(np.fft.rfft(x, n_fft)), n_fft)
    out = cc[lags % n_fft] / den
    return lags, out


def binned(x, y, bins=20):
    """Mean and standard deviation of ``y`` in equal-count bins of ``x``.

    Returns
    -------
    centres, means, stds : (m,) arrays, ``m <= bins`` (bins with fewer than 3 samples dropped)
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    nb = max(len(edges) - 1, 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
    count = np.bincount(idx, minlength=nb)
    keep = count >= 3
    cnt = np.maximum(count, 1)
    mx = np.bincount(idx, x, nb) / cnt
    my = np.bincount(idx, y, nb) / cnt
    var = np.bincount(idx, (y - my[idx]) ** 2, nb) / cnt
    return mx[keep], my[keep], np.sqrt(var[keep])


def large_windows(t, r, joints, factor=2.0, min_len=0.05, top=3) -> list:
    """Time windows where ``|r|`` exceeds ``factor`` times its RMS, largest peaks first.

    Returns
    -------
    list of dict
        ``{"joint", "start_s", "end_s", "peak"}`` (peak in N m), at most ``top`` per joint.
    """
    out = []
    for i, j in enumerate(joints):
        x = np.abs(r[:, i])
        thr = factor * np.sqrt(np.mean(x**2))
        if thr == 0:
            continue
        on = x > thr
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        wins = []
        for a, b in zip(edges[::2], edges[1::2]):
            if t[b - 1] - t[a] >= min_len:
                wins.append({"joint": j, "start_s": float(t[a]), "end_s": float(t[b - 1]),
                             "peak": float(r[a:b, i][np.argmax(x[a:b])])})
        wins.sort(key=lambda w: -abs(w["peak"]))
        out += wins[:top]
    return out


def worst_windows(t, r, joints, joint, fraction=0.8, min_len=0.05, top=5) -> dict:
    """Where a residual is largest in absolute terms over all joints.

    The level is ``fraction`` of the peak ``|r|`` of ``joint`` (the largest misfit); on
    every joint the stretches where ``|r|`` reaches it (gaps shorter than ``min_len``
    closed, stretches shorter than ``min_len`` dropped except the one holding the peak,
    each shown at least ``min_len`` wide), at most ``top`` per joint, largest peaks first.
    Joints whose residual never reaches the level have none: a small joint's relatively
    large stretch is not where the model fails most.

    Parameters
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m
    joints : list of str
    joint : str
        The joint whose peak sets the level.

    Returns
    -------
    dict
        ``{"joint", "level", "fraction", "windows"}``: ``level`` in N m, ``windows`` a list of
        ``{"joint", "start_s", "end_s", "peak", "peak_s"}`` (``peak`` signed, N m, at
        ``peak_s``), largest ``|peak|`` first over all joints.
    """
    t = np.asarray(t, float)
    x = np.abs(np.asarray(r, float))
    k = list(joints).index(joint)
    level = float(fraction * np.max(x[:, k])) if x.shape[0] else 0.0
    out = []
    if level > 0:
        for i, j in enumerate(joints):
            on = x[:, i] >= level
            if not on.any():
                continue
            edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
            spans = [[a, b] for a, b in zip(edges[::2], edges[1::2])]   # samples [a, b)
            merged = [spans[0]]
            for a, b in spans[1:]:
                if t[a] - t[merged[-1][1] - 1] < min_len:
                    merged[-1][1] = b
                else:
                    merged.append([a, b])
            ipk = int(np.argmax(x[:, i]))
            wins = []
            for a, b in merged:
                if t[b - 1] - t[a] < min_len and not a <= ipk < b:
                    continue
                m = a + int(np.argmax(x[a:b, i]))
                lo, hi = float(t[a]), float(t[b - 1])
                if hi - lo < min_len:
                    mid = 0.5 * (lo + hi)
                    lo, hi = mid - 0.5 * min_len, mid + 0.5 * min_len
                wins.append({"joint": j, "start_s": lo, "end_s": hi,
                             "peak": float(r[m, i]), "peak_s": float(t[m])})
            wins.sort(key=lambda w: -abs(w["peak"]))
            out += wins[:top]
    out.sort(key=lambda w: -abs(w["peak"]))
    return {"joint": joint, "level": level, "fraction": float(fraction), "windows": out}


def concatenate_logs(logs):
    """One log of several (time shifted to continue; for plots and statistics only)."""
    if len(logs) == 1:
        return logs[0]
    ts, off = [], 0.0
    for lg in logs:
        dt = np.median(np.diff(lg.t)) if lg.n_samples > 1 else 1e-3
        ts.append(lg.t - lg.t[0] + off)
        off = ts[-1][-1] + dt
    cat = lambda name: np.concatenate([getattr(lg, name) for lg in logs], axis=0)
    return RobotLog(np.concatenate(ts), cat("q"), cat("dq"), cat("tau"), list(logs[0].joints),
                    {}, " + ".join(str(lg.path) for lg in logs))


def residual_diagnostics(log, before, after, joints, max_lag_s=0.5) -> dict:
    """What the report shows of how a residual depends on the signals.

    Parameters
    ----------
    log : RobotLog
    before, after : (n, nv) arrays, N m
        Residual of the model and with the effects found (``after`` may be None).
    joints : list of str

    Returns
    -------
    dict
        ``binned[joint][signal] = {"before": (c, m, s), "after": (c, m, s) or None}`` for
        the signals ``dq``, ``q``, ``tau``; ``xcorr[joint][signal] = c`` (lags in
        ``xcorr_lags_s``) for ``dq``, ``sign(dq)``, ``q``, ``tau``; ``xcorr_bound`` (the
        99 % bound of a white residual) and ``xcorr_lag0[joint][signal]``.
    """
    n = log.n_samples
    dt = log.duration / max(n - 1, 1)
    L = max(1, int(max_lag_s / dt))
    stride = max(1, L // 50)
    bins, xc, lag0 = {}, {}, {}
    lags_s = None
    for i, j in enumerate(joints):
        bins[j] = {name: {"before": binned(x, before[:, i]),
                          "after": None if after is None else binned(x, after[:, i])}
                   for x, name in ((log.dq[:, i], "dq"), (log.q[:, i], "q"),
                                   (log.tau[:, i], "tau"))}
        xc[j], lag0[j] = {}, {}
        for x, name in ((log.dq[:, i], "dq"), (np.sign(log.dq[:, i]), "sign(dq)"),
                        (log.q[:, i], "q"), (log.tau[:, i], "tau")):
            lags, c = cross_correlation(before[:, i], x, L)
            xc[j][name] = c[::stride]
            lag0[j][name] = float(c[L])
            lags_s = lags[::stride] * dt
    return {"binned": bins, "xcorr": xc, "xcorr_lags_s": lags_s,
            "xcorr_bound": 2.576 / np.sqrt(n), "xcorr_lag0": lag0}
