"""Input dynamics of actuators: a dead time and a first-order lag per input.

Pneumatic (and many hydraulic or thermal) actuators answer a command late and slowly:
the pressure that moves the plant is ``p(t) ~ lag(u(t - d))``.  A learned model
``dy/dt = f(y) + g(y) u`` with ``u`` the *current* command cannot represent that;
with the filtered command ``u~ = lag_tau(u(t - d))`` it can.  This module estimates
``d`` and ``tau`` per input from training logs and applies them, offline and online
with the same numbers.

Filter (exact for a command held between samples)::

    u_d(t_k)  = u at the last sample with time <= t_k - d   (u_0 before the log)
    u~_{k+1}  = psi_k u~_k + (1 - psi_k) u_d(t_k),   psi_k = exp(-dt_k / tau),  u~_0 = u_d(t_0)

Estimation (:func:`estimate_input_dynamics`): the held-out misfit of a coarse RBF
model of the bank's own class, low-passed, over a grid of ``(d, tau)`` common to all
inputs, refined, then per input.  A dead time that is a whole number of samples is
applied as exactly that many samples (a 1e-9 s tolerance absorbs rounding).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["InputDynamics", "OnlineInputFilter", "estimate_input_dynamics"]


@dataclass
class InputDynamics:
    """Dead time ``delay`` [s] and lag time constant ``lag`` [s] per input, ``(m,)``."""

    delay: np.ndarray
    lag: np.ndarray
    score: dict = field(default_factory=dict)

    @classmethod
    def none(cls, m) -> "InputDynamics":
        return cls(np.zeros(m), np.zeros(m))

    @property
    def is_identity(self) -> bool:
        return not (np.any(self.delay > 0) or np.any(self.lag > 0))

    def apply(self, t, u) -> np.ndarray:
        """The filtered inputs ``u~`` of a log, ``(n, m)``."""
        t = np.asarray(t, float)
        u = np.asarray(u, float)
        out = np.empty_like(u)
        for j in range(u.shape[1]):
            out[:, j] = _filter(t, u[:, j], float(self.delay[j]), float(self.lag[j]))
        return out

    def to_dict(self) -> dict:
        return {"delay": [float(x) for x in self.delay], "lag": [float(x) for x in self.lag]}


def _delayed(t, x, d):
    if d <= 0:
        return x
    idx = np.searchsorted(t, t - d + 1e-9, side="right") - 1
    return x[np.clip(idx, 0, None)]


def _filter(t, x, d, tau):
    xd = _delayed(t, x, d)
    if tau <= 0:
        return xd.copy()
    dt = np.diff(t)
    psi = np.exp(-dt / tau)
    if np.ptp(dt) <= 1e-9 * dt.mean():
        from scipy.signal import lfilter
        y = np.empty_like(xd)
        y[0] = xd[0]
        y[1:] = lfilter([1 - psi[0]], [1.0, -psi[0]], xd[:-1], zi=[psi[0] * xd[0]])[0]
        return y
    y = np.empty_like(xd)
    y[0] = xd[0]
    for k in range(len(xd) - 1):
        y[k + 1] = psi[k] * y[k] + (1 - psi[k]) * xd[k]
    return y


class OnlineInputFilter:
    """:class:`InputDynamics` applied one sample at a time (same numbers as ``apply``)."""

    def __init__(self, dyn: InputDynamics):
        self.dyn = dyn
        self.reset()

    def reset(self):
        self._t = []
        self._u = []
        self._y = None
        self._last_t = None
        self._last_ud = None

    def step(self, t, u):
        """Feed the command at ``t``; returns ``u~(t)``."""
        t = float(t)
        u = np.asarray(u, float)
        self._t.append(t)
        self._u.append(u.copy())
        m = len(u)
        ud = np.empty(m)
        for j in range(m):
            d = float(self.dyn.delay[j])
            # last stored sample with time <= t - d (the first one before the log)
            k = len(self._t) - 1
            while k > 0 and self._t[k] > t - d + 1e-9:
                k -= 1
            ud[j] = self._u[k][j]
        # drop samples no input needs any more
        dmax = float(np.max(self.dyn.delay)) if m else 0.0
        while len(self._t) > 2 and self._t[1] <= t - dmax + 1e-9:
            self._t.pop(0)
            self._u.pop(0)
        if self._y is None:
            self._y = ud.copy()
        else:
            dt = t - self._last_t
            for j in range(m):
                tau = float(self.dyn.lag[j])
                if tau > 0:
                    psi = np.exp(-dt / tau)
                    self._y[j] = psi * self._y[j] + (1 - psi) * self._last_ud[j]
                else:
                    self._y[j] = ud[j]
        self._last_t = t
        self._last_ud = ud
        return self._y.copy()


def estimate_input_dynamics(logs_by_mode, z_of, v_of, *, max_delay=1.5, max_lag=1.0,
                            n_centers=3, max_logs=4, bandwidth=2.0, inputs=None,
                            progress=None) -> InputDynamics:
    """Estimate a dead time and a lag per input from training logs.

    Criterion: the held-out least-squares misfit (fitted on every other log, scored on
    the rest) of the bank's own model class, a coarse RBF
    model ``dz/dt = W' ([1; v~] kron S(z))`` (``n_centers`` per output), with the
    candidate input filter, both sides low-passed at ``bandwidth`` Hz (zero phase) so
    the finite-difference noise does not drown the fit.  A common ``(d, tau)`` is
    searched on a grid (0.1 s in ``d``, 0.2 s in ``tau``), refined (0.02 s / 0.05 s),
    then each input on its own (kept only where the misfit falls by more than 1 %).
    The estimate is kept only if it halves the held-out misfit against no input
    dynamics (a true dead time of a few samples or more does far better; a few slow
    sines can fit a spurious delay by some tens of per cent).  Logs: the nominal mode's first ``max_logs`` if there is one (the
    input dynamics belong to the actuation line), else a few of every mode.

    Identifying a dead time needs commands with content over a range of frequencies
    (several sines, steps or noise): a few slow sines leave phase ambiguities.

    ``inputs`` are the outputs the lattice reads (default all).

    Returns
    -------
    InputDynamics; ``score`` holds the misfit without input dynamics (``rss_none``)
    and with the estimate (``rss``).
    """
    from scipy.signal import butter, filtfilt

    from fditk.bank.rbf import RBFLattice
    from fditk.bank.selection import heldout_misfit

    if "nominal" in logs_by_mode:
        logs = list(logs_by_mode["nominal"])[:max_logs]
        group = [0] * len(logs)
    else:
        # logs of different modes obey different models: each mode's logs are fitted and
        # scored among themselves (pooling one log of each mode finds a spurious delay)
        per = max(2, max_logs // max(1, len(logs_by_mode)))
        logs, group = [], []
        for g, v in enumerate(logs_by_mode.values()):
            logs += list(v)[:per]
            group += [g] * len(list(v)[:per])
    if len(logs) < 2:
        return InputDynamics(np.zeros(logs[0].u.shape[1]), np.zeros(logs[0].u.shape[1]),
                             {"note": "one log: no held-out check, input dynamics not "
                              "estimated"})
    m = logs[0].u.shape[1]
    sel = list(range(logs[0].y.shape[1])) if inputs is None else list(inputs)
    lat = RBFLattice(-1.2 * np.ones(len(sel)), 1.2 * np.ones(len(sel)), n_centers,
                     inputs=sel)
    dt0 = float(np.median(np.diff(logs[0].t)))
    wn = min(0.9, 2 * bandwidth * dt0)
    bb, aa = butter(2, wn)
    pad = int(round(1.0 / dt0))
    dec = max(1, int(0.1 / (bandwidth * dt0)))
    pre = []
    for lg in logs:
        Z = z_of(lg.y)
        Y = filtfilt(bb, aa, (Z[1:] - Z[:-1]) / np.diff(lg.t)[:, None], axis=0)
        S = lat.features(Z[:-1])
        pre.append((S, Y[pad:-pad:dec], filtfilt(bb, aa, S, axis=0)[pad:-pad:dec]))
    cache = {}

    def filtered(i, j, d, tau):
        key = (i, j, round(d, 6), round(tau, 6))
        if key not in cache:
            lg = logs[i]
            cache[key] = _filter(lg.t, lg.u[:, j], d, tau)
        return cache[key]

    def rss(delay, lag):
        """Misfit on the held-out half of the logs of the model fitted on the other."""
        blocks = []
        for i, (S, Y, Sf) in enumerate(pre):
            V = v_of(np.column_stack([filtered(i, j, delay[j], lag[j]) for j in range(m)]))
            # [1; v] kron S, low-passed: the S block does not depend on the candidate
            Xv = filtfilt(bb, aa, (V[:-1, :, None] * S[:, None, :]).reshape(len(S), -1),
                          axis=0)[pad:-pad:dec]
            blocks.append((np.hstack([Sf, Xv]), Y))
        return sum(heldout_misfit([b for b, g in zip(blocks, group) if g == k])
                   for k in sorted(set(group)))

    grid_d = np.arange(0.0, max_delay + 1e-9, 0.1)
    grid_t = np.arange(0.0, max_lag + 1e-9, 0.2)
    total = len(grid_d) * len(grid_t) + 25 + 9 * m
    done = [0]

    def tick():
        done[0] += 1
        if progress:
            progress(done[0], total)

    none = rss(np.zeros(m), np.zeros(m))
    best = (none, 0.0, 0.0)
    for d in grid_d:
        for tau in grid_t:
            sc = rss(np.full(m, d), np.full(m, tau))
            tick()
            if sc < best[0]:
                best = (sc, d, tau)
    _, d0, t0 = best
    for dd in np.arange(-0.04, 0.04 + 1e-9, 0.02):
        for dtau in np.arange(-0.1, 0.1 + 1e-9, 0.05):
            d, tau = max(0.0, d0 + dd), max(0.0, t0 + dtau)
            sc = rss(np.full(m, d), np.full(m, tau))
            tick()
            if sc < best[0]:
                best = (sc, d, tau)
    cur, d0, t0 = best
    delay = np.full(m, d0)
    lag = np.full(m, t0)
    for j in range(m):
        cand = (cur, delay[j], lag[j])
        for dd in (-0.02, 0.0, 0.02):
            for dtau in (-0.05, 0.0, 0.05):
                d2, t2 = delay.copy(), lag.copy()
                d2[j] = max(0.0, d0 + dd)
                t2[j] = max(0.0, t0 + dtau)
                sc = rss(d2, t2)
                tick()
                if sc < cand[0]:
                    cand = (sc, d2[j], t2[j])
        if cand[0] < 0.99 * cur:
            cur, delay[j], lag[j] = cand
    delay = np.round(delay / dt0) * dt0
    if not cur < 0.5 * none:
        return InputDynamics(np.zeros(m), np.zeros(m), {"rss_none": none, "rss": none})
    return InputDynamics(delay, lag, {"rss_none": none, "rss": cur})
