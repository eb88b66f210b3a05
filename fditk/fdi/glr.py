"""Generalized likelihood ratio (GLR) detection of a pulse of known shape, unknown amplitude
and unknown onset, on a residual whose nominal error is coloured (Basseville & Nikiforov,
*Detection of Abrupt Changes*, 1993, §2.4 and §7.2).

Why: the model's error on a momentum residual is strongly correlated in time (it follows
the motion), so a threshold or CUSUM that treats it as white wastes detectability.  The
nominal residual ``r_k`` of each joint is modelled as an AR(p) process fitted on nominal
runs, ``r_k = sum_l a_l r_{k-l} + sigma e_k`` (least squares on contiguous nominal
stretches); the whitened residual ``e_k = (r_k - sum_l a_l r_{k-l}) / sigma`` is then white
with unit variance under the model.  A fault adds ``A s(k - theta)`` to ``r``, with ``s``
the pulse's signature *through the observer* (a sin^2 bell of the given duration passed
through ``K/(s+K)`` and, for the second-order observer, ``K2/(s+K2)``), which whitens to
``A w(k - theta)`` (``w`` = the AR filter applied to ``s`` from rest, over ``sigma``).  For
a window of the last ``L`` samples (onset ``theta = k - L + 1``) the log-likelihood ratio
maximised over ``A`` is

    g_L(k) = (sum_{i<L} w_i e_{theta+i})^2 / sum_{i<L} w_i^2,     A_hat = sum w e / sum w^2

(twice the GLR; chi-square with one degree of freedom under the model), and the statistic
is ``g(k) = max_L g_L(k)`` over a few window lengths (the delay/power trade: a short window
decides early on the pulse's onset, a long one sees more of it).  The threshold ``h`` is
set on the nominal runs' own ``g`` (``margin`` x its peak: the design quantity is the
false-alarm rate on nominal data, not the chi-square table, because the real model error
is neither Gaussian nor stationary).  The sign of ``A_hat`` is the pulse's sign; a torque
pulse on joint ``i`` shows on ``e_i`` through the observer, so each joint's GLR isolates
its own joint (the joint whose ``g/h`` is largest is named).

Measured on the real DFKI pendubot (``benchmarks/bench_detect_real.py``): this detector,
alone or after :mod:`~fditk.fdi.compensation`, does *not* separate the pulses from the
model's error there (the nominal runs' ``g`` peaks are 2-25 times what the pulses
reach); the row is in the benchmark as a measured negative result.
"""
from __future__ import annotations

import numpy as np

from fditk.fdi.thresholds import DetectionError, check_number

__all__ = ["fit_ar", "whiten", "pulse_signature", "glr_statistic", "PulseGLR"]


def ar_usable(keep, order: int) -> np.ndarray:
    """``(n,)`` bool: the samples whose AR(``order``) prediction uses kept samples only
    (the sample and its ``order`` predecessors all in ``keep``)."""
    keep = np.asarray(keep, bool)
    ok = keep.copy()
    ok[:order] = False
    for lag in range(1, order + 1):
        ok[lag:] &= keep[:-lag]
    return ok


def fit_ar(parts, order: int):
    """AR coefficients ``a`` ``(order,)`` and innovation std ``sigma`` of a scalar signal.

    Parameters
    ----------
    parts : sequence of (x, keep)
        Per nominal log: the residual ``(n,)`` [N m] on a uniform time grid and the samples
        to use ``(n,)`` bool (a regression row is used only when its ``order + 1`` samples
        are all kept: left-out windows never bridge).
    order : int
        >= 1.

    Returns
    -------
    a : (order,) array
    sigma : float, N m
    """
    if int(order) != order or order < 1:
        raise DetectionError(f"glr order must be an integer >= 1 (e.g. 4), got {order!r}")
    p = int(order)
    X, y = [], []
    for x, keep in parts:
        x = np.asarray(x, float)
        keep = np.asarray(keep, bool)
        n = x.shape[0]
        if n <= p:
            continue
        rows = np.flatnonzero(ar_usable(keep, p))
        X.append(np.column_stack([x[rows - lag] for lag in range(1, p + 1)]))
        y.append(x[rows])
    if not X or sum(len(v) for v in y) < 10 * p:
        raise DetectionError(f"too little nominal data for an AR({p}) model of the residual: "
                             "give longer fault-free logs or a lower order")
    X, y = np.vstack(X), np.concatenate(y)
    a = np.linalg.lstsq(X, y, rcond=None)[0]
    sigma = float(np.std(y - X @ a))
    return a, max(sigma, 1e-12)


