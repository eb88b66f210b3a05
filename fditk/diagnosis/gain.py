"""The residual gain of a diagnosis, chosen from the log.

The momentum residual follows the model's error up to its bandwidth ``K / 2 pi`` Hz.
Above it, the residual carries what no model effect explains: the sensors' noise
(velocity noise enters ``p = M dq`` amplified by ``K``) and vibration.  Too high a gain
lets that noise in; too low a gain pushes the model error's own fast part above the band.
The share of the residual above its bandwidth, measured at each candidate gain, is
smallest where the band holds the model error and little else: the diagnosis takes the
largest gain whose share is within a small margin of that smallest one (a higher gain
resolves faster effects).
"""
from __future__ import annotations

import numpy as np

from fditk.diagnosis.signals import zero_phase_lowpass
from fditk.residuals.momentum import MomentumResidual

__all__ = ["GAIN_CANDIDATES", "choose_gain", "above_band_share"]

#: Residual gains a diagnosis compares [1/s].
GAIN_CANDIDATES = (100.0, 50.0, 20.0, 10.0, 5.0)
#: Margin (absolute, in share of the RMS) within which a higher gain is preferred.
SHARE_MARGIN = 0.02


def above_band_share(robot, logs, gain, method="trapezoid") -> float:
    """Root of summed squares over joints of the residual's RMS above ``gain / 2 pi`` Hz,
    as a share of the residual's own."""
    gen = MomentumResidual(robot, gain, method=method)
    tot = hi = 0.0
    for lg in logs:
        r = gen.run(lg.t, lg.q, lg.dq, lg.tau)
        rf = zero_phase_lowpass(lg.t, r, gen.K)
        tot += float(np.sum(r**2))
        hi += float(np.sum((r - rf) ** 2))
    return float(np.sqrt(hi / tot)) if tot > 0 else 0.0


def choose_gain(robot, logs, method="trapezoid", candidates=GAIN_CANDIDATES) -> dict:
    """The residual gain for diagnosing ``logs``.

    Returns
    -------
    dict
        ``{"gain", "chosen_from_data": True, "candidates": {K: share}, "reason"}``.
    """
    shares = {float(K): above_band_share(robot, logs, K, method) for K in candidates}
    best = min(shares.values())
    K = max(k for k, s in shares.items() if s <= best + SHARE_MARGIN)
    text = ", ".join(f"{k:g}/s: {100 * s:.0f} %" for k, s in shares.items())
    reason = (f"K = {K:g}/s chosen from the log: the share of the residual above its "
              f"bandwidth (noise, vibration) is smallest there ({text}); --gain overrides")
    return {"gain": K, "chosen_from_data": True,
            "candidates": {f"{k:g}": s for k, s in shares.items()}, "reason": reason}
