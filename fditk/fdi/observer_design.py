"""Residual design from the noise: measurement noise of nominal logs, the observer bandwidth
per joint that makes a given fault most detectable, and the minimum detectable fault.

**Noise** (:func:`estimate_noise`): the standard deviation of white measurement noise on a
smooth signal, from its second difference (``x[k+1] - 2 x[k] + x[k-1]`` of white noise of
variance ``s^2`` has variance ``6 s^2``; the motion's own share is ``dt^2 x''`` and small at
the sampling rates of a robot), robustly (MAD), per joint for ``q``, ``dq`` and ``tau``.

**Criterion** (:func:`design_observer`): for a torque pulse of size ``A`` [N m] lasting
``T`` [s] on joint ``j``, the residual (first order ``K/(s+K)``, or second order
``K K2/((s+K)(s+K2))``) reaches ``A * rise(T - T_set)`` by the time the pulse has lasted long
enough to be declared, ``rise`` the residual's unit step response; the threshold ``thr_j``
the nominal data need at that design (``margin`` x the peak of the spike-filtered ``|r_j|``,
noise *and* model error) must be crossed.  The **minimum detectable fault**

    A_min,j = thr_j(K, K2) / rise(T - T_set; K, K2)

is minimised over the candidate bandwidths, joint by joint (the residual's joints are
decoupled: joint ``j``'s residual depends on ``K_j`` only).  A high bandwidth rises fast
but lets the velocity noise through (``r = K (p - s)`` carries ``K M(q) dq``'s noise); a low
one filters the noise but rises too late for a short pulse: the design sits where their
ratio is best.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fditk._validation import after_startup, robust_sd
from fditk.fdi.adaptive import spike_filter
from fditk.fdi.thresholds import (
    CALIBRATION_TIME_CONSTANTS,
    STARTUP_TIME_CONSTANTS,
    DetectionError,
    check_number,
)

__all__ = ["estimate_noise", "step_rise", "design_observer", "check_pulse", "ObserverDesign",
           "minimum_detectable_fault"]


def estimate_noise(logs, joints) -> dict:
    """White-noise standard deviation of ``q`` [rad], ``dq`` [rad/s], ``tau`` [N m] per joint.

    Parameters
    ----------
    logs : sequence of logs with ``q, dq, tau`` ``(n, nv)``
    joints : list of str

    Returns
    -------
    dict
        ``{"q": {joint: sd}, "dq": {...}, "tau": {...}}`` (the median over the logs).
    """
    out = {}
    for name in ("q", "dq", "tau"):
        per = []
        for log in logs:
            x = np.asarray(getattr(log, name), float)
            if x.shape[0] < 5:
                continue
            d2 = x[2:] - 2 * x[1:-1] + x[:-2]
            per.append(robust_sd(d2) / np.sqrt(6.0))
        sd = np.median(per, axis=0) if per else np.full(len(joints), np.nan)
        out[name] = {j: float(v) for j, v in zip(joints, sd)}
    return out


def step_rise(t, K, K2=None):
    """Unit step response at time ``t`` [s] of ``K/(s+K)`` or ``K K2/((s+K)(s+K2))``."""
    t = np.maximum(np.asarray(t, float), 0.0)
    if K2 is None:
        return 1.0 - np.exp(-K * t)
    if abs(K - K2) < 1e-9 * max(K, K2):
        return 1.0 - np.exp(-K * t) * (1.0 + K * t)
    return 1.0 - (K2 * np.exp(-K * t) - K * np.exp(-K2 * t)) / (K2 - K)


def minimum_detectable_fault(threshold, duration, t_set, K, K2=None):
    """``threshold / rise(duration - t_set)`` [N m]: the smallest pulse of ``duration`` s that
    crosses ``threshold`` before it ends (``inf`` if ``duration <= t_set``)."""
    rise = step_rise(duration - t_set, K, K2)
    with np.errstate(divide="ignore"):
        return np.where(rise > 0, np.asarray(threshold, float) / np.maximum(rise, 1e-300),
                        np.inf)


@dataclass
class ObserverDesign:
    """The chosen observer per joint and what it can detect.

    Attributes
    ----------
    joints : list of str
    gain : (nv,) array, 1/s
        ``K`` per joint.
    filter_gain : (nv,) array or None, 1/s
        ``K2`` per joint (second-order observer) or None.
    min_detectable : dict joint -> float, N m
        Minimum detectable fault: a pulse of ``duration`` s this large is declared.
    thresholds : dict joint -> float, N m
        The thresholds the nominal data need at the chosen design.
    duration, t_set, margin : float
    noise : dict
        :func:`estimate_noise` of the nominal logs.
    candidates : list of dict
        Every design tried: ``{"gain", "filter_gain", "threshold", "min_detectable"}``
        (per joint dicts).
    """

    joints: list
    gain: np.ndarray
    filter_gain: np.ndarray | None
    min_detectable: dict
    thresholds: dict
    duration: float
    t_set: float
    margin: float
    noise: dict
    candidates: list = field(default_factory=list, repr=False)
    adaptive: bool = False

    def to_dict(self) -> dict:
        return {"joints": list(self.joints), "gain": [float(x) for x in self.gain],
                "filter_gain": None if self.filter_gain is None
                else [float(x) for x in self.filter_gain],
                "min_detectable_fault": dict(self.min_detectable),
                "pulse_duration": self.duration, "t_set": self.t_set, "margin": self.margin,
                "thresholds": dict(self.thresholds), "noise": self.noise,
                "criterion": "minimise threshold / step_rise(duration - t_set) per joint",
                "adaptive": self.adaptive,
                "candidates": self.candidates}

    def summary(self) -> str:
        lines = [f"observer design for a pulse of {self.duration:g} s (T_set {self.t_set:g} s, "
                 f"margin {self.margin:g}): minimise threshold / rise(T - T_set) per joint"]
        for i, j in enumerate(self.joints):
            k2 = "" if self.filter_gain is None else f", K2 = {self.filter_gain[i]:g} 1/s"
            lines.append(f"{j:20s} K = {self.gain[i]:g} 1/s{k2}: threshold "
                         f"{self.thresholds[j]:.3g} N m, minimum detectable fault "
                         f"{self.min_detectable[j]:.3g} N m; noise dq "
                         f"{self.noise['dq'][j]:.3g} rad/s, tau {self.noise['tau'][j]:.3g} N m")
        return "\n".join(lines)


def check_pulse(name, duration, t_set, goal, logs, caller) -> float:
    """The pulse length ``duration`` [s] a design is for, checked: positive, longer than
    ``t_set`` (``goal``: what the pulse must last long enough for), with fault-free
    ``logs`` to design on (``caller`` names the function in the error)."""
    duration = check_number(name, duration, low=0.0, low_open=True, example=0.3)
    if duration <= t_set:
        raise DetectionError(f"{name}={duration:g}: a pulse must last longer than "
                             f"t_set={t_set:g} s {goal}; give a longer pulse",
                             parameter=(name, "t_set"))
    if not logs:
        raise DetectionError(f"{caller} needs at least one fault-free log")
    return duration


def design_observer(robot, logs, *, duration: float = 0.3, t_set: float = 0.02,
                    margin: float = 1.2, gains=(2.0, 5.0, 10.0, 20.0, 50.0),
                    filter_gains=(None, 10.0, 20.0, 40.0), spike_window: int = 5,
                    windows=None, adaptive: bool = False) -> ObserverDesign:
    """Choose ``K`` (and ``K2``) per joint that minimise the minimum detectable fault.

    Parameters
    ----------
    robot : Robot
    logs : sequence of fault-free logs (``t, q, dq, tau``)
    duration : float, s
        Length of the fault to catch (a pulse).
    t_set : float, s
    margin : float
        On the nominal peak of the spike-filtered ``|r|``.
    gains, filter_gains : sequences, 1/s
        Candidates for ``K`` and ``K2`` (None: first order); a candidate whose start-up
        (``5/K``, the residual is blind during it) exceeds a fifth of the shortest log, or
        that leaves less than ``10/K`` s of data after it, is not considered.  One ``K2`` design is chosen
        for all joints (the second stage is optional per observer, not per joint); ``K``
        is chosen per joint.
    spike_window : int
    windows : list of list of (start, end), optional
        Per log, windows [s] holding known faults, left out.
    adaptive : bool
        The threshold of the criterion is the adaptive threshold
        (:mod:`fditk.fdi.adaptive`) at the median of the nominal states instead of the
        nominal peak: the minimum detectable fault is then that of a fault in a typical
        phase of the motion (half of the time the threshold is lower).

    Returns
    -------
    ObserverDesign
    """
    from fditk.residuals.filtered import FilteredMomentumResidual
    from fditk.residuals.momentum import MomentumResidual

    t_set = check_number("t_set", t_set, low=0.0, example=0.02)
    duration = check_pulse("duration", duration, t_set, "to be declared at all", logs,
                           "design_observer")
    margin = check_number("margin", margin, low=0.0, low_open=True, example=1.2)
    joints = list(robot.joint_names)
    cands = []
    best_all = None
    shortest = min(float(log.t[-1] - log.t[0]) for log in logs)
    total = sum(float(log.t[-1] - log.t[0]) for log in logs)
    for K2 in filter_gains:
        per_k = []
        for K in gains:
            bw = K if K2 is None else min(K, K2) / 2.0
            startup = STARTUP_TIME_CONSTANTS / bw
            # the start-up is blind: at most a fifth of the logs; and enough data after it
            if (startup > 0.2 * shortest
                    or total - len(logs) * startup < CALIBRATION_TIME_CONSTANTS / bw):
                continue
            gen = (MomentumResidual(robot, K) if K2 is None
                   else FilteredMomentumResidual(robot, K, K2))
            peak = np.zeros(len(joints))
            ys, Fs = [], []
            for u, log in enumerate(logs):
                t = np.asarray(log.t, float)
                r = spike_filter(np.abs(gen.run(t, log.q, log.dq, log.tau)), spike_window)
                keep = after_startup(t, STARTUP_TIME_CONSTANTS / bw)
                for a, b in (windows[u] if windows else ()):
                    keep &= ~((t >= a) & (t <= b))
                if keep.any():
                    peak = np.maximum(peak, r[keep].max(axis=0))
                    if adaptive:
                        from fditk.fdi.adaptive import threshold_features

                        ys.append(r[keep])
                        Fs.append(threshold_features(t, log.dq, log.tau, bw)[keep])
            if adaptive and ys:
                from fditk.fdi.adaptive import fit_envelope

                Y, F = np.vstack(ys), np.concatenate(Fs)
                peak = np.zeros(len(joints))
                for i in range(len(joints)):
                    c = fit_envelope(Y[:, i], F[:, i, :])
                    peak[i] = float(np.median(c[0] + F[:, i, :] @ c[1:]))
            thr = margin * peak
            amin = minimum_detectable_fault(thr, duration, t_set, K, K2)
            per_k.append((K, thr, amin))
            cands.append({"gain": K, "filter_gain": K2,
                          "threshold": {j: float(x) for j, x in zip(joints, thr)},
                          "min_detectable": {j: float(x) for j, x in zip(joints, amin)}})
        if not per_k:
            continue
        # per joint the best K for this K2
        sel = [min(per_k, key=lambda c: c[2][i]) for i in range(len(joints))]
        score = float(np.sum([sel[i][2][i] for i in range(len(joints))]))
        if best_all is None or score < best_all[0]:
            best_all = (score, K2, sel)
    if best_all is None:
        raise DetectionError(
            f"no candidate observer fits logs of {shortest:.3g} s: the start-up 5/K of each "
            "must be at most a fifth of the shortest log and 10/K of data must remain; give "
            "larger gains or longer fault-free logs")
    _, K2, sel = best_all
    gain = np.array([sel[i][0] for i in range(len(joints))], float)
    return ObserverDesign(
        joints, gain, None if K2 is None else np.full(len(joints), float(K2)),
        {j: float(sel[i][2][i]) for i, j in enumerate(joints)},
        {j: float(sel[i][1][i]) for i, j in enumerate(joints)}, duration, t_set, margin,
        estimate_noise(logs, joints), cands, bool(adaptive))
