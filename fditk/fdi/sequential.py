"""Sequential change detection on a residual: the two-sided CUSUM (Basseville & Nikiforov,
*Detection of Abrupt Changes*, 1993, §2.2), its alarm level from nominal data.

On the residual in threshold units ``x_k = r_k / T(k)`` (``T`` the constant or adaptive
threshold), with a drift ``nu`` (the smallest change worth accumulating, in threshold units)

    g+_k = max(0, g+_{k-1} + (x_k - nu) dt_k),    g-_k = max(0, g-_{k-1} + (-x_k - nu) dt_k)

and an alarm when ``max(g+, g-) > h``.  ``g`` is in threshold-seconds: a step of ``A``
threshold units (``A > nu``) is declared after about ``h / (A - nu)`` s (plus the residual's
rise), so a fault *below* the threshold (``nu < A < 1``) that lasts long enough is caught —
the plain threshold never sees it.  ``h`` is set on the nominal data: ``margin`` times the
largest ``g`` they reach, so the nominal data raise no alarm (their false-alarm rate is zero
by construction; on new data it is what their own peaks predict).
"""
from __future__ import annotations

import numpy as np

from fditk._validation import check_number
from fditk.errors import DetectionError

__all__ = ["cusum", "calibrate_cusum"]


def cusum(t, x, nu) -> np.ndarray:
    """``max(g+, g-)`` ``(n, m)`` of the two-sided CUSUM on ``x`` ``(n, m)`` (see the module)."""
    x = np.asarray(x, float)
    t = np.asarray(t, float)
    n = x.shape[0]
    if n == 0:
        return np.zeros_like(x)
    dt = np.concatenate([[0.0], np.diff(t)])[:, None]
    return np.maximum(_lindley((x - nu) * dt), _lindley((-x - nu) * dt))


def _lindley(z):
    """``g_k = max(0, g_{k-1} + z_k)``, ``g_{-1} = 0``, in closed form: the partial sums
    ``S_k`` minus their running minimum (with ``S_{-1} = 0``)."""
    S = np.cumsum(z, axis=0)
    low = np.minimum(np.minimum.accumulate(S, axis=0), 0.0)
    return np.maximum(S - low, 0.0)


def calibrate_cusum(t, x, *, nu: float = 0.3, margin: float = 1.5, least: float = 0.01):
    """Alarm levels ``h`` ``(m,)`` [threshold-seconds]: ``margin`` x the nominal peak of ``g``.

    Parameters
    ----------
    t : (n,) array, s
    x : (n, m) array
        The nominal residual in threshold units.
    nu : float
        Drift, ``0 < nu < 1`` threshold units.
    margin : float
        > 0.
    least : float
        Least ``h`` [threshold-seconds] (noise-free data reach ``g = 0``).
    """
    nu = check_number("cusum_drift", nu, low=0.0, high=1.0, low_open=True, high_open=True,
                      example=0.3, what="threshold units below which nothing accumulates",
                      error=DetectionError)
    margin = check_number("cusum_margin", margin, low=0.0, low_open=True, example=1.5,
                          error=DetectionError)
    g = cusum(t, x, nu)
    return np.maximum(margin * (g.max(axis=0) if g.size else 0.0), least)