def resample(t, x, dt: float):
    """``(tg, xg)``: ``x`` ``(n, m)`` sampled at the stamps ``t`` ``(n,)`` linearly
    interpolated to the uniform grid ``tg = t[0], t[0] + dt, ...`` (before ``t[-1]``), for
    logs with jittered stamps."""
    t = np.asarray(t, float)
    tg = np.arange(t[0], t[-1], dt)
    x = np.asarray(x, float)
    return tg, np.column_stack([np.interp(tg, t, x[:, j]) for j in range(x.shape[1])])


def whiten(x, a, sigma: float = 1.0, *, from_rest: bool = False) -> np.ndarray:
    """``e_k = (x_k - sum_l a_l x_{k-l}) / sigma`` of ``x`` ``(n,)``; the first ``len(a)``
    samples are 0 unless ``from_rest`` (then ``x`` is taken as 0 before its start)."""
    x = np.asarray(x, float)
    e = x.copy()
    for lag in range(1, len(a) + 1):
        e[lag:] -= a[lag - 1] * x[:-lag]
    if not from_rest:
        e[:len(a)] = 0.0
    return e / sigma


def pulse_signature(dt: float, duration: float, gain: float, filter_gain=None,
                    tail: float = 1.0) -> np.ndarray:
    """A unit sin^2 bell of ``duration`` s sampled every ``dt`` s, through ``K/(s+K)`` (and
    ``K2/(s+K2)``): what a unit torque pulse leaves on the residual, ``(n,)``."""
    from fditk.residuals.filtered import lowpass

    ts = np.arange(0.0, duration + tail, dt)
    bell = np.where(ts < duration, np.sin(np.pi * ts / duration) ** 2, 0.0)[:, None]
    s = lowpass(ts, bell, gain)
    if filter_gain is not None:
        s = lowpass(ts, s, filter_gain)
    return s[:, 0]


def glr_statistic(e, w, lengths, var=None):
    """``(g, A)`` ``(n,)``: ``max_L g_L(k)`` (module docstring) on the whitened residual ``e``
    with the whitened signature ``w``, and the amplitude estimate of the maximising window
    (in units of the signature's peak, N m when ``w`` comes from a unit pulse).

    With ``var`` ``(n,)`` (the innovation's variance per sample, relative), the GLR of
    heteroscedastic white noise: ``g_L = (sum w_i e_i / v_i)^2 / sum w_i^2 / v_i``."""
    e = np.asarray(e, float)
    n = e.shape[0]
    if var is not None:
        iv = 1.0 / np.maximum(np.asarray(var, float), 1e-12)
    g = np.zeros(n)
    amp = np.zeros(n)
    for L in lengths:
        L = int(min(L, len(w)))
        s = w[:L]
        E = float(s @ s)
        if E <= 0 or L > n:
            continue
        if var is None:
            c = np.correlate(e, s, mode="valid")     # c[i] = sum_j s_j e_{i+j}
        else:
            c = np.correlate(e * iv, s, mode="valid")
            E = np.maximum(np.correlate(iv, s * s, mode="valid"), 1e-300)
        gl = np.zeros(n)
        al = np.zeros(n)
        gl[L - 1:] = c ** 2 / E
        al[L - 1:] = c / E
        better = gl > g
        g[better] = gl[better]
        amp[better] = al[better]
    return g, amp


