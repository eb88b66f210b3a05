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

    def to_dict(self) -> dict:
        """The event as JSON (``fit`` is written as ``fit_error``)."""
        return {"start": self.start, "end": self.end, "detected": self.detected,
                "kind": self.kind, "joints": self.joints, "link": self.link,
                "peak": self.peak, "force": self.force, "fit_error": self.fit,
                "level": self.level, "peak_time": self.peak_time}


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

    def detect(self, t: np.ndarray, r: np.ndarray, q: np.ndarray | None = None) -> list[Event]:
        """Events of a residual.

        Parameters
        ----------
        t : (n,) array, s
        r : (n, nv) array, N m
        q : (n, nv) array, optional
            Joint positions (needed to name collision links and estimate forces).

        Returns
        -------
        list of Event
        """
        joints = self.robot.joint_names
        thr = self.thresholds.array(joints)
        n, nv = r.shape
        states, onsets = [], []
        for i in range(nv):
            st, on = hysteresis(t, np.abs(r[:, i]) > thr[i], self.t_set, self.t_reset)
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
            while kk > k0 and not (np.abs(r[kk - 1, idx]) > thr[idx]).any():
                kk -= 1
            seg = slice(k0, max(k_end, k0 + 1))
            peak = {}
            for i2 in idx:
                x = r[seg, i2]
                peak[joints[i2]] = float(x[np.argmax(np.abs(x))])
            ev = Event(float(start), float(t[kk] if k_end < n - 1 else t[-1]), float(t[d]),
                       "actuator" if len(idx) == 1 else "unknown", [joints[i2] for i2 in idx],
                       peak=peak)
            if self.thresholds.collision:
                c = self.thresholds.collision
                ev.level = "collision" if any(abs(peak[j]) > c[j] for j in peak) else "contact"
            kpk = seg.start + int(np.argmax(np.linalg.norm(r[seg] / thr, axis=1)))
            ev.peak_time = float(t[kpk])
            if len(idx) > 1 and q is not None:
                self._classify_collision(ev, idx, r[seg], q[seg])
            events.append(ev)
        events.sort(key=lambda e: e.start)
        return events

    def _classify_collision(self, ev, idx, r, q):
        """Classify a several-joint event as a collision and name the contact link: from the
        deepest joint involved outwards, the first link
        whose Jacobian explains the whole residual vector at its peak to within the
        thresholds (``|r - J^T F| < threshold`` on every joint, F fitted in threshold units)."""
        joints = self.robot.joint_names
        thr = self.thresholds.array(joints)
        deepest = max(idx)
        k = int(np.argmax(np.linalg.norm(r / thr, axis=1)))
        rk = r[k] / thr
        best = None
        for jj in range(deepest, self.robot.nv):
            link = body_frame_of_joint(self.robot, joints[jj])
            J = np.array(self._jacobian_fn(link)(q[k]))          # (3, nv)
            A = J.T / thr[:, None]
            F, *_ = np.linalg.lstsq(A, rk, rcond=None)
            e = rk - A @ F
            err = float(np.abs(e).max())
            if best is None or err < best[2]:
                best = (link, F, err)
            if err < 1.0:
                break
        link, F, err = best
        J = np.array(self._jacobian_fn(link)(q[k]))
        # the force: plain least squares on the torques (the weighting served the test)
        F, *_ = np.linalg.lstsq(J.T, r[k], rcond=None)
        ev.fit = float(np.linalg.norm(r[k] - J.T @ F) / max(np.linalg.norm(r[k]), 1e-12))
        if err < 1.0:
            ev.kind = "collision"
            ev.link = link
            ev.force = [float(x) for x in F]
