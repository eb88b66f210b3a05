r"""Drift: each identified parameter over the fleet's logs, its trend and when it moved.

For one parameter (say ``fv`` of ``viscous_friction@joint2``) the logs give values
:math:`p_i` at times :math:`t_i` (days) with identification standard deviations
:math:`\sigma_i`.  The trend is the weighted least-squares line
:math:`p(t) = a + b (t - t_0)`, weights :math:`1/\sigma_i^2`; the standard error of the
slope is scaled by :math:`\sqrt{\chi^2/(n-2)}` when the values scatter more than their
:math:`\sigma_i` say (a model error no single log shows).  The change over the fleet's span
is :math:`\Delta = b (t_{last} - t_{first})`.

A **drift alarm** is raised when the parameter moved beyond its uncertainty: the change
exceeds ``k`` times the typical identification uncertainty (the median :math:`\sigma_i`)
*and* the trend is significant, :math:`|\Delta| > k\,\mathrm{se}(\Delta)` (``k = 3``).  At
least three logs are needed for a trend.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DriftSeries", "drift_series", "DRIFT_K", "MIN_LOGS"]

#: Alarm when the change exceeds this many standard uncertainties (both tests).
DRIFT_K = 3.0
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
    alarm: bool = False
    notes: list = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.effect}@{','.join(self.joints)}" if self.joints else self.effect

    @property
    def typical_sigma(self) -> float:
        s = self.sigma[np.isfinite(self.sigma)]
        return float(np.median(s)) if s.size else float("nan")

    def fit(self, k=DRIFT_K) -> "DriftSeries":
        """The weighted trend and the alarm (see the module's doc)."""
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
        change = abs(b * span)
        self.alarm = bool(change > k * self.typical_sigma and change > k * se * span)
        return self

    def to_alarm(self) -> dict:
        """The ``drift_alarms`` entry of the fleet JSON."""
        return {"effect": self.effect, "joints": list(self.joints), "parameter": self.parameter,
                "first": self.first, "last": self.last, "slope_per_day": self.slope_per_day,
                "sigma": self.typical_sigma, "logs": list(self.logs)}

    def to_dict(self) -> dict:
        return {**self.to_alarm(), "slope_se_per_day": self.slope_se, "alarm": self.alarm,
                "times": [float(v) for v in self.time_unix],
                "values": [float(v) for v in self.value],
                "sigmas": [float(v) for v in self.sigma], "notes": list(self.notes)}


def drift_series(rows, k=DRIFT_K) -> list:
    """Every (effect, joints, parameter) found in the rows, over time, fitted.

    Parameters
    ----------
    rows : list of dict
        Fleet rows (``time_unix``, ``effects`` as in ``fditk diagnose``); rows with an
        error are left out, and parameters without an identification uncertainty
        (``std``: fixed, not fitted).
    """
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
                               [x[3] for x in pts]).fit(k))
    return out
