"""Fault detection on momentum residuals: events from thresholded, dynamically filtered
residuals, and the classification of each event as an actuator fault or a collision (with
the contact link and force).

* **Events**: joints whose detections start within ``group_window`` of each other
  form one event (thresholds and the ``T_set`` / ``T_reset`` filtering: see
  :mod:`fditk.fdi.thresholds`).
* **Classification** (:meth:`FaultDetector.classify`): the residual the event *added*,
  ``dr`` = its mean around the peak minus its mean just before the onset, is compared
  with every hypothesis that can produce it.  An actuator fault on joint ``j`` adds
  ``a e_j`` (the momentum residual is decoupled); a collision on link ``L`` adds
  ``J_c(q)^T F`` with ``J_c`` the Jacobian of the assumed contact point (the link's
  centre of mass by default: a link's origin lies on its own joint axis, where a force
  makes no torque on that joint; or ``contact_points``).  The joints that did not cross
  their thresholds still hold information: their ``dr`` is below threshold but, for a
  collision, not zero.  Each hypothesis gets its Bayesian evidence (the marginal
  likelihood of ``dr`` with a Gaussian prior on ``a`` or ``F`` whose scale is fitted, and
  ``dr``'s error the nominal residual's spread per joint).  The evidence pays for every
  direction a hypothesis could have put torque in but the data show none (Occam's factor),
  so an actuator fault on ``j`` is not outvoted by a collision whose force would have to
  point exactly where it makes torque on ``j`` alone.  Hypotheses within a Bayes factor of
  :data:`AMBIGUOUS_BAYES_FACTOR` of the best cannot be told apart: the event says so
  (``Event.ambiguous``, ``Event.named`` = "actuator fault on J or collision on L"), its
  ``kind`` being the simplest of them (an actuator fault before a collision, an inner link
  before an outer one).  Some of these ambiguities are structural: on a UR5 a force on
  ``shoulder_link`` can only make torque on ``shoulder_pan_joint``, exactly as that joint's
  actuator does, so no data can tell them apart; on a 2R arm, neither can an actuator fault
  on joint 1 and a collision on link 1 (:mod:`fditk.fdi.isolability` says so too).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fditk.errors import DetectionError, NominalDataWarning
from fditk.fdi.thresholds import (
    Thresholds,
    calibrate_thresholds,
    check_filter_times,
    check_number,
    hysteresis,
)
from fditk.model.contact import body_frame_of_joint, contact_jacobian
from fditk.model.robots import Robot

# Thresholds, calibrate_thresholds, hysteresis and NominalDataWarning stay importable from
# here (fditk.fdi.detector) for existing code; their home is fditk.fdi.thresholds.
__all__ = ["Event", "FaultDetector", "Thresholds", "calibrate_thresholds", "hysteresis",
           "NominalDataWarning", "AMBIGUOUS_BAYES_FACTOR"]

#: Hypotheses whose evidence is within this factor of the best one's are reported as "A or
#: B": 10 is "strong evidence" on Jeffreys' scale (Kass & Raftery 1995: 3-20 "positive",
#: > 20 "strong"); below it, the data do not decide.
AMBIGUOUS_BAYES_FACTOR = 10.0


@dataclass
class Event:
    """A detected fault or collision.

    Attributes
    ----------
    start, end : float, s
        When the residual first crossed its threshold, and when it was back below
        (``end`` is the log's end if still active).
    detected : float, s
        When the fault was declared (``start + t_set`` or later).
    kind : {"actuator", "collision", "sensor", "unknown"}
    joints : list of str
    link : str or None
    peak : dict joint -> float
        Signed residual of largest magnitude during the event, N m.
    force : list of float or None
        Estimated contact force at the assumed contact point, world axes [N] (collisions).
    fit : float or None
        Relative misfit ``|r - J^T F| / |r|`` of the collision fit at the peak (several
        joints only).
    level : str
        ``"contact"`` or ``"collision"`` (with two threshold levels).
    peak_time : float or None, s
        When the residual, in threshold units, peaked.
    alternatives : list of str
        Other links that explain the residual as well (the Jacobians cannot tell them
        apart on this configuration).
    force_sd : list of float or None
        Spread (one standard deviation) of the force estimate, world axes [N].
    via : {"threshold", "cusum"}
        What declared the event first.
    hypotheses : list of dict or None
        Every explanation considered, best first: ``{"kind": "actuator", "joint"}`` or
        ``{"kind": "collision", "link"}``, with ``"log_evidence"`` (natural log of the
        marginal likelihood of the added residual), ``"probability"`` (posterior, equal
        priors over the hypotheses that explain it), ``"fit_error"`` (largest misfit of
        the added residual, in threshold units) and ``"explains"`` (misfit below 1 on
        every joint).
    ambiguous : bool
        More than one hypothesis explains the event within a Bayes factor of
        :data:`AMBIGUOUS_BAYES_FACTOR`: the data cannot decide between them.
    joint : str or None
        An actuator fault's joint (the event's one joint, or the one joint whose actuator
        explains a several-joint event whose other crossings are the residual's error).
    torque : list of float or None
        ``dr``, the residual the event added (its mean around the peak minus its mean
        before the onset), per joint [N m]: what the classification explains.
    persistence : {"transient", "persistent", "continues"} or None
        With identification (:mod:`fditk.fdi.identify`; None without): a contact that came
        and went, a lasting change, or a later event of an earlier lasting change (its
        start in ``continues`` [s]).
    identified : list of dict or None
        A persistent event's candidate effects fitted on the window after it, against the
        model before it, best first: ``{"effect", "joints", "parameters" (the change:
        a friction's increase, a gain's factor, a bias, a payload's mass and com), "sd"
        (one standard deviation each), "share" (of the residual the change added)}``.
    identifiable : bool or None
        Whether the first of ``identified`` is the change, with ``identifiable_reason``
        when not (window too short, not excited, effects alike, a transient) and
        ``needed_window`` [s] when a longer window would do.
    window : [start, end] or None
        The window fitted [s].
    hypotheses_identified : list of dict or None
        The event's hypotheses ranked by the share of the change their effects explain
        (``{"kind", "joint" or "link", "share", "effect"}``).
    """

    start: float
    end: float
    detected: float
    kind: str
    joints: list
    link: str | None = None
    peak: dict = field(default_factory=dict)
    force: list | None = None
    fit: float | None = None
    level: str = "contact"
    peak_time: float | None = None
    alternatives: list = field(default_factory=list)
    force_sd: list | None = None
    via: str = "threshold"
    hypotheses: list | None = None
    ambiguous: bool = False
    joint: str | None = None
    torque: list | None = None
    persistence: str | None = None
    identified: list | None = None
    identifiable: bool | None = None
    identifiable_reason: str | None = None
    window: list | None = None
    needed_window: float | None = None
    continues: float | None = None
    hypotheses_identified: list | None = None

    @property
    def named(self) -> str:
        """The event in words, with what it cannot be told apart from: ``"actuator fault
        on joint1"``, ``"collision on link2 or link3"``, ``"actuator fault on joint1 or
        collision on link1"``."""
        if self.kind == "actuator":
            first = f"actuator fault on {self.joint or ', '.join(self.joints)}"
        elif self.kind == "collision":
            first = f"collision on {self.link}"
        else:
            return self.kind
        if not self.ambiguous or not self.hypotheses:
            return first if self.kind == "actuator" else f"collision on {self.link_text}"
        plausible = [h for h in self.hypotheses if h.get("plausible")]
        mine = self.joint or (self.joints[0] if len(self.joints) == 1 else None)
        acts = [h["joint"] for h in plausible if h["kind"] == "actuator"
                and not (self.kind == "actuator" and h["joint"] == mine)]
        links = [h["link"] for h in plausible if h["kind"] == "collision"
                 and h["link"] != self.link]
        parts = [first]
        if self.kind == "collision":
            parts[0] = " or ".join([first] + links)
            links = []
        if acts:
            parts.append("actuator fault on " + " or ".join(acts))
        if links:
            parts.append("collision on " + " or ".join(links))
        return " or ".join(parts)

    @property
    def candidates(self) -> list | None:
        """The collision hypotheses, best first: ``{"link", "fit_error" (largest misfit in
        threshold units), "explains", "log_evidence"}`` (None when the event was not
        classified)."""
        if self.hypotheses is None:
            return None
        return [{"link": h["link"], "fit_error": h["fit_error"], "explains": h["explains"],
                 "log_evidence": h["log_evidence"]}
                for h in self.hypotheses if h["kind"] == "collision"]

    @property
    def link_text(self) -> str | None:
        """The contact link in words: ``"link2"`` or ``"link2 or link3"``."""
        if self.link is None:
            return None
        return " or ".join([self.link] + list(self.alternatives))

    def to_dict(self) -> dict:
        """The event as JSON (``fit`` is written as ``fit_error``)."""
        return {"start": self.start, "end": self.end, "detected": self.detected,
                "kind": self.kind, "joints": self.joints, "link": self.link,
                "peak": self.peak, "force": self.force, "fit_error": self.fit,
                "level": self.level, "peak_time": self.peak_time,
                "candidates": self.candidates, "alternatives": list(self.alternatives),
                "link_text": self.link_text, "force_sd": self.force_sd, "via": self.via,
                "hypotheses": self.hypotheses, "ambiguous": self.ambiguous,
                "named": self.named, "torque": self.torque, "joint": self.joint,
                "persistence": self.persistence, "identified": self.identified,
                "identifiable": self.identifiable,
                "identifiable_reason": self.identifiable_reason, "window": self.window,
                "needed_window": self.needed_window, "continues": self.continues,
                "hypotheses_identified": self.hypotheses_identified}


class FaultDetector:
    """Detect faults and collisions on a robot's momentum residual and classify them.

    Classification (not structural isolability, see :mod:`fditk.fdi.isolability`): each
    event's added residual on every joint, crossed or not, is explained by an actuator
    fault on one of its joints or a collision on a link (``J_c^T F``, with the force), the
    hypotheses ranked by their evidence; "A or B" when the data cannot decide
    (:meth:`classify`).

    Parameters
    ----------
    robot : Robot
    thresholds : Thresholds
    t_set, t_reset : float, s
        Dynamic filtering times.
    group_window : float, s
        Detections starting within this time form one event.
    contact_points : dict link -> (3,) array, optional
        Assumed contact point in the link frame (default the link's centre of mass,
        else its origin; off the joint axis, see :func:`fditk.model.contact.contact_point`).
    relative_error : float, optional
        How far off the model is, relative (e.g. 0.15 for CAD inertias within 15 %): an
        event that adds a torque ``dr`` changes the motion, and the model's error then
        moves every joint's residual by up to ``relative_error x max |dr|``, which the
        classification allows for.  Default: the thresholds' torque resolution (1e-3),
        the residual's own discretisation.  Finite, >= 0.

    Raises
    ------
    DetectionError
        ``t_set``, ``t_reset`` or ``group_window`` not a finite number >= 0; a threshold
        missing, not finite or not > 0.
    """

    def __init__(self, robot: Robot, thresholds: Thresholds, *, t_set: float = 0.02,
                 t_reset: float = 0.03, group_window: float = 0.1,
                 contact_points: dict | None = None, relative_error: float | None = None):
        self.robot = robot
        if not isinstance(thresholds, Thresholds):
            raise DetectionError(f"thresholds must be a Thresholds (calibrate_thresholds), got "
                                 f"{type(thresholds).__name__}")
        missing = [j for j in robot.joint_names if j not in thresholds.values]
        if missing:
            raise DetectionError(f"thresholds has no value for joint(s) {missing} of "
                                 f"{robot.name!r}")
        bad = {j: v for j, v in thresholds.values.items()
               if not (np.isfinite(v) and v > 0)}
        if bad:
            raise DetectionError(f"thresholds {bad}: every threshold must be a finite number "
                                 "> 0 N m (set them with calibrate_thresholds)")
        self.thresholds = thresholds
        self.t_set, self.t_reset = check_filter_times(t_set, t_reset)
        self.group_window = check_number("group_window", group_window, low=0.0, example=0.1,
                                         what="s: detections this close form one event")
        self.contact_points = contact_points or {}
        self.relative_error = (None if relative_error is None else check_number(
            "relative_error", relative_error, low=0.0, example=0.15,
            what="how far off the model is, relative"))
        self._jac = {}

    def _time_constant(self) -> float:
        """The residual's time constant ``1/K`` [s] the thresholds were set for (0.02 s if
        unknown)."""
        return self.thresholds.time_constant or 0.02

    def _jacobian_fn(self, link):
        """The contact Jacobian of ``link`` at its assumed contact point (cached)."""
        if link not in self._jac:
            self._jac[link] = contact_jacobian(self.robot, link, self.contact_points.get(link))
        return self._jac[link]

    def signals(self, t, r, dq=None, tau=None) -> dict:
        """What the detector thresholds: ``r`` (spike-filtered as the thresholds were set),
        the thresholds along the log ``thr`` ``(n, nv)`` [N m], the reset levels, the CUSUM
        statistic ``g`` (or None) and the set / reset booleans."""
        from fditk.fdi.adaptive import spike_filter

        joints = self.robot.joint_names
        T = self.thresholds
        rr = spike_filter(np.asarray(r, float), T.spike_window)
        thr = T.at(joints, t, dq, tau)
        a = np.abs(rr)
        above = a > thr
        below = a < T.reset_levels(thr)
        g = None
        if T.cusum:
            from fditk.fdi.sequential import cusum

            x = rr / thr
            x[t < t[0] + (T.startup or 0.0)] = 0.0
            g = cusum(t, x, T.cusum["drift"])
            h = np.array([T.cusum["h"][j] for j in joints])
            above = above | (g > h)
            below = below & (g <= h)
        # the observer's start-up (5/K from a zero residual) is never a fault
        start = t < t[0] + (T.startup or 0.0) if len(t) else np.zeros(0, bool)
        above[start] = False
        return {"r": rr, "thr": thr, "reset": T.reset_levels(thr), "g": g, "above": above,
                "below": below}

    def detect(self, t: np.ndarray, r: np.ndarray, q: np.ndarray | None = None,
               dq: np.ndarray | None = None, tau: np.ndarray | None = None) -> list[Event]:
        """Events of a residual.

        Parameters
        ----------
        t : (n,) array, s
        r : (n, nv) array, N m
        q : (n, nv) array, optional
            Joint positions (needed to name collision links and estimate forces).
        dq, tau : (n, nv) arrays, optional
            Velocities and torques (needed by adaptive thresholds).

        Returns
        -------
        list of Event
        """
        joints = self.robot.joint_names
        sig = self.signals(t, r, dq, tau)
        r, thr_t = sig["r"], sig["thr"]
        thr = self.thresholds.array(joints)
        n, nv = r.shape
        states, onsets = [], []
        for i in range(nv):
            st, on = hysteresis(t, sig["above"][:, i], self.t_set, self.t_reset,
                                below=sig["below"][:, i])
            states.append(st)
            onsets += [(a, d, i) for a, d in on]
        states = np.array(states).T                # (n, nv)
        # no joint in a fault, nor within five observer time constants of one (the
        # residual rises before it crosses and decays after it clears), past the start-up:
        # the log's own fault-free part
        busy = states.any(axis=1)
        if n > 1 and busy.any():
            w = int(np.ceil((self.thresholds.startup or 0.1) / float(np.median(np.diff(t)))))
            c = np.concatenate([[0], np.cumsum(busy)])
            lo = np.clip(np.arange(n) - w, 0, n)
            hi = np.clip(np.arange(n) + w + 1, 0, n)
            busy = c[hi] - c[lo] > 0
        quiet = ~busy & ~(t < t[0] + (self.thresholds.startup or 0.0))
        quiet = _running_sums(r, quiet)            # once per log, not per event
        onsets.sort(key=lambda x: x[1])
        events = []
        used = set()
        for a, d, i in onsets:
            if (a, d, i) in used:
                continue
            group = [(a2, d2, i2) for a2, d2, i2 in onsets
                     if (a2, d2, i2) not in used and 0 <= t[d2] - t[d] <= self.group_window]
            for g in group:
                used.add(g)
            idx = sorted({g[2] for g in group})
            start = min(t[g[0]] for g in group)
            k0 = min(g[0] for g in group)
            # end: all joints of the group cleared
            k_end = n - 1
            for k in range(max(g[1] for g in group), n):
                if not states[k, idx].any():
                    k_end = k
                    break
            # back-date the end to when the residuals went below threshold
            kk = k_end
            while kk > k0 and not (np.abs(r[kk - 1, idx]) > thr_t[kk - 1, idx]).any():
                kk -= 1
            seg = slice(k0, max(k_end, k0 + 1))
            peak = {}
            for i2 in idx:
                x = r[seg, i2]
                peak[joints[i2]] = float(x[np.argmax(np.abs(x))])
            ev = Event(float(start), float(t[kk] if k_end < n - 1 else t[-1]), float(t[d]),
                       "actuator" if len(idx) == 1 else "unknown", [joints[i2] for i2 in idx],
                       peak=peak)
            i0 = next(g for g in group if g[1] == d)
            if not abs(r[d, i0[2]]) > thr_t[d, i0[2]]:
                ev.via = "cusum"
            if self.thresholds.collision:
                c = self.thresholds.collision
                ev.level = "collision" if any(abs(peak[j]) > c[j] for j in peak) else "contact"
            kpk = seg.start + int(np.argmax(np.linalg.norm(r[seg] / thr_t[seg], axis=1)))
            ev.peak_time = float(t[kpk])
            if q is not None:
                # the residual the event added is read at its own joints' peak, before any
                # other joint's residual crosses for a fault of its own (a later, separate
                # fault must not be explained as part of this one)
                # and within three observer time constants of the crossing (a step's
                # residual is at 95 % by then): the shorter the lag from the baseline, the
                # less the model's error and the configuration have drifted in between; the
                # peak in units of the constant thresholds (adaptive ones dip and would
                # pick the moment of a dip, not of the fault)
                later = [a2 for a2, _, i2 in onsets if i2 not in idx and a2 > k0]
                tau_obs = self._time_constant()
                k3 = int(np.searchsorted(t, t[k0] + 3.0 * tau_obs)) + 1
                k_cut = min([seg.stop, k3] + later)
                sub = slice(k0, max(k_cut, k0 + 1))
                kc = k0 + int(np.argmax(np.linalg.norm(r[sub][:, idx] / thr[idx], axis=1)))
                # joints already in a fault of an earlier event: their residual belongs to
                # it (and may change with it): left out of this event's classification
                busy = [i2 for i2 in range(nv) if i2 not in idx and states[k0, i2]]
                self.classify(ev, idx, t, r, q, thr_t, k0, kc, seg, exclude=busy,
                              quiet=quiet)
            events.append(ev)
        events.sort(key=lambda e: e.start)
        return events

    def _error_scale(self):
        """Per joint, the spread [N m] of the residual's error on fault-free data: the
        nominal residual's robust standard deviation (``thresholds.noise``, model error
        included), never below the joint's floor (the actuator's torque resolution); a
        third of the threshold when the thresholds hold no noise estimate."""
        T = self.thresholds
        joints = self.robot.joint_names
        thr = T.array(joints)
        noise = T.noise or {}
        floors = T.floors or {}
        s = np.array([noise.get(j, np.nan) for j in joints], float)
        s = np.where(np.isfinite(s) & (s > 0), s, thr / 3.0)
        fl = np.array([floors.get(j) or (T.floor or 0.0) for j in joints], float)
        return np.maximum(s, np.maximum(fl, 1e-12))

    def _added_residual(self, t, r, start, kpk, quiet=None, thr_t=None):
        """``(dr, s)`` [N m]: ``dr`` the mean residual within half an observer time
        constant of the peak ``kpk`` minus its mean over a window ending three time
        constants before the first crossing ``start`` (the fault began up to that long
        before the residual crossed; the model's slowly varying error of the moment is what
        the baseline removes); the time constant is the thresholds' ``1/K`` (0.02 s if
        unknown).  ``s`` per joint the spread of that same difference (same windows, same
        lag) over the log's ``quiet`` samples (no joint in a fault state nor within 5/K of
        one; a boolean ``(n,)`` array, or its :func:`_running_sums`): the model's error at the event's time scale, measured on the log itself (the
        95th percentile of ``|.|`` / 1.96, from at least 50 placements; else ``sqrt(2)``
        x :meth:`_error_scale`); never below the joints' floors.  With adaptive thresholds ``thr_t``, ``s`` also holds how much the
        thresholds' envelope of the model's error (fitted on nominal data, in the filtered
        ``|q̈|, |q̇|, |τ|``) moved between the two windows: the event changed the motion,
        and the model's error with it, by up to that much (``|mean thr_t(peak) - mean
        thr_t(baseline)| / margin``, added in quadrature)."""
        n, nv = r.shape
        tau_obs = self._time_constant()
        dt = float(np.median(np.diff(t))) if n > 1 else 1.0
        m = max(int(round(0.5 * tau_obs / dt)), 0)
        p0, p1 = max(kpk - m, 0), min(kpk + m + 1, n)
        pk = r[p0:p1].mean(axis=0)
        b1 = int(np.searchsorted(t, t[start] - 3.0 * tau_obs))
        wb = max(int(round(max(2.0 * tau_obs, 10 * dt) / dt)), 1)
        b0 = max(b1 - wb, 0)
        b = r[b0:b1].mean(axis=0) if b1 > b0 else np.zeros(nv)
        dr = pk - b
        moved = np.zeros(nv)
        if thr_t is not None and self.thresholds.adaptive and b1 > b0:
            moved = np.abs(thr_t[p0:p1].mean(axis=0) - thr_t[b0:b1].mean(axis=0)) / (
                self.thresholds.margin or 1.0)
        fallback = np.hypot(np.sqrt(2.0) * self._error_scale(), moved)
        if quiet is None or b1 <= b0:
            return dr, fallback
        # the same difference at every placement k (baseline [k, k + nb), peak [k + lag,
        # k + lag + np_)) whose whole span is quiet
        nb, np_, lag = b1 - b0, p1 - p0, p0 - b0
        span = lag + np_
        C, bad = quiet if isinstance(quiet, tuple) else _running_sums(r, quiet)
        k = np.arange(0, n - span + 1)
        k = k[bad[k + span] - bad[k] == 0]
        if k.size < 50:
            return dr, fallback
        D = (C[k + lag + np_] - C[k + lag]) / np_ - (C[k + nb] - C[k]) / nb
        # not the median absolute deviation: the model's error is smooth and heavy-tailed
        # (large in some motion phases), its spread is what a phase like the event's shows;
        # not the standard deviation either: a fault the detection missed or the tail of
        # one would set it
        sq = np.quantile(np.abs(D), 0.95, axis=0) / 1.96
        T = self.thresholds
        fl = np.array([(T.floors or {}).get(j) or (T.floor or 0.0)
                       for j in self.robot.joint_names], float)
        return dr, np.hypot(np.maximum(sq, np.maximum(fl, 1e-12)), moved)

    def classify(self, ev, idx, t, r, q, thr_t, start, kpk, seg, exclude=(), quiet=None):
        """Name the cause of an event: an actuator fault on one of its joints, or a
        collision on a link (with the force), saying "A or B" when the data cannot decide.

        Hypotheses: an actuator fault on each joint of the event (added residual ``a e_j``);
        a collision on each link from the deepest joint of the event outwards (``J_c^T F``
        at the peak's configuration; links further in make no torque on that joint).  With
        ``y = W dr`` the added residual (:meth:`_added_residual`) in units of its error's
        spread ``s`` per joint (measured on the log's quiet part at the event's lag, plus
        what the adaptive thresholds say the model's error moved with the motion; in
        quadrature, ``relative_error`` x ``max |dr|``: a fault changes the motion and the
        model's error with it, and the residual's discretisation leaks ~1e-3 of a large
        fault to the other joints) and ``B = W A`` the hypothesis' whitened design
        (``A = e_j`` or ``J_c^T``), the evidence is

            log p(y | H) = max_sigma log N(y; 0, I + sigma^2 B B^T),

        the marginal likelihood with a Gaussian prior of scale ``sigma`` on ``a`` or ``F``
        (type-II maximum likelihood).  Unlike the least-squares misfit it charges
        ``1/2 log(1 + sigma^2 d_k^2)`` for every direction ``k`` (singular value ``d_k`` of
        ``B``) the hypothesis could have used: a collision whose force would have to point
        exactly where it makes torque on one joint alone loses against that joint's
        actuator by about the signal-to-noise ratio, unless the other joints' sub-threshold
        residual shows the torque the collision made.  A hypothesis *explains* the event
        when its least-squares misfit is, on every joint, below the threshold at the peak
        or ``3 s``, whichever is larger.  The best of
        those by evidence wins; those within :data:`AMBIGUOUS_BAYES_FACTOR` of it are
        *plausible*; with more than one, the event is ``ambiguous`` and its ``kind`` is
        the simplest plausible one (an actuator fault, else the innermost link), the other
        links its ``alternatives``.  Nothing explains a several-joint event: ``unknown``.
        Joints in ``exclude`` (in a fault of an earlier, still active event) are left out:
        their residual is that event's.

        The force is the least-squares ``F`` with ``J_c^T F = dr``; its spread
        ``force_sd`` [N] the standard deviation of the per-sample estimates over the
        event's samples above threshold, combined with the noise of ``r``
        (``thresholds.noise``) propagated through ``(J J^T)^-1 J``.
        """
        joints = self.robot.joint_names
        dr, s = self._added_residual(t, r, start, kpk, quiet, thr_t)
        # no joint's residual is exact to better than relative_error (default the
        # resolution, 1e-3) times the largest torque the event added: the residual's
        # discretisation leaks that much of a large fault between joints (a lost 500 N m
        # actuator moves another joint's residual by ~0.2 N m on the 2R arm at 1 kHz)
        eps = self.relative_error
        if eps is None:
            eps = 1e-3 if self.thresholds.resolution is None else self.thresholds.resolution
        use = np.ones(len(joints), bool)
        use[list(exclude)] = False
        s = np.sqrt(s ** 2 + (eps * np.abs(dr[use]).max()) ** 2)
        w = use / s
        y = w * dr
        # a misfit is explained below the threshold at the peak or three standard
        # deviations of dr's error, whichever is larger (adaptive thresholds can dip far
        # below the spread of a difference)
        thr = np.maximum(thr_t[kpk], 3.0 * s)
        deepest = max(idx)
        hyps = []
        for i in idx:
            A = np.zeros((len(joints), 1))
            A[i, 0] = 1.0
            hyps.append({"kind": "actuator", "joint": joints[i], "A": A, "order": (0, i)})
        seen = set()
        for jj in range(deepest, self.robot.nv):
            link = body_frame_of_joint(self.robot, joints[jj])
            if link in seen:
                continue
            seen.add(link)
            J = np.array(self._jacobian_fn(link)(q[kpk]))          # (3, nv)
            hyps.append({"kind": "collision", "link": link, "A": J.T, "order": (1, jj)})
        for h in hyps:
            A = h.pop("A")
            x, *_ = np.linalg.lstsq(w[:, None] * A, y, rcond=None)
            h["fit_error"] = float(np.max((np.abs(dr - A @ x) / thr)[use]))
            h["explains"] = h["fit_error"] < 1.0
            h["log_evidence"] = _log_evidence(y[use], (w[:, None] * A)[use])
        ok = [h for h in hyps if h["explains"]]
        ref = max((h["log_evidence"] for h in ok), default=None)
        if ok:
            z = np.array([h["log_evidence"] for h in ok]) - ref
            p = np.exp(z) / np.exp(z).sum()
            for h, pi in zip(ok, p):
                h["probability"] = float(pi)
        for h in hyps:
            h.setdefault("probability", 0.0)
            h["plausible"] = bool(h["explains"] and
                                  h["log_evidence"] >= ref - np.log(AMBIGUOUS_BAYES_FACTOR))
        plausible = sorted((h for h in hyps if h["plausible"]), key=lambda h: h["order"])
        ev.torque = [float(x) for x in dr]
        ev.ambiguous = len(plausible) > 1
        colls = [h for h in hyps if h["kind"] == "collision"]
        # collision candidates, ranked by evidence among those that explain the residual
        colls_rank = sorted(colls, key=lambda h: (not h["explains"], -h["log_evidence"]))
        if plausible:
            chosen = plausible[0]
        elif len(idx) == 1:
            chosen = hyps[0]                  # one joint, nothing fits: its actuator
        else:
            chosen = None
        if chosen is None or chosen["kind"] == "actuator":
            ev.kind = "unknown" if chosen is None else "actuator"
            ev.joint = None if chosen is None else chosen["joint"]
        else:
            link = chosen["link"]
            J = np.array(self._jacobian_fn(link)(q[kpk]))
            F, *_ = np.linalg.lstsq(J.T[use], dr[use], rcond=None)
            ev.kind = "collision"
            ev.link = link
            ev.force = [float(x) for x in F]
            ev.alternatives = [h["link"] for h in plausible
                               if h["kind"] == "collision" and h["link"] != link]
            z = np.linalg.norm(r[seg] / thr_t[seg], axis=1)
            ev.force_sd = self._force_spread(link, r[seg], q[seg], z)
        # the relative misfit of the best collision (several joints)
        best_c = next((h for h in colls_rank), None)
        if best_c is not None and len(idx) > 1:
            J = np.array(self._jacobian_fn(best_c["link"])(q[kpk]))
            F, *_ = np.linalg.lstsq(J.T[use], dr[use], rcond=None)
            ev.fit = float(np.linalg.norm((dr - J.T @ F)[use])
                           / max(np.linalg.norm(dr[use]), 1e-12))
        for h in hyps:
            h.pop("order", None)
        ev.hypotheses = sorted(hyps, key=lambda h: (not h["explains"], -h["log_evidence"]))

    def _force_spread(self, link, r, q, z):
        """Standard deviation [N] of the force over the event (see :meth:`classify`)."""
        fn = self._jacobian_fn(link)
        ks = np.flatnonzero(z > 1.0)
        if ks.size > 40:
            ks = ks[np.linspace(0, ks.size - 1, 40).astype(int)]
        Fs = []
        noise = np.array([(self.thresholds.noise or {}).get(j, 0.0)
                          for j in self.robot.joint_names])
        var_noise = np.zeros(3)
        for k in ks:
            J = np.array(fn(q[k]))
            P = np.linalg.pinv(J.T)                               # (3, nv)
            Fs.append(P @ r[k])
            var_noise = np.maximum(var_noise, (P ** 2) @ noise ** 2)
        spread = np.std(Fs, axis=0) if len(Fs) > 1 else np.zeros(3)
        return [float(x) for x in np.sqrt(spread ** 2 + var_noise)]


def _running_sums(r, quiet):
    """``(C, bad)``: running sums of ``r`` ``(n + 1, nv)`` and of the samples that are not
    ``quiet`` ``(n + 1,)``, for window means and window checks in O(1) each."""
    C = np.vstack([np.zeros(r.shape[1]), np.cumsum(r, axis=0)])
    bad = np.concatenate([[0], np.cumsum(~np.asarray(quiet, bool))])
    return C, bad


def _log_evidence(y, B):
    """``max_sigma log N(y; 0, I + sigma^2 B B^T)`` (natural log), by the SVD of ``B``.

    With ``B = U D V^T``, ``c = U^T y``: ``log N = -1/2 (n log 2 pi + sum_k log(1 +
    sigma^2 d_k^2) + |y|^2 - sum_k c_k^2 sigma^2 d_k^2 / (1 + sigma^2 d_k^2))``, maximised
    over ``sigma^2 >= 0`` on a log grid (the maximum is flat: the grid's step, 1.3x in
    ``sigma^2``, changes it by far less than the Bayes factors that matter).
    """
    U, d, _ = np.linalg.svd(B, full_matrices=False)
    keep = d > 1e-9 * max(d.max(initial=0.0), 1e-300)
    d, U = d[keep], U[:, keep]
    c2 = (U.T @ y) ** 2
    yy = float(y @ y)
    n = y.size
    const = -0.5 * (n * np.log(2 * np.pi) + yy)
    if d.size == 0:
        return float(const)
    s2 = np.concatenate([[0.0], np.logspace(-6, 10, 150) / d.max() ** 2])
    g = s2[:, None] * d[None, :] ** 2
    ll = const - 0.5 * (np.log1p(g).sum(1) - (c2[None, :] * g / (1 + g)).sum(1))
    return float(ll.max())
