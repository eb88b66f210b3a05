r"""Drift: each identified parameter over the fleet's logs, its trend and when it moved.

For one parameter (say ``fv`` of ``viscous_friction@joint2``) the logs give values
:math:`p_i` at times :math:`t_i` (days) with identification standard deviations
:math:`\sigma_i`.  The trend is the weighted least-squares line
:math:`p(t) = a + b (t - t_0)`, weights :math:`1/\sigma_i^2`; the standard error of the
slope is scaled by :math:`\sqrt{\chi^2/(n-2)}` when the values scatter more than their
:math:`\sigma_i` say (a model error no single log shows).  The change over the fleet's span
is :math:`\Delta = b (t_{last} - t_{first})`.

A **drift alarm** is raised when the trend is significant at the family-wise false-alarm
rate ``alpha`` (:data:`DRIFT_ALPHA`, 5 % per fleet) *and* material:

* the slope's t statistic :math:`t = b / \mathrm{se}(b)` has, with the slope and intercept
  estimated from :math:`n` logs, :math:`n - 2` degrees of freedom: its two-sided p-value
  is :math:`2\,P(T_{n-2} > |t|)` (conservative when the scatter is below the
  :math:`\sigma_i`, since the scale is never below 1);
* every parameter of the fleet with a trend is a test: the p-values are adjusted by Holm's
  step-down (1979), which holds the family-wise rate at ``alpha`` whatever their
  dependence, and an alarm needs the adjusted p-value :math:`\le \alpha`;
* the change exceeds ``k`` times the typical identification uncertainty (the median
  :math:`\sigma_i`, ``k = 3``): a trend smaller than what one log can tell apart is no
  alarm however regular.

So a fleet whose parameters are constant raises an alarm in at most ``alpha`` of its runs.
Each series carries its t statistic, degrees of freedom, raw and adjusted p-values and the
effect size (the change, in the parameter's unit, relative to its first value and in
identification sigmas).  At least three logs are needed for a trend.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DriftSeries", "drift_series", "holm", "DRIFT_K", "DRIFT_ALPHA", "MIN_LOGS"]

#: No alarm for a change below this many typical identification uncertainties.
DRIFT_K = 3.0
#: Family-wise false-alarm rate of a fleet's drift alarms (Holm over its parameters).
DRIFT_ALPHA = 0.05
#: Logs needed for a trend.
MIN_LOGS = 3
DAY = 86400.0


@dataclass
class DriftSeries:
    """One parameter of one effect over the fleet.

    Attributes
    ----------
    effect : str
    joints : list of str
    parameter : str
    time_unix : (n,) array, s
    value, sigma : (n,) arrays
        Estimates and their identification standard deviations (the parameter's unit).
    logs : list of str
    slope_per_day, slope_se : float or None
        Trend (unit/day) and its standard error.
    first, last : float or None
        The trend's value at the first and the last log.
    t_stat, dof, p_value : float or None
        The slope's t statistic, its degrees of freedom ``n - 2`` and two-sided p-value.
    p_adjusted : float or None
        ``p_value`` adjusted by Holm over the fleet's parameters (:func:`drift_series`).
    alpha : float
        The family-wise false-alarm rate the alarm was decided at.
    k : float
        The materiality floor, in typical identification sigmas.
    material : bool
        Whether the change exceeds it.
    alarm : bool
    """

    effect: str
    joints: list
    parameter: str
    time_unix: np.ndarray
    value: np.ndarray
    sigma: np.ndarray
    logs: list
    slope_per_day: float | None = None
    slope_se: float | None = None
    intercept: float | None = None
    first: float | None = None
    last: float | None = None
    t_stat: float | None = None
    dof: int | None = None
    p_value: float | None = None
    p_adjusted: float | None = None
    alpha: float = DRIFT_ALPHA
    k: float = DRIFT_K
    material: bool = False
    alarm: bool = False
    notes: list = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.effect}@{','.join(self.joints)}" if self.joints else self.effect

    @property
    def typical_sigma(self) -> float:
        s = self.sigma[np.isfinite(self.sigma)]
        return float(np.median(s)) if s.size else float("nan")

    @property
    def change(self) -> float | None:
        """The trend's change over the fleet's span (the parameter's unit)."""
        return None if self.first is None else self.last - self.first

    def effect_size(self) -> dict:
        """The change, relative to the first value and in identification sigmas."""
        d = self.change
        if d is None:
            return {"change": None, "relative_change": None, "change_sigmas": None}
        sig = self.typical_sigma
        return {"change": d,
                "relative_change": d / abs(self.first) if self.first else None,
                "change_sigmas": d / sig if np.isfinite(sig) and sig > 0 else None}

    def fit(self, k=DRIFT_K) -> "DriftSeries":
        """The weighted trend, its t test and whether the change is material (see the
        module's doc); the alarm itself needs the fleet's other parameters (Holm):
        :func:`drift_series` sets it."""
        from scipy import stats

        self.k = float(k)
        n = len(self.value)
        if n < MIN_LOGS:
            self.notes.append(f"{n} log(s) with this effect: a trend needs {MIN_LOGS}")
            return self
        x = (self.time_unix - self.time_unix.min()) / DAY
        sig = np.where(np.isfinite(self.sigma) & (self.sigma > 0), self.sigma, np.nan)
        if np.isnan(sig).all():
            sig = np.ones(n)
        sig = np.where(np.isnan(sig), np.nanmax(sig), sig)
        w = 1.0 / sig ** 2
        X = np.column_stack([np.ones(n), x])
        A = X.T @ (w[:, None] * X)
        if x.max() - x.min() <= 0 or np.linalg.cond(A) > 1e12:
            self.notes.append("every log at one time: no trend")
            return self
        cov = np.linalg.inv(A)
        a, b = cov @ (X.T @ (w * self.value))
        chi2 = float(np.sum(w * (self.value - a - b * x) ** 2))
        scale = max(1.0, chi2 / (n - 2)) if n > 2 else 1.0
        se = math.sqrt(cov[1, 1] * scale)
        span = float(x.max() - x.min())
        self.slope_per_day, self.slope_se, self.intercept = float(b), se, float(a)
        self.first, self.last = float(a), float(a + b * span)
        self.dof = n - 2
        self.t_stat = float(b / se) if se > 0 else math.copysign(math.inf, b)
        self.p_value = float(2 * stats.t.sf(abs(self.t_stat), self.dof)) if se > 0 else 0.0
        self.material = bool(abs(b * span) > k * self.typical_sigma)
        return self

    def decide(self, p_adjusted, alpha=DRIFT_ALPHA) -> "DriftSeries":
        """The alarm at the family-wise rate ``alpha`` from the Holm-adjusted p-value."""
        self.p_adjusted, self.alpha = float(p_adjusted), float(alpha)
        self.alarm = bool(self.material and self.p_adjusted <= alpha)
        return self

    def to_alarm(self) -> dict:
        """The ``drift_alarms`` entry of the fleet JSON."""
        return {"effect": self.effect, "joints": list(self.joints), "parameter": self.parameter,
                "first": self.first, "last": self.last, "slope_per_day": self.slope_per_day,
                "sigma": self.typical_sigma, "logs": list(self.logs),
                "t": self.t_stat, "dof": self.dof, "p_value": self.p_value,
                "p_value_holm": self.p_adjusted, "alpha": self.alpha, **self.effect_size()}

    def to_dict(self) -> dict:
        return {**self.to_alarm(), "slope_se_per_day": self.slope_se, "alarm": self.alarm,
                "times": [float(v) for v in self.time_unix],
                "values": [float(v) for v in self.value],
                "sigmas": [float(v) for v in self.sigma], "notes": list(self.notes)}


def holm(p) -> np.ndarray:
    """Holm's step-down adjusted p-values: ``max_{j <= i} min(1, (m - j + 1) p_(j))`` over
    the p-values sorted ascending; rejecting those ``<= alpha`` holds the family-wise error
    rate at ``alpha``."""
    p = np.asarray(p, float)
    m = p.size
    order = np.argsort(p)
    adj = np.empty(m)
    adj[order] = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    return adj


def drift_series(rows, k=DRIFT_K, alpha=DRIFT_ALPHA) -> list:
    """Every (effect, joints, parameter) found in the rows, over time, fitted and decided.

    Parameters
    ----------
    rows : list of dict
        Fleet rows (``time_unix``, ``effects`` as in ``fditk diagnose``); rows with an
        error are left out, and parameters without an identification uncertainty
        (``std``: fixed, not fitted).
    k : float
        No alarm for a change below ``k`` typical identification sigmas.
    alpha : float
        Family-wise false-alarm rate over every parameter with a trend (Holm).
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha={alpha}: a false-alarm rate in (0, 1), e.g. 0.05")
    groups: dict = {}
    for row in rows:
        if row.get("error") or row.get("time_unix") is None:
            continue
        for e in row.get("effects") or []:
            std = e.get("std") or {}
            for p, v in (e.get("parameters") or {}).items():
                if not isinstance(v, (int, float)) or isinstance(v, bool) or v is None:
                    continue
                s = std.get(p)
                if s is None:            # a fixed (not identified) parameter: no trend
                    continue
                key = (e["effect"], tuple(e.get("joints") or ()), p)
                groups.setdefault(key, []).append(
                    (row["time_unix"], float(v), float(s), row["path"]))
    out = []
    for (eff, joints, p), pts in sorted(groups.items()):
        pts.sort()
        arr = np.array([x[:3] for x in pts], float)
        out.append(DriftSeries(eff, list(joints), p, arr[:, 0], arr[:, 1], arr[:, 2],
                               [x[3] for x in pts], alpha=alpha).fit(k))
    tested = [s for s in out if s.p_value is not None]
    for s, p_adj in zip(tested, holm([s.p_value for s in tested])):
        s.decide(p_adj, alpha)
    return out
