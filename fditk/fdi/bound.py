"""The best any detector can do on a model: a detectability bound from fault-free logs.

Before tuning thresholds, CUSUMs or GLRs, a user wants to know whether the fault they need to
catch is within reach of *any* detector built on their model and sensors.  This module
answers that with the classical bound of signal detection in coloured Gaussian noise
(Neyman-Pearson; Basseville & Nikiforov 1993, §2.4; Kay, *Fundamentals of Statistical
Signal Processing II*, §4.5):

* the model's error on the momentum residual, seen on fault-free logs, is modelled per joint
  as an AR(p) process (:func:`~fditk.fdi.glr.fit_ar`), whose whitening filter turns it into
  unit white noise (innovation ``sigma``, measured *held out*: each log whitened with the AR
  model of the others);
* a fault of known shape (a sin^2 bell of ``duration`` s on one joint's torque, amplitude
  ``A``) leaves ``A s(t)`` on the residual (``s`` = the bell through the observer's
  ``K/(s+K)``), whitened to ``A w(t)``;
* with the onset, shape and joint *known*, the optimal detector deciding within ``delay``
  seconds of the onset is the whitened matched filter; its statistic is ``N(0, 1)`` without
  a fault and ``N(A d, 1)`` with it, ``d^2 = sum_{t_k <= delay} w_k^2``.  Unknown onset,
  shape or joint can only make things worse, so ``P_detect(A) = Phi(A d - h) + Phi(-A d - h)``
  is an *upper bound* for any detector on this residual, at the false-alarm rate that the
  threshold ``h`` buys;
* ``h``: the level whose up-crossings by ``|z|`` (the matched filter's output, a smooth
  stationary Gaussian process of unit variance) happen ``false_alarms_per_minute`` times a
  minute, by Rice's formula: ``rate = sqrt(lambda_2) / pi * exp(-h^2 / 2)`` with
  ``lambda_2 = 2 (1 - rho_1) / dt^2`` from the filter's lag-one autocorrelation ``rho_1``
  (Cramer & Leadbetter 1967).  The per-sample union bound (``h`` with per-sample
  probability ``rate dt``) is an upper limit: a matched filter over a pulse is smooth, its
  neighbouring samples are nearly the same test;
* the **minimum detectable amplitude** of the bound, ``A_50 = h / d`` (half of such
  pulses caught) and ``A_90 = (h + 1.28) / d``, per joint, within ``delay`` of the onset and
  for the whole pulse.

(with ``onset_level`` > 0 the decision is due ``delay`` after the pulse first reaches that
level, so ``d`` grows faster than ``A``: the amplitudes are then found by bisection).

The bound holds for a stationary Gaussian error.  A real model's error comes in bursts
(heavy tails, an error that moves with the motion): there a detector with a fixed threshold
needs larger faults than ``A_50``, while one that knows the error's level at each moment
(adaptive thresholds come close) does better in the quiet phases.  The result gives the
innovation's kurtosis (3 for Gaussian) and the false alarms per minute that the bound's own
matched filter raises at ``h`` on the held-out nominal data, so the user can see how far the
assumption holds.  The AR ``order`` should cover the error's memory: 16 at 500 Hz is a
little short for pure encoder quantisation noise (64 whitens it better).  The bound is
independent of the observer gain in principle (whitening inverts the observer's filter);
in practice the AR model captures the error better at some gains than others, so several
gains are tried and the best per joint is kept (it is a bound: the most favourable case).

A model whose bound says ``A_50`` is above the faults that must be caught cannot be fixed by
thresholds: it needs a better model (identification: ``fditk diagnose``), better sensors
(less velocity noise) or a longer allowed delay.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

from fditk._validation import after_startup
from fditk.fdi.glr import ar_usable, fit_ar, glr_statistic, pulse_signature, resample, whiten
from fditk.fdi.thresholds import STARTUP_TIME_CONSTANTS, DetectionError, check_number

__all__ = ["DetectabilityBound", "detectability_bound", "bound_from_residuals", "rice_threshold"]

#: ``z`` with ``Phi(z) = 0.9``: ``A_90 = (h + Z90) / d``.
Z90 = NormalDist().inv_cdf(0.9)


def _phi(x):
    return NormalDist().cdf(float(x))


@dataclass
class DetectabilityBound:
    """What the best detector on a residual can catch (see the module).

    Attributes
    ----------
    joints : list of str
    duration : float, s
        The pulse's length (support of the sin^2 bell).
    delay : float, s
        Decision time allowed after the pulse's start.
    false_alarms_per_minute : float
        The rate ``threshold`` is set for.
    threshold : dict joint -> float
        ``h`` of the matched filter deciding within ``delay`` (in units of its nominal
        standard deviation); ``threshold_whole``: over the whole pulse.
    gain : dict joint -> float, 1/s
        The observer gain whose residual gave the best bound on that joint.
    order : int
        AR order of the nominal error.
    sigma : dict joint -> float, N m
        Innovation standard deviation of the whitened nominal error (held out when there
        are two or more logs).
    d_unit : dict joint -> float, 1/(N m)
        ``d`` of a 1 N m pulse within ``delay``; ``d_unit_whole`` over the whole pulse.
    min_amplitude_50, min_amplitude_90 : dict joint -> float, N m
        ``A_50``, ``A_90`` within ``delay``; ``*_whole``: the same over the whole pulse.
    kurtosis : dict joint -> float
        Of the held-out innovation (3 for Gaussian).
    empirical_false_alarms_per_minute : dict joint -> float
        Up-crossings of ``h`` per minute by the bound's matched filter (window ``delay``)
        on the held-out nominal data.
    held_out : bool
        ``sigma``, ``kurtosis`` and the empirical rate come from logs the AR model was not
        fitted on (two or more logs).
    nominal_minutes : float
    onset_level : float, N m
        The pulse's start, from which ``delay`` counts: where it first reaches this level
        (0: the bell's support start).  The matched filter still uses the samples before.
    dt : float, s
    candidates : list of dict
        Per gain tried, per joint ``A_50``.
    """

    joints: list
    duration: float
    delay: float
    false_alarms_per_minute: float
    threshold: dict
    threshold_whole: dict
    gain: dict
    order: int
    sigma: dict
    d_unit: dict
    d_unit_whole: dict
    min_amplitude_50: dict
    min_amplitude_90: dict
    min_amplitude_50_whole: dict
    min_amplitude_90_whole: dict
    kurtosis: dict
    empirical_false_alarms_per_minute: dict
    held_out: bool
    nominal_minutes: float
    onset_level: float = 0.0
    dt: float = 0.002
    candidates: list = field(default_factory=list, repr=False)
    signature: dict = field(default_factory=dict, repr=False)

    def d_of(self, joint: str, amplitude: float, *, whole: bool = False) -> float:
        """``d`` of a pulse of ``amplitude`` N m on ``joint``: the matched filter's mean over
        its standard deviation when the decision is due (``delay`` after the onset, or at
        the end of the observer's response with ``whole``)."""
        if joint not in self.signature:
            raise DetectionError(f"joint {joint!r} is not in the bound; joints: {self.joints}")
        return _d_of(self.signature[joint], abs(float(amplitude)), self.dt, self.duration,
                     None if whole else self.delay, self.onset_level)

    def detection_probability(self, joint: str, amplitude: float, *, whole: bool = False) -> float:
        """Upper bound on the probability that a pulse of ``amplitude`` N m on ``joint`` is
        declared within ``delay`` of its onset (``whole``: by the end of its response)."""
        d = self.d_of(joint, amplitude, whole=whole)
        h = (self.threshold_whole if whole else self.threshold)[joint]
        return _phi(d - h) + _phi(-d - h)

    def to_dict(self) -> dict:
        """JSON-ready: an amplitude no pulse reaches (never detectable) is None."""
        from fditk.io.files import jsonable

        return jsonable({"joints": list(self.joints), "pulse_duration": self.duration,
                "delay": self.delay, "false_alarms_per_minute": self.false_alarms_per_minute,
                "threshold_z": dict(self.threshold),
                "threshold_z_whole_pulse": dict(self.threshold_whole), "gain": dict(self.gain), "ar_order": self.order,
                "innovation_sigma": dict(self.sigma), "d_per_newton_metre": dict(self.d_unit),
                "d_per_newton_metre_whole_pulse": dict(self.d_unit_whole),
                "min_amplitude_50": dict(self.min_amplitude_50),
                "min_amplitude_90": dict(self.min_amplitude_90),
                "min_amplitude_50_whole_pulse": dict(self.min_amplitude_50_whole),
                "min_amplitude_90_whole_pulse": dict(self.min_amplitude_90_whole),
                "innovation_kurtosis": dict(self.kurtosis),
                "empirical_false_alarms_per_minute": dict(self.empirical_false_alarms_per_minute),
                "held_out": self.held_out, "nominal_minutes": self.nominal_minutes,
                "onset_level": self.onset_level,
                "criterion": "whitened matched filter with known onset (Neyman-Pearson upper "
                             "bound for any detector on this residual, Gaussian AR error)",
                "candidates": self.candidates})

    def summary(self) -> str:
        how = "held out" if self.held_out else "in sample (one log: give two or more)"
        start = ("start" if self.onset_level <= 0
                 else f"passing {self.onset_level:g} N m")
        lines = [f"detectability bound (best any detector can do) for a {self.duration:g} s "
                 f"pulse, decided within {self.delay * 1e3:.0f} ms of its {start}, at "
                 f"{self.false_alarms_per_minute:g} false alarm/min; "
                 f"nominal error AR({self.order}), {how}, {self.nominal_minutes:.2f} min"]
        for j in self.joints:
            lines.append(
                f"{j:20s} A50 {self.min_amplitude_50[j]:.3g} N m, A90 "
                f"{self.min_amplitude_90[j]:.3g} N m within {self.delay * 1e3:.0f} ms; whole "
                f"pulse A50 {self.min_amplitude_50_whole[j]:.3g} N m (K = {self.gain[j]:g} 1/s, "
                f"innovation {self.sigma[j]:.3g} N m, kurtosis {self.kurtosis[j]:.1f}, h "
                f"{self.threshold[j]:.2f}, matched "
                f"filter's false alarms {self.empirical_false_alarms_per_minute[j]:.2f}/min)")
        heavy = [j for j in self.joints if self.kurtosis[j] > 6.0]
        if heavy:
            lines.append("note: the model's error comes in bursts on " + ", ".join(heavy)
                         + " (kurtosis > 6): not Gaussian nor stationary; in its quiet phases "
                         "a detector that knows the error's level does better, in its bursts "
                         "worse (see the matched filter's false alarms)")
        loud = [j for j in self.joints
                if self.empirical_false_alarms_per_minute[j] > 3.0 * self.false_alarms_per_minute]
        if loud:
            lines.append("note: at h the matched filter raises more than 3x the false alarms it "
                         "is set for on the nominal data of " + ", ".join(loud) + ": the "
                         "error is not the stationary Gaussian the bound assumes there, and a "
                         "detector with a fixed threshold needs larger faults than A50")
        return "\n".join(lines)


def _d_of(w, amplitude, dt, duration, delay, onset_level):
    """``amplitude * |w[:k]|`` with ``k`` the samples up to ``delay`` after the onset (the
    first time the bell ``A sin^2(pi t / D)`` reaches ``onset_level``); all of ``w`` when
    ``delay`` is None; 0 for a pulse that never reaches the level."""
    if amplitude <= 0 or amplitude <= onset_level:
        return 0.0
    if delay is None:
        return float(amplitude * np.sqrt(np.sum(w ** 2)))
    tc = 0.0 if onset_level <= 0 else duration / np.pi * np.arcsin(np.sqrt(onset_level / amplitude))
    k = int(np.floor((tc + delay) / dt + 1e-9)) + 1
    return float(amplitude * np.sqrt(np.sum(w[:k] ** 2)))


def _min_amplitude(w, h, dt, duration, delay, onset_level):
    """Smallest ``A`` with ``_d_of(A) >= h`` (bisection; ``d`` grows with ``A``)."""
    f = lambda A: _d_of(w, A, dt, duration, delay, onset_level) - h  # noqa: E731
    lo, hi = max(onset_level, 1e-9), max(onset_level, 1e-9) * 2 + 1e-3
    while f(hi) < 0 and hi < 1e9:
        lo, hi = hi, hi * 2
    if f(hi) < 0:
        return float("inf")
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return float(hi)


def rice_threshold(w, dt: float, rate: float) -> float:
    """``h`` at which ``|z|`` of the matched filter ``w`` on unit white noise up-crosses
    ``rate`` times a second (Rice's formula, module docstring); at most the per-sample union
    bound."""
    w = np.asarray(w, float)
    E = float(w @ w)
    union = NormalDist().inv_cdf(1.0 - min(0.5, rate * dt) / 2.0)
    if E <= 0 or len(w) < 2:
        return union
    rho1 = float(w[1:] @ w[:-1]) / E
    lam2 = max(2.0 * (1.0 - rho1), 1e-12) / dt ** 2
    arg = np.sqrt(lam2) / (np.pi * rate)
    return float(min(union, np.sqrt(2.0 * np.log(arg)) if arg > 1.0 else 0.0))


def _upcrossings(x, h):
    above = x > h
    return int(np.count_nonzero(above[1:] & ~above[:-1]) + (1 if above[:1].any() else 0))


def bound_from_residuals(parts, joints, *, gain: float, duration: float = 0.3,
                         delay: float = 0.1, order: int = 16, dt: float = 0.002,
                         false_alarms_per_minute: float = 1.0, tail: float = 1.0) -> dict:
    """Per joint ``(sigma, d_unit, d_unit_whole, kurtosis, fa_per_min, held_out)`` from
    residuals of fault-free data (the core of :func:`detectability_bound`).

    Parameters
    ----------
    parts : sequence of (t, r, keep)
        Per fault-free log: stamps ``(n,)`` [s], the residual ``(n, nv)`` [N m] made with a
        first-order observer of gain ``gain``, and the samples to use ``(n,)`` bool (the
        start-up and known fault windows left out).  Resampled to ``dt``.
    joints : list of str
    gain : float, 1/s
    duration, delay, order, dt, false_alarms_per_minute : see :func:`detectability_bound`
    tail : float, s
        How long after the pulse the whole-pulse ``d`` integrates (the observer's response).
    """
    grid = []
    for t, r, keep in parts:
        tg, rg = resample(t, r, dt)
        kg = np.interp(tg, np.asarray(t, float), np.asarray(keep, float)) > 0.999
        grid.append((rg, kg))
    minutes = sum(float(k.sum()) for _, k in grid) * dt / 60.0
    if minutes <= 0:
        raise DetectionError("no fault-free samples are left for the detectability bound "
                             "(after the start-up and the fault windows): give longer logs")
    rate = false_alarms_per_minute / 60.0
    s = pulse_signature(dt, duration, gain, None, tail=tail)
    n_delay = max(1, int(round(delay / dt)))
    out = {"minutes": minutes}
    held_out = len(grid) >= 2
    for i, j in enumerate(joints):
        a, sigma = fit_ar([(rg[:, i], kg) for rg, kg in grid], order)
        innov, stat_up, stat_min = [], 0, 0.0
        w_all = whiten(s, a, 1.0, from_rest=True)
        h = rice_threshold(w_all[:n_delay], dt, rate)
        h_whole = rice_threshold(w_all, dt, rate)
        for u, (rg, kg) in enumerate(grid):
            if held_out:
                others = [(g[:, i], k) for v, (g, k) in enumerate(grid) if v != u]
                try:
                    au, su = fit_ar(others, order)
                except DetectionError:
                    au, su = a, sigma
            else:
                au, su = a, sigma
            e = whiten(rg[:, i], au, 1.0)
            ok = ar_usable(kg, order)                 # the innovation uses only kept samples
            innov.append(e[ok])
            wu = whiten(s, au, 1.0, from_rest=True)[:n_delay]
            g, _ = glr_statistic(np.where(ok, e, 0.0) / max(su, 1e-12), wu, [len(wu)])
            z = np.sqrt(g) * ok
            stat_up += _upcrossings(z, h)
            stat_min += float(ok.sum()) * dt / 60.0
        e = np.concatenate(innov) if innov else np.zeros(1)
        sig = float(np.std(e)) if held_out and e.size > 1 else sigma
        sig = max(sig, 1e-12)
        m2 = float(np.mean((e - e.mean()) ** 2)) if e.size > 1 else 0.0
        kurt = float(np.mean((e - e.mean()) ** 4) / m2 ** 2) if m2 > 0 else 3.0
        w = w_all / sig
        out[j] = {"sigma": sig, "ar": a, "d_unit": float(np.sqrt(np.sum(w[:n_delay] ** 2))), "w": w,
                  "d_unit_whole": float(np.sqrt(np.sum(w ** 2))), "kurtosis": kurt,
                  "fa_per_min": stat_up / stat_min if stat_min > 0 else 0.0,
                  "held_out": held_out, "h": h, "h_whole": h_whole}
    return out


def detectability_bound(robot, logs, *, windows=None, duration: float = 0.3,
                        delay: float = 0.1, gains=(5.0, 10.0, 20.0, 50.0), order: int = 16,
                        dt: float | None = None, false_alarms_per_minute: float = 1.0,
                        onset_level: float = 0.0, progress: bool = False) -> DetectabilityBound:
    """The minimum pulse any detector on ``robot``'s momentum residual can catch (module).

    Parameters
    ----------
    robot : Robot
        The model the residual runs on.
    logs : sequence of fault-free logs (``t, q, dq, tau``)
        Two or more make the figures held out (each log judged with the others' AR model).
    windows : list of list of (start, end), optional
        Per log, windows [s] holding known faults, left out.
    duration : float, s
        Length of the pulse to catch (support of a sin^2 bell), > 0.
    delay : float, s
        Decision time allowed after the pulse's start, > 0.
    gains : sequence of float, 1/s
        First-order observer gains tried (the best per joint is kept).
    order : int
        AR order of the nominal error (>= 1; 16 covers a few tens of ms at 500 Hz).
    dt : float, s, optional
        Uniform grid; default: the median step of the logs.
    false_alarms_per_minute : float
        The false-alarm rate the bound's threshold is set for, > 0.
    onset_level : float, N m
        ``delay`` counts from where the pulse first reaches this level (what a scoring
        that ignores a pulse's tiny start does); 0: from the bell's support start.
    progress : bool
        A progress bar over the gains.

    Returns
    -------
    DetectabilityBound
    """
    from fditk.residuals.momentum import MomentumResidual

    duration = check_number("duration", duration, low=0.0, low_open=True, example=0.3)
    delay = check_number("delay", delay, low=0.0, low_open=True, example=0.1)
    far = check_number("false_alarms_per_minute", false_alarms_per_minute, low=0.0,
                       low_open=True, example=1.0)
    onset_level = check_number("onset_level", onset_level, low=0.0, example=0.05)
    if int(order) != order or order < 1:
        raise DetectionError(f"order must be an integer >= 1 (e.g. 16), got {order!r}")
    if not logs:
        raise DetectionError("detectability_bound needs at least one fault-free log")
    gains = [check_number("gains", g, low=0.0, low_open=True, example=20.0) for g in gains]
    if not gains:
        raise DetectionError("gains is empty: give at least one observer gain, e.g. (20.0,)")
    if windows is not None and len(windows) != len(logs):
        raise DetectionError(f"windows has {len(windows)} entries for {len(logs)} logs: give "
                             "one list of (start, end) per log")
    if dt is None:
        dt = float(np.median(np.concatenate([np.diff(np.asarray(x.t, float)) for x in logs])))
    dt = check_number("dt", dt, low=0.0, low_open=True, example=0.002)
    joints = list(robot.joint_names)
    best, cands = {}, []
    it = gains
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(gains, desc="detectability bound", unit="gain")
    for K in it:
        gen = MomentumResidual(robot, K)
        parts = []
        for u, log in enumerate(logs):
            t = np.asarray(log.t, float)
            keep = after_startup(t, STARTUP_TIME_CONSTANTS / K)
            for a, b in (windows[u] if windows else ()):
                keep &= ~((t >= a) & (t <= b))
            parts.append((t, gen.run(t, log.q, log.dq, log.tau), keep))
        res = bound_from_residuals(parts, joints, gain=K, duration=duration, delay=delay,
                                   order=int(order), dt=dt, false_alarms_per_minute=far)
        cands.append({"gain": K, "min_amplitude_50": {
            j: _min_amplitude(res[j]["w"], res[j]["h"], dt, duration, delay, onset_level)
            for j in joints}})
        for j in joints:
            if j not in best or cands[-1]["min_amplitude_50"][j] < best[j][2]:
                best[j] = (K, res[j], cands[-1]["min_amplitude_50"][j])
    minutes = res["minutes"]
    sig = {j: best[j][1]["w"] for j in joints}

    def per(f):
        return {j: float(f(best[j][1])) for j in joints}

    def amin(j, z, whole):
        b = best[j][1]
        return _min_amplitude(sig[j], (b["h_whole"] if whole else b["h"]) + z, dt, duration,
                              None if whole else delay, onset_level)

    return DetectabilityBound(
        joints, duration, delay, far, per(lambda b: b["h"]), per(lambda b: b["h_whole"]),
        {j: float(best[j][0]) for j in joints},
        int(order), per(lambda b: b["sigma"]), per(lambda b: b["d_unit"]),
        per(lambda b: b["d_unit_whole"]),
        {j: amin(j, 0.0, False) for j in joints}, {j: amin(j, Z90, False) for j in joints},
        {j: amin(j, 0.0, True) for j in joints}, {j: amin(j, Z90, True) for j in joints},
        per(lambda b: b["kurtosis"]), per(lambda b: b["fa_per_min"]),
        bool(best[joints[0]][1]["held_out"]), float(minutes), float(onset_level), float(dt),
        cands, sig)