class PulseGLR:
    """Whitened GLR pulse detector per joint (module docstring), fitted on nominal runs.

    Parameters
    ----------
    duration : float, s
        Typical pulse length (the bell's support), > 0.
    gain, filter_gain : float, 1/s
        The observer's ``K`` (and ``K2``) the residual was made with.
    order : int
        AR order of the nominal error.
    lengths : sequence of float, s
        GLR window lengths.
    dt : float, s
        Uniform grid the residual is resampled to (logs with jittered stamps).
    margin : float
        ``h = margin x`` the nominal peak of ``g``.
    variance_neighbors : int, optional
        When given (and features are passed to :meth:`fit` / :meth:`statistic`), the
        innovation's variance is a table over the state (the mean squared innovation,
        smoothed over 50 ms, of this many nearest nominal samples:
        :class:`~fditk.fdi.compensation.StateErrorTable`) and the heteroscedastic GLR is
        used: fast motion phases, where the model is worse, weigh less.
    """

    def __init__(self, duration=0.3, gain=5.0, filter_gain=None, *, order=4,
                 lengths=(0.05, 0.1, 0.2), dt=0.002, margin=1.0, variance_neighbors=None):
        self.duration = duration
        self.gain = gain
        self.filter_gain = filter_gain
        self.order = order
        self.lengths = lengths
        self.dt = dt
        self.margin = margin
        self.variance_neighbors = variance_neighbors

    def _feat(self, t, tg, F):
        F = np.asarray(F, float)
        return np.column_stack([np.interp(tg, np.asarray(t, float), F[:, i])
                                for i in range(F.shape[1])])

    def _var(self, j, e, Fg):
        if self.var_[j] is None or Fg is None:
            return None
        return np.maximum(self.var_[j].predict(Fg)[:, 0], 1e-3)

    def _grid(self, t, r):
        return resample(t, r, self.dt)

    def fit(self, parts) -> "PulseGLR":
        """``parts``: per nominal log ``(t, r, keep)`` (``(n,)``, ``(n, nv)``, ``(n,)`` bool),
        or ``(t, r, keep, features)`` with the state features ``(n, f)`` of the variance
        table."""
        from fditk.fdi.compensation import StateErrorTable

        for name, v in (("duration", self.duration), ("dt", self.dt), ("margin", self.margin)):
            check_number(f"glr {name}", v, low=0.0, low_open=True, example=0.3)
        grids = []
        for part in parts:
            t, r, keep = part[:3]
            tg, rg = self._grid(t, r)
            kg = np.interp(tg, np.asarray(t, float), np.asarray(keep, float)) > 0.999
            Fg = (self._feat(t, tg, part[3]) if len(part) > 3 and self.variance_neighbors
                  else None)
            grids.append((tg, rg, kg, Fg))
        nv = grids[0][1].shape[1]
        self.lengths_ = [max(2, int(round(L / self.dt))) for L in self.lengths]
        self.a_, self.sigma_, self.w_, self.h_ = [], np.zeros(nv), [], np.zeros(nv)
        self.var_ = [None] * nv
        s = pulse_signature(self.dt, self.duration, self.gain, self.filter_gain)
        box = np.ones(max(1, int(round(0.05 / self.dt))))
        for j in range(nv):
            a, sig = fit_ar([(rg[:, j], kg) for _, rg, kg, _ in grids], self.order)
            w = whiten(s, a, sig, from_rest=True)
            self.a_.append(a)
            self.sigma_[j] = sig
            vparts = None
            if all(G[3] is not None for G in grids):
                vparts = []
                for _, rg, kg, Fg in grids:
                    e2 = np.convolve(whiten(rg[:, j], a, sig) ** 2, box / box.size, "same")
                    vparts.append((Fg, e2[:, None], kg))
                self.var_[j] = StateErrorTable(self.variance_neighbors).fit(vparts)
            peak = 0.0
            for u, (_, rg, kg, Fg) in enumerate(grids):
                e = whiten(rg[:, j], a, sig)
                v = None
                if vparts is not None:
                    # the threshold on each log with the variance table of the *other*
                    # logs (a table that holds the log itself would flatter it)
                    rest = [p for x, p in enumerate(vparts) if x != u] or vparts
                    tab = StateErrorTable(self.variance_neighbors).fit(rest)
                    v = np.maximum(tab.predict(Fg)[:, 0], 1e-3)
                g, _ = glr_statistic(e, w, self.lengths_, v)
                if kg.any():
                    peak = max(peak, float(g[kg].max()))
            self.w_.append(w)
            self.h_[j] = self.margin * peak
        return self

    def statistic(self, t, r, features=None):
        """``(tg, g / h, A)`` on the uniform grid: the GLR in units of its threshold and the
        amplitude estimates [N m], each ``(n, nv)``."""
        tg, rg = self._grid(t, r)
        Fg = None if features is None else self._feat(t, tg, features)
        G = np.zeros_like(rg)
        A = np.zeros_like(rg)
        for j in range(rg.shape[1]):
            e = whiten(rg[:, j], self.a_[j], self.sigma_[j])
            g, amp = glr_statistic(e, self.w_[j], self.lengths_, self._var(j, e, Fg))
            G[:, j] = g / max(self.h_[j], 1e-300)
            A[:, j] = amp
        return tg, G, A

    def detect(self, t, r, joint_names, *, ignore_until=None, features=None):
        """Events (dicts with ``start``, ``end``, ``detected``, ``kind="actuator"``,
        ``joints``, ``link``, ``amplitude`` [N m]) where ``g > h``; overlapping crossings
        of several joints are one event named after the joint with the largest ``g/h``."""
        tg, G, A = self.statistic(t, r, features)
        if ignore_until is not None:
            G[tg < ignore_until] = 0.0
        on = (G > 1.0).any(axis=1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        events = []
        for a, b in zip(edges[::2], edges[1::2]):
            k = a + int(np.argmax(G[a:b].max(axis=1)))
            j = int(np.argmax(G[k]))
            events.append({"start": float(tg[a]), "end": float(tg[b - 1]),
                           "detected": float(tg[a]), "kind": "actuator",
                           "joints": [joint_names[j]], "link": None,
                           "amplitude": float(A[k, j])})
        return events
