"""Fault detection on momentum residuals: events from thresholded, dynamically filtered
residuals, and the classification of each event as an actuator fault or a collision (with
the contact link and force).

* **Events**: joints whose detections start within ``group_window`` of each other
  form one event (thresholds and the ``T_set`` / ``T_reset`` filtering: see
  :mod:`fditk.fdi.thresholds`).
* **Classification**: one joint: an actuator fault on it (the residual is decoupled).
  Several joints at once: a collision, on the link of the deepest joint involved
  when that link's Jacobian explains the residual (``r ≈ J_c^T F_c``); the force
  is estimated at the assumed contact point (the link's centre of mass by default:
  a link's origin lies on its own joint axis, where a force makes no torque on that
  joint; or ``contact_points``); otherwise ``unknown``.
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
           "NominalDataWarning"]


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
    candidates : list of dict or None
        Collision candidates ranked by how well ``J_c^T F_c`` explains the residual:
        ``{"link", "fit_error" (max misfit in threshold units), "explains"}``.
    alternatives : list of str
        Other links that explain the residual as well (the Jacobians cannot tell them
        apart on this configuration).
    force_sd : list of float or None
        Spread (one standard deviation) of the force estimate, world axes [N].
    via : {"threshold", "cusum"}
        What declared the event first.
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
    candidates: list | None = None
    alternatives: list = field(default_factory=list)
    force_sd: list | None = None
    via: str = "threshold"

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
                # added with issue 15
                "candidates": self.candidates, "alternatives": list(self.alternatives),
                "link_text": self.link_text, "force_sd": self.force_sd, "via": self.via}


class FaultDetector:
    """Detect faults and collisions on a robot's momentum residual and classify them.

    Classification (not structural isolability, see :mod:`fditk.fdi.isolability`): an
    event on one joint is an actuator fault; one on several joints that a link's contact
    Jacobian explains is a collision on that link, with the force.

    Parameters
    ----------
    robot : Robot
    thresholds : Thresholds
    t_set, t_reset : float, s
        Dynamic filtering times.
    group_window : float, s
        Detections starting within this time form one event.
    collision_fit : float
        Stored but not used (kept so that existing calls work): a several-joint event is a
        collision on a link when ``|r - J^T F|`` is below the threshold on every joint
        (see ``_classify_collision``); the relative error ``|r - J^T F| / |r|`` is
        reported as ``Event.fit``.
    contact_points : dict link -> (3,) array, optional
        Assumed contact point in the link frame (default the link's centre of mass,
        else its origin).

    Raises
    ------
    DetectionError
        ``t_set``, ``t_reset`` or ``group_window`` not a finite number >= 0; a threshold
        missing, not finite or not > 0.
    """

    def __init__(self, robot: Robot, thresholds: Thresholds, *, t_set: float = 0.02,
                 t_reset: float = 0.03, group_window: float = 0.1, collision_fit: float = 0.3,
                 contact_points: dict | None = None):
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
        self.collision_fit = collision_fit
        self.contact_points = contact_points or {}
        self._jac = {}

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
            if len(idx) > 1 and q is not None:
                self._classify_collision(ev, idx, r[seg], q[seg], thr_t[seg])
            events.append(ev)
        events.sort(key=lambda e: e.start)
        return events

    def _classify_collision(self, ev, idx, r, q, thr_t=None):
        """Classify a several-joint event as a collision, name the contact link and rank
        the candidates.

        From the deepest joint involved outwards, the first link whose Jacobian explains the
        whole residual vector at its peak to within the thresholds (``|r - J^T F| <
        threshold`` on every joint, F fitted in threshold units) is the contact link.  Every
        link from the deepest joint outwards is ranked by that misfit
        (``Event.candidates``); the other links that also explain it are
        ``Event.alternatives`` ("link 2 or link 3": on this configuration their Jacobians
        cannot tell them apart).  The force is the least-squares ``F`` at the peak; its
        spread ``Event.force_sd`` [N] the standard deviation of the per-sample estimates
        over the event's samples above threshold, combined with the noise of ``r``
        (``thresholds.noise``) propagated through ``(J J^T)^-1 J``.
        """
        joints = self.robot.joint_names
        thr_c = self.thresholds.array(joints)
        if thr_t is None:
            thr_t = np.broadcast_to(thr_c, r.shape)
        deepest = max(idx)
        z = np.linalg.norm(r / thr_t, axis=1)
        k = int(np.argmax(z))
        thr = thr_t[k]
        rk = r[k] / thr
        best = None
        ranked = []
        seen = set()
        for jj in range(deepest, self.robot.nv):
            link = body_frame_of_joint(self.robot, joints[jj])
            if link in seen:
                continue
            seen.add(link)
            J = np.array(self._jacobian_fn(link)(q[k]))          # (3, nv)
            A = J.T / thr[:, None]
            F, *_ = np.linalg.lstsq(A, rk, rcond=None)
            err = float(np.abs(rk - A @ F).max())
            ranked.append((link, err))
            if best is None and err < 1.0:
                best = (link, F, err)
        if best is None:
            best = min(((lk, None, e) for lk, e in ranked), key=lambda x: x[2])
        link, _, err = best
        J = np.array(self._jacobian_fn(link)(q[k]))
        # the force: plain least squares on the torques (the weighting served the test)
        F, *_ = np.linalg.lstsq(J.T, r[k], rcond=None)
        ev.fit = float(np.linalg.norm(r[k] - J.T @ F) / max(np.linalg.norm(r[k]), 1e-12))
        ranked.sort(key=lambda x: x[1])
        ev.candidates = [{"link": lk, "fit_error": e, "explains": e < 1.0} for lk, e in ranked]
        if err < 1.0:
            ev.kind = "collision"
            ev.link = link
            ev.force = [float(x) for x in F]
            ev.alternatives = [lk for lk, e in ranked if e < 1.0 and lk != link]
            ev.force_sd = self._force_spread(link, r, q, z)

    def _force_spread(self, link, r, q, z):
        """Standard deviation [N] of the force over the event (see _classify_collision)."""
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
