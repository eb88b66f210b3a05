"""Thresholds from fault-free residuals, and the dynamic filtering (``T_set`` / ``T_reset``).

Rules (all overridable):

* **Thresholds** per residual from fault-free data: ``margin`` times the peak of
  ``|r|`` (``rule="peak"``, default ``margin=1.5``), or ``margin`` times a quantile
  (``rule="quantile"``, ``q=0.999``), never below a **floor** (see below).  Optional
  second level (``collision_factor``) as libfranka's contact / collision pair.
* **Floor**: ``max(floor, resolution * max|tau_j|)`` per joint, ``max|tau_j|`` the peak
  commanded torque of the joint in the fault-free data and ``resolution = 1e-3``.  The
  resolution of a real actuator's torque (current sensing and the drive's current loop,
  joint torque sensors, cogging and friction ripple) is no better than about 0.1 % of its
  range, and its range is at least the torque it is seen to use, so a threshold below
  ``1e-3 * max|tau_j|`` asks for torque differences no actuator resolves: it detects
  nothing real, only numerics.  (The URDF's effort limit is not the scale: it is often a
  catalogue maximum far above the torques used, 200 N m on the lecture's 2R robot whose
  second joint uses 6 N m, and a floor on it would cost real sensitivity.)  The numerics it
  covers are the residual's own
  discretisation error, which the fault-free data under-states as soon as a fault changes
  the motion (trapezoid rule: local error ``dt^3/12 * d2(beta)/dt2`` on the integral of
  ``beta = tau + C^T dq - g``; filtered by ``K/(s + K)`` that is about
  ``dt^2/12 * |d2(beta)/dt2|`` on ``r``, 1e-4 N m on the lecture's 2R example at
  ``dt = 2 ms`` once a joint has lost its torque, against 5e-6 N m while fault-free), and
  the round-off of the recursion.  On noisy data the noise sets the thresholds and the
  floor does not apply; it does on noise-free simulations.  ``floor`` (1e-6 N m) is the
  absolute floor when no torques are given.
* **Observer start-up**: the residual starts at zero (``s0 = p0``) and rises towards the
  fault-free level with time constant ``1/K``.  The first ``5/min(K)`` seconds of the
  nominal data (the rise, 99.3 % settled) are excluded from the thresholds and from the
  fault-free check (a rise is not a fault).  On a monitored log the start-up is never
  detected as a fault without one: ``K/(s + K)`` has a positive impulse response of unit
  area, so from a zero start ``|r|`` never exceeds the peak of what it filters, which the
  fault-free level (hence the thresholds) already bounds.
* **Enough nominal data**: after the start-up the nominal data must span at least
  ``10/min(K)`` seconds (ten residual time constants: a residual sees a disturbance only
  after a few of them) and hold at least ``2 * blocks`` (40) samples (the fault-free check
  compares ``blocks`` stretches).
* **Dynamic filtering** (De Luca's third Pendubot experiment): a residual must stay
  above its threshold for ``t_set`` before a fault is declared, and below it for
  ``t_reset`` before it is cleared.
* **Two levels** (``reset_ratio``, the slides' 9e-3 set / 2e-3 reset): a declared fault
  clears only below ``reset_ratio`` x the set level.
* **Spikes** (``spike_window``): ``|r|`` is median-filtered over a few samples before the
  rule, and the monitored residual alike, so a single-sample velocity spike neither sets a
  threshold nor raises an alarm.
* **Adaptive** (``adaptive``): a constant plus terms in the filtered ``|q̈|``, ``|q̇|``,
  ``|τ|``, the tightest envelope of the nominal ``|r|`` (:mod:`fditk.fdi.adaptive`).
* **Sequential** (``cusum``): a two-sided CUSUM on ``r / threshold`` beside the threshold
  (:mod:`fditk.fdi.sequential`).
* **Several nominal runs** (``runs``): the start-up is left out of each; on a monitored log
  nothing is declared during its own start-up (a rise from zero is not a fault).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from fditk._validation import STARTUP_TIME_CONSTANTS, after_startup, robust_sd
from fditk._validation import check_number as _check_number
from fditk.errors import DetectionError, NominalDataWarning

__all__ = ["Thresholds", "calibrate_thresholds", "hysteresis", "DetectionError",
           "NominalDataWarning", "check_number", "check_filter_times", "nominal_requirements",
           "STARTUP_TIME_CONSTANTS", "CALIBRATION_TIME_CONSTANTS", "TORQUE_RESOLUTION"]

#: Least nominal data after the start-up, in residual time constants ``1/K``.
CALIBRATION_TIME_CONSTANTS = 10.0
#: Relative torque resolution of a real actuator (of the torque it is seen to use).
TORQUE_RESOLUTION = 1e-3


def check_number(name: str, value, **kw) -> float:
    """``value`` as a float, or a :class:`DetectionError` naming ``name=value`` and the range
    (:func:`fditk._validation.check_number`, whose keywords it takes)."""
    return _check_number(name, value, error=DetectionError, **kw)


def check_filter_times(t_set, t_reset) -> tuple[float, float]:
    """``t_set``, ``t_reset`` as floats (finite, >= 0 s) or a :class:`DetectionError`."""
    return (check_number("t_set", t_set, low=0.0, example=0.02,
                         what="seconds above the threshold before a fault is declared"),
            check_number("t_reset", t_reset, low=0.0, example=0.03,
                         what="seconds below the threshold before it is cleared"))


def _kmin(gain) -> float | None:
    if gain is None:
        return None
    g = np.atleast_1d(np.asarray(gain, float))
    if g.size == 0 or not np.all(np.isfinite(g)) or not np.all(g > 0):
        raise DetectionError(f"gain={gain}: must be positive and finite (1/s)", parameter="gain")
    return float(g.min())


def nominal_requirements(gain, blocks: int = 20) -> dict:
    """What the nominal data must hold, for a residual gain ``K`` [1/s].

    Returns
    -------
    dict
        ``startup`` (s excluded at the start, ``5/min(K)``; 0 without a gain),
        ``span`` (least seconds after the start-up, ``10/min(K)``; 0 without a gain) and
        ``samples`` (least samples after the start-up, ``2 * blocks``).
    """
    k = _kmin(gain)
    return {"startup": STARTUP_TIME_CONSTANTS / k if k else 0.0,
            "span": CALIBRATION_TIME_CONSTANTS / k if k else 0.0,
            "samples": 2 * int(blocks)}


@dataclass
class Thresholds:
    """Per-joint thresholds [N m] and how they were obtained.

    Attributes
    ----------
    values : dict joint -> float
        First (contact) level, N m: ``max(from_data, floors)``.
    rule : str
        Human-readable rule, e.g. ``"peak, margin 1.5"``.
    collision : dict joint -> float or None
        Second (collision) level [N m], if any.
    suspicious : list of dict
        Stretches of the nominal data that look like faults (see calibrate_thresholds).
    kind : {"peak", "quantile"} or None
        The rule's name.
    margin, q, floor : float or None
        The rule's margin, quantile (``rule="quantile"`` only) and absolute smallest
        threshold [N m].
    collision_factor : float or None
    n_samples : int or None
        Number of fault-free samples the thresholds were set on (after the start-up).
    from_data : dict joint -> float or None
        ``margin`` times the peak (quantile) of ``|r|``, N m, before the floor.
    floors : dict joint -> float or None
        The floor of each joint, N m: ``max(floor, resolution * torque_scale)``.
    torque_scale : dict joint -> float or None
        Peak ``|tau|`` of the joint in the nominal data, N m (None without torques).
    resolution : float or None
        Relative actuator torque resolution the floor assumes.
    startup : float or None
        Seconds of observer start-up excluded at the start of the nominal data.
    time_constant : float or None
        The residual's time constant ``1/K`` [s] (of the slowest joint; for the
        second-order observer ``2/min(K, K2)``).
    """

    values: dict
    rule: str
    collision: dict | None = None
    suspicious: list = field(default_factory=list)
    kind: str | None = None
    margin: float | None = None
    q: float | None = None
    floor: float | None = None
    collision_factor: float | None = None
    n_samples: int | None = None
    from_data: dict | None = None
    floors: dict | None = None
    torque_scale: dict | None = None
    resolution: float | None = None
    startup: float | None = None
    adaptive: dict | None = None
    feature_gain: list | None = None
    spike_window: int = 1
    reset_ratio: float | None = None
    cusum: dict | None = None
    noise: dict | None = None
    time_constant: float | None = None

    def array(self, joints) -> np.ndarray:
        """``(len(joints),)`` array of the thresholds of ``joints``, N m (the constant part)."""
        return np.array([self.values[j] for j in joints])

    def at(self, joints, t, dq=None, tau=None) -> np.ndarray:
        """``(n, len(joints))`` thresholds [N m] along a log: the constant, plus the adaptive
        terms (:mod:`fditk.fdi.adaptive`) when the thresholds have them.

        Raises
        ------
        DetectionError
            Adaptive thresholds without ``dq`` and ``tau``.
        """
        n = len(t)
        base = np.broadcast_to(self.array(joints), (n, len(joints))).copy()
        if not self.adaptive:
            return base
        if dq is None or tau is None:
            raise DetectionError("adaptive thresholds need the log's dq and tau")
        from fditk.fdi.adaptive import threshold_features

        F = threshold_features(t, dq, tau, self.feature_gain)
        for i, j in enumerate(joints):
            c = np.asarray(self.adaptive[j]["coefficients"], float)
            base[:, i] = np.maximum(self.margin * (c[0] + F[:, i, :] @ c[1:]),
                                    (self.floors or {}).get(j) or 0.0)
        return base

    def reset_levels(self, thr: np.ndarray) -> np.ndarray:
        """The reset level below which a declared fault starts to clear (two-level
        hysteresis): ``reset_ratio`` x the set level, or the set level itself."""
        return thr if self.reset_ratio is None else self.reset_ratio * thr

    def made_of(self) -> dict:
        """Per joint, what the threshold is made of.

        Returns
        -------
        dict joint -> dict
            ``threshold``, ``from_data`` (margin x peak or quantile of ``|r|``),
            ``floor``, ``torque_scale``, ``set_by`` (``"data"`` or ``"floor"``) and
            ``why`` (in words).
        """
        out = {}
        for j, v in self.values.items():
            d = (self.from_data or {}).get(j)
            f = (self.floors or {}).get(j)
            s = (self.torque_scale or {}).get(j)
            by = "floor" if (f is not None and d is not None and f > d) else "data"
            if by == "data":
                why = (f"{self.kind or 'rule'} of |r| on the fault-free data x margin "
                       f"{self.margin:g}" if self.margin is not None else "given")
            elif s is not None and self.resolution and f > (self.floor or 0.0):
                why = (f"margin x the fault-free residual, {d:.3g} N m, lies below "
                       f"{self.resolution:g} x the joint's peak torque {s:.3g} N m (a real "
                       "actuator's torque resolution): below it only the residual's own "
                       "discretisation and round-off error would be detected")
            else:
                why = f"absolute floor {self.floor:g} N m"
            out[j] = {"threshold": float(v), "from_data": d, "floor": f, "torque_scale": s,
                      "set_by": by, "why": why}
            if self.spike_window > 1:
                out[j]["why"] += (f"; |r| median-filtered over {self.spike_window} samples "
                                  "first (single-sample spikes do not set it)")
            if self.adaptive:
                a = self.adaptive[j]
                terms = " + ".join(f"{c:.3g} {name}" for c, name in
                                   zip(a["coefficients"][1:], a["features"]) if c > 0)
                out[j]["adaptive"] = a
                out[j]["why"] += (f"; adaptive: margin {self.margin:g} x ({a['coefficients'][0]:.3g}"
                                  + (f" + {terms}" if terms else "") + ") N m, the tightest "
                                  "envelope of the nominal |r|, terms filtered by the "
                                  "residual's K/(s+K)")
            if self.reset_ratio is not None:
                out[j]["reset_level"] = float(v) * self.reset_ratio
            if self.cusum:
                out[j]["cusum_h"] = self.cusum["h"][j]
        return out

    def to_dict(self) -> dict:
        """The thresholds and what they are made of (strict JSON)."""
        return {"values": dict(self.values), "rule": self.kind, "margin": self.margin,
                "q": self.q, "floor": self.floor, "resolution": self.resolution,
                "startup": self.startup, "collision_factor": self.collision_factor,
                "collision": None if self.collision is None else dict(self.collision),
                "n_samples": self.n_samples, "suspicious": list(self.suspicious),
                "made_of": self.made_of(),
                "adaptive": self.adaptive, "feature_gain": self.feature_gain,
                "spike_window": self.spike_window, "reset_ratio": self.reset_ratio,
                "cusum": self.cusum, "noise": self.noise}


def suspicious_message(suspicious: list) -> str:
    """The warning text for stretches of "fault-free" data that look like faults."""
    s = suspicious[0]
    return (f"the fault-free data does not look fault-free: on {s['joint']} the residual "
            f"averages {s['mean']:.3g} N m in [{s['start']:.3f}, {s['end']:.3f}] s, "
            f"{s['z']:.0f} robust SDs from the rest ({len(suspicious)} such stretches); "
            "thresholds set on it would hide that fault: choose a fault-free segment or log "
            "for the thresholds")


def _checked_calibration(r, t, joints, rule, margin, q, floor, resolution,
                         collision_factor, blocks, z_limit, tau):
    """:func:`calibrate_thresholds`' data and numbers checked (the message names the
    parameter and its range): ``r, t, margin, q, floor, resolution, collision_factor,
    blocks, z_limit, tau``."""
    r = np.asarray(r, float)
    t = np.asarray(t, float)
    if r.ndim != 2 or r.shape[1] != len(joints):
        raise DetectionError(f"r must be (n, {len(joints)}), got {r.shape}")
    if t.shape != (r.shape[0],):
        raise DetectionError(f"t must be ({r.shape[0]},) like r's rows, got {t.shape}")
    if rule not in ("peak", "quantile"):
        raise DetectionError(f"rule must be 'peak' or 'quantile', got {rule!r}")
    margin = check_number("margin", margin, low=0.0, low_open=True, example=1.5,
                          what="the factor on the fault-free residual")
    # q is checked whatever the rule: no NaN anywhere
    q = check_number("q", q, low=0.0, high=1.0, low_open=True, high_open=True,
                     example=0.999, what="the quantile of |r|; for q=1 use the peak rule")
    floor = check_number("floor", floor, low=0.0, example=1e-6, what="N m")
    resolution = check_number("resolution", resolution, low=0.0, high=1.0, high_open=True,
                              example=TORQUE_RESOLUTION,
                              what="the actuators' relative torque resolution")
    if collision_factor is not None:
        collision_factor = check_number(
            "collision_factor", collision_factor, low=1.0, example=3.0,
            what="the collision level in multiples of the contact level, which it cannot "
                 "lie below")
    blocks = int(blocks)
    if blocks < 2:
        raise DetectionError(f"blocks={blocks}: must be an integer >= 2")
    z_limit = check_number("z_limit", z_limit, low=0.0, low_open=True, example=8.0)
    if not np.all(np.isfinite(r)):
        raise DetectionError("the fault-free residual r holds non-finite values (sample "
                             f"{int(np.argwhere(~np.isfinite(r))[0, 0])})")
    if tau is not None:
        tau = np.asarray(tau, float)
        if tau.shape != r.shape:
            raise DetectionError(f"tau must have r's shape {r.shape}, got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise DetectionError("the fault-free torques tau hold non-finite values")
    return r, t, margin, q, floor, resolution, collision_factor, blocks, z_limit, tau


def _suspicious_stretches(t, r, joints, floors, blocks, z_limit) -> list:
    """The stretches (of ``blocks``) whose mean residual lies more than ``z_limit`` robust
    standard deviations from the median of the stretches' means (a fault in the "nominal"
    data), per joint."""
    suspicious = []
    edges = np.linspace(0, r.shape[0], blocks + 1).astype(int)
    for i, j in enumerate(joints):
        means = np.array([r[edges[b]:edges[b + 1], i].mean() for b in range(blocks)])
        med = np.median(means)
        mad = robust_sd(means)
        # a spread below the floor is numerics, not a fault
        spread = max(mad, 0.05 * np.std(r[:, i]), floors[i] / z_limit, 1e-12)
        z = np.abs(means - med) / spread
        for b in np.flatnonzero(z > z_limit):
            suspicious.append({"joint": j, "start": float(t[edges[b]]),
                               "end": float(t[edges[b + 1] - 1]), "mean": float(means[b]),
                               "z": float(z[b])})
    return suspicious


def _cusum_levels(out, joints, t_full, r_full, keep, runs, dq, tau, spike_window,
                  cusum_drift) -> dict:
    """The CUSUM's drift and alarm levels (:func:`~fditk.fdi.sequential.calibrate_cusum`)
    on the nominal residual in units of the thresholds ``out`` (each run's start-up at 0)."""
    from fditk.fdi.adaptive import spike_filter
    from fditk.fdi.sequential import calibrate_cusum

    x = np.zeros_like(r_full)
    for u in np.unique(runs):
        m = runs == u
        thr_u = out.at(joints, t_full[m], None if dq is None else np.asarray(dq)[m],
                       None if tau is None else tau[m])
        x[m] = spike_filter(r_full[m], spike_window) / thr_u
    x[~keep] = 0.0
    nu = cusum_drift
    h = np.zeros(len(joints))
    for u in np.unique(runs):
        m = runs == u
        h = np.maximum(h, calibrate_cusum(t_full[m], x[m], nu=nu))
    return {"drift": float(nu), "margin": 1.5, "h": {j: float(v) for j, v in zip(joints, h)}}


def calibrate_thresholds(t: np.ndarray, r: np.ndarray, joints: list, *, rule: str = "peak",
                         margin: float = 1.5, q: float = 0.999, floor: float = 1e-6,
                         collision_factor: float | None = None, blocks: int = 20,
                         z_limit: float = 8.0, warn: bool = True, tau=None,
                         resolution: float = TORQUE_RESOLUTION, gain=None, dq=None,
                         adaptive: bool = False, spike_window: int = 1,
                         reset_ratio: float | None = None, runs=None, cusum: bool = False,
                         cusum_drift: float = 0.3) -> Thresholds:
    """Thresholds from a fault-free residual, and a check that it is fault-free.

    Parameters
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m
        Residual of fault-free data.
    joints : list of str
        The ``nv`` joint names, column order of ``r``.
    rule : {"peak", "quantile"}
        ``margin * max|r|`` or ``margin * quantile(|r|, q)``.
    margin : float
        Finite factor > 0 on the peak (quantile).
    q : float
        Quantile, ``0 < q < 1``, for ``rule="quantile"`` (``q = 1`` is ``rule="peak"``);
        checked whatever the rule.
    floor : float
        Absolute smallest threshold [N m], finite, >= 0.
    collision_factor : float, optional
        Second level = factor * first level; finite, >= 1 (a collision level is not
        below the contact level).
    blocks, z_limit : int, float
        The data is cut into ``blocks`` stretches; a stretch whose mean residual is more
        than ``z_limit`` robust standard deviations from the median of the stretch means
        is reported as suspicious (a fault in the "nominal" data) and warned about.
    warn : bool
        Issue a :class:`~fditk.errors.NominalDataWarning` for suspicious stretches.
    tau : (n, nv) array, N m, optional
        Commanded torques of the same samples: the floor of joint ``j`` is
        ``max(floor, resolution * max|tau_j|)`` (module docstring: why).
    resolution : float
        Relative torque resolution of a real actuator, ``0 <= resolution < 1`` (default
        1e-3); 0 keeps only ``floor``.
    gain : float or (nv,) array, 1/s, optional
        The residual's gain ``K``: the first ``5/min(K)`` s (observer start-up) are left
        out and at least ``10/min(K)`` s must remain.
    dq : (n, nv) array, rad/s, optional
        Velocities of the same samples (needed with ``adaptive``).
    adaptive : bool
        Thresholds that follow the model's error (:mod:`fditk.fdi.adaptive`): a constant
        plus terms in the filtered ``|q̈|``, ``|q̇|``, ``|τ|``, the tightest envelope of the
        nominal ``|r|``, times ``margin`` (``rule`` and ``q`` then do not apply).
    spike_window : int
        ``|r|`` is median-filtered over this many samples before the rule (odd, >= 1;
        3 or 5 makes the thresholds robust to single-sample spikes).  The detector filters
        the monitored residual the same way.
    reset_ratio : float, optional
        Two-level hysteresis: a declared fault clears (after ``t_reset``) only once
        ``|r|`` is below ``reset_ratio`` x its threshold, ``0 < reset_ratio <= 1``
        (e.g. 2e-3 / 9e-3 = 0.22 as in the lecture's slides).
    runs : (n,) int array, optional
        Which nominal run each sample comes from (several logs, concatenated): the
        start-up is left out of each.
    cusum : bool
        Also set the alarm levels of the two-sided CUSUM (:mod:`fditk.fdi.sequential`).
    cusum_drift : float
        Its drift ``nu`` in threshold units.

    Returns
    -------
    Thresholds

    Raises
    ------
    DetectionError
        ``r`` (``tau``) of the wrong shape or not finite, too little data after the
        start-up (fewer than ``2 * blocks`` samples or ``10/min(K)`` s), an unknown
        ``rule``, or a parameter outside its range (the message gives it).
    """
    r, t, margin, q, floor, resolution, collision_factor, blocks, z_limit, tau = \
        _checked_calibration(r, t, joints, rule, margin, q, floor, resolution,
                             collision_factor, blocks, z_limit, tau)
    need = nominal_requirements(gain, blocks)
    spike_window = int(check_number("spike_window", spike_window, low=1, example=5,
                                    what="samples of the median filter on |r|"))
    if reset_ratio is not None:
        reset_ratio = check_number("reset_ratio", reset_ratio, low=0.0, high=1.0,
                                   low_open=True, example=0.22,
                                   what="the reset level in multiples of the set level")
    if adaptive and (dq is None or tau is None):
        raise DetectionError("adaptive thresholds need the nominal data's dq and tau")
    runs = np.zeros(t.shape, int) if runs is None else np.asarray(runs, int)
    keep = np.zeros(t.shape, bool)
    a_all = np.zeros_like(r)
    F_all = None
    if adaptive:
        from fditk.fdi.adaptive import threshold_features

        F_all = np.zeros(r.shape + (3,))
    from fditk.fdi.adaptive import spike_filter

    span = 0.0
    for u in np.unique(runs):
        m = runs == u
        tu = t[m]
        k = after_startup(tu, need["startup"])
        keep[np.flatnonzero(m)[k]] = True
        a_all[m] = spike_filter(np.abs(r[m]), spike_window)
        if adaptive:
            F_all[m] = threshold_features(tu, np.asarray(dq, float)[m], tau[m],
                                          1.0 if gain is None else gain)
        span += float(tu[k][-1] - tu[k][0]) if k.any() else 0.0
    n_keep = int(keep.sum())
    if n_keep < need["samples"] or span < need["span"] - 1e-9:
        raise DetectionError(
            f"too little fault-free data to set thresholds: {n_keep} samples spanning "
            f"{span:.3g} s after the observer's start-up ({need['startup']:.3g} s = "
            f"{STARTUP_TIME_CONSTANTS:g}/K, left out); need at least {need['samples']} "
            f"samples and {need['span']:.3g} s ({CALIBRATION_TIME_CONSTANTS:g}/K): give "
            "a longer fault-free segment or log")
    t_full, r_full = t, r
    t, r, a = t[keep], r[keep], a_all[keep]
    data = margin * (a.max(axis=0) if rule == "peak" else np.quantile(a, q, axis=0))
    scale = None if tau is None else np.abs(tau[keep]).max(axis=0)
    floors = (np.full(len(joints), floor) if scale is None
              else np.maximum(floor, resolution * scale))
    coefs = None
    if adaptive:
        from fditk.fdi.adaptive import FEATURES, fit_envelope

        F = F_all[keep]
        coefs = {}
        for i, j in enumerate(joints):
            c = fit_envelope(a[:, i], F[:, i, :], floor=floors[i] / margin)
            coefs[j] = {"coefficients": [float(x) for x in c], "features": list(FEATURES),
                        "units": ["N m", "N m s^2/rad", "N m s/rad", "1"]}
            data[i] = margin * c[0]
    thr = np.maximum(data, floors)
    suspicious = _suspicious_stretches(t, r, joints, floors, blocks, z_limit)
    if suspicious and warn:
        warnings.warn(suspicious_message(suspicious), NominalDataWarning, stacklevel=2)
    values = {j: float(v) for j, v in zip(joints, thr)}
    # the adaptive terms are filtered by the residual's bandwidth (1/s without a gain)
    gains = [float(x) for x in np.broadcast_to(np.asarray(1.0 if gain is None else gain,
                                                          float), (len(joints),))]
    noise = {j: float(robust_sd(r[:, i])) for i, j in enumerate(joints)}
    coll = ({j: float(v * collision_factor) for j, v in zip(joints, thr)}
            if collision_factor else None)
    text = f"{rule}, margin {margin:g}" + (f", q {q:g}" if rule == "quantile" else "")
    out = Thresholds(values, text, coll, suspicious, kind=rule, margin=float(margin),
                      q=float(q) if rule == "quantile" else None, floor=float(floor),
                      collision_factor=collision_factor, n_samples=int(r.shape[0]),
                      from_data={j: float(v) for j, v in zip(joints, data)},
                      floors={j: float(v) for j, v in zip(joints, floors)},
                      torque_scale=None if scale is None
                      else {j: float(v) for j, v in zip(joints, scale)},
                      resolution=None if scale is None else float(resolution),
                      startup=float(need["startup"]), adaptive=coefs,
                      time_constant=(1.0 / _kmin(gain)) if _kmin(gain) else None,
                      feature_gain=gains if adaptive else None, spike_window=spike_window,
                      reset_ratio=reset_ratio, noise=noise)
    if adaptive:
        out.rule += ", adaptive"
    if spike_window > 1:
        out.rule += f", spikes filtered ({spike_window} samples)"
    if cusum:
        out.cusum = _cusum_levels(out, joints, t_full, r_full, keep, runs, dq, tau,
                                  spike_window, cusum_drift)
    return out


def hysteresis(t: np.ndarray, above: np.ndarray, t_set: float = 0.0,
               t_reset: float = 0.0, below: np.ndarray | None = None) -> tuple[np.ndarray, list]:
    """Dynamic filtering of a boolean exceedance signal, with an optional second level.

    Parameters
    ----------
    t : (n,) array, s
    above : (n,) bool array
        ``|r| > threshold`` (the set level).
    t_set, t_reset : float, s
        Time the signal must stay above the set level (below the reset level) before the
        fault is declared (cleared).
    below : (n,) bool array, optional
        ``|r| < reset level`` (two-level hysteresis, the reset level below the set level);
        default ``~above`` (one level).

    Returns
    -------
    state : (n,) bool array
        True while a fault is declared.
    onsets : list of (k_start, k_declared)
        Sample where the exceedance began and where the fault was declared.

    Raises
    ------
    DetectionError
        ``t_set`` or ``t_reset`` not a finite number >= 0.
    """
    t_set, t_reset = check_filter_times(t_set, t_reset)
    if below is None:
        below = ~np.asarray(above, bool)
    n = len(t)
    state = np.zeros(n, bool)
    onsets = []
    on = False
    run_start = None      # start of the current run of the opposite condition
    for k in range(n):
        if not on:
            if above[k]:
                if run_start is None:
                    run_start = k
                if t[k] - t[run_start] >= t_set - 1e-9:
                    on = True
                    onsets.append((run_start, k))
                    run_start = None
            else:
                run_start = None
        else:
            if below[k]:
                if run_start is None:
                    run_start = k
                if t[k] - t[run_start] >= t_reset - 1e-9:
                    on = False
                    run_start = None
            else:
                run_start = None
        state[k] = on
    return state, onsets
