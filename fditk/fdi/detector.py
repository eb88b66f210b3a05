"""Fault detection and isolation on momentum residuals: thresholds, T_set/T_reset filtering,
events, and isolation of actuator faults from collisions (with the contact link and force).

Rules (all overridable):

* **Thresholds** per residual from fault-free data: ``margin`` times the peak of
  ``|r|`` (``rule="peak"``, default ``margin=1.5``), or ``margin`` times a quantile
  (``rule="quantile"``, ``q=0.999``).  Optional second level (``collision_factor``)
  as libfranka's contact / collision pair.
* **Dynamic filtering** (De Luca's third Pendubot experiment): a residual must stay
  above its threshold for ``t_set`` before a fault is declared, and below it for
  ``t_reset`` before it is cleared.
* **Events**: joints whose detections start within ``group_window`` of each other
  form one event.  One joint: an actuator fault on it (the residual is decoupled).
  Several joints at once: a collision, on the link of the deepest joint involved
  when that link's Jacobian explains the residual (``r ≈ J_c^T F_c``); the force
  is estimated at the assumed contact point (the link's centre of mass by default:
  a link's origin lies on its own joint axis, where a force makes no torque on that
  joint; or ``contact_points``); otherwise ``unknown``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from fditk.errors import NominalDataWarning
from fditk.model.contact import body_frame_of_joint, contact_point
from fditk.model.dynamics import SymbolicDynamics

__all__ = ["Thresholds", "calibrate_thresholds", "NominalDataWarning", "hysteresis",
           "Event", "FaultDetector"]



@dataclass
class Thresholds:
    """Per-joint thresholds [N m] and how they were obtained.

    Attributes
    ----------
    values : dict joint -> float
    rule : str
    collision : dict joint -> float or None
        Second (collision) level, if any.
    suspicious : list of dict
        Stretches of the nominal data that look like faults (see calibrate_thresholds).
    """

    values: dict
    rule: str
    collision: dict | None = None
    suspicious: list = field(default_factory=list)

    def array(self, joints):
        return np.array([self.values[j] for j in joints])


def calibrate_thresholds(t, r, joints, *, rule="peak", margin=1.5, q=0.999, floor=1e-6,
                         collision_factor=None, blocks=20, z_limit=8.0, warn=True):
    """Thresholds from a fault-free residual, and a check that it is fault-free.

    Parameters
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m
        Residual of fault-free data.
    joints : list of str
    rule : {"peak", "quantile"}
        ``margin * max|r|`` or ``margin * quantile(|r|, q)``.
    margin : float
    floor : float
        Smallest threshold [N m].
    collision_factor : float, optional
        Second level = factor * first level.
    blocks, z_limit : int, float
        The data is cut into ``blocks`` stretches; a stretch whose mean residual is more
        than ``z_limit`` robust standard deviations from the median of the stretch means
        is reported as suspicious (a fault in the "nominal" data) and warned about.

    Returns
    -------
    Thresholds
    """
    r = np.asarray(r, float)
    if r.ndim != 2 or r.shape[1] != len(joints):
        raise ValueError(f"r must be (n, {len(joints)}), got {r.shape}")
    if r.shape[0] < 10:
        raise ValueError(f"need at least 10 fault-free samples to set thresholds, got {r.shape[0]}")
    a = np.abs(r)
    if rule == "peak":
        thr = margin * a.max(axis=0)
    elif rule == "quantile":
        thr = margin * np.quantile(a, q, axis=0)
    else:
        raise ValueError(f"rule must be 'peak' or 'quantile', got {rule!r}")
    thr = np.maximum(thr, floor)
    suspicious = []
    edges = np.linspace(0, r.shape[0], blocks + 1).astype(int)
    for i, j in enumerate(joints):
        means = np.array([r[edges[b]:edges[b + 1], i].mean() for b in range(blocks)])
        med = np.median(means)
        mad = 1.4826 * np.median(np.abs(means - med))
        spread = max(mad, 0.05 * np.std(r[:, i]), 1e-12)
        z = np.abs(means - med) / spread
        for b in np.flatnonzero(z > z_limit):
            suspicious.append({"joint": j, "start": float(t[edges[b]]),
                               "end": float(t[edges[b + 1] - 1]), "mean": float(means[b]),
                               "z": float(z[b])})
    if suspicious and warn:
        import warnings
        s = suspicious[0]
        warnings.warn(f"the fault-free data does not look fault-free: on {s['joint']} the residual "
                      f"averages {s['mean']:.3g} N m in [{s['start']:.3f}, {s['end']:.3f}] s, "
                      f"{s['z']:.0f} robust SDs from the rest ({len(suspicious)} such stretches); "
                      "thresholds set on it would hide that fault: choose a fault-free segment "
                      "(--nominal-until) or log (--nominal)", NominalDataWarning, stacklevel=2)
    values = {j: float(v) for j, v in zip(joints, thr)}
    coll = ({j: float(v * collision_factor) for j, v in zip(joints, thr)}
            if collision_factor else None)
    return Thresholds(values, f"{rule}, margin {margin}" + (f", q {q}" if rule == "quantile" else ""),
                      coll, suspicious)


def hysteresis(t, above, t_set=0.0, t_reset=0.0):
    """Dynamic filtering of a boolean exceedance signal.

    Parameters
    ----------
    t : (n,) array, s
    above : (n,) bool array
        ``|r| > threshold``.
    t_set, t_reset : float, s
        Time the signal must stay above (below) before the fault is declared (cleared).

    Returns
    -------
    state : (n,) bool array
        True while a fault is declared.
    onsets : list of (k_start, k_declared)
        Sample where the exceedance began and where the fault was declared.
    """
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
            if not above[k]:
                if run_start is None:
                    run_start = k
                if t[k] - t[run_start] >= t_reset - 1e-9:
                    on = False
                    run_start = None
            else:
                run_start = None
        state[k] = on
    return state, onsets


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
        Estimated contact force at the link origin, world axes [N] (collisions).
    level : str
        ``"contact"`` or ``"collision"`` (with two threshold levels).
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

    def to_dict(self):
        return {"start": self.start, "end": self.end, "detected": self.detected,
                "kind": self.kind, "joints": self.joints, "link": self.link,
                "peak": self.peak, "force": self.force, "fit_error": self.fit,
                "level": self.level, "peak_time": self.peak_time}


class FaultDetector:
    """Detect and isolate faults and collisions on a robot's momentum residual.

    Parameters
    ----------
    robot : Robot
    thresholds : Thresholds
    t_set, t_reset : float, s
        Dynamic filtering times.
    group_window : float, s
        Detections starting within this time form one event.
    collision_fit : float
        Largest relative error ``|r - J^T F| / |r|`` for a collision on a link.
    contact_points : dict link -> (3,) array, optional
        Assumed contact point in the link frame (default the link's centre of mass,
        else its origin).
    """

    def __init__(self, robot, thresholds, *, t_set=0.02, t_reset=0.03, group_window=0.1,
                 collision_fit=0.3, contact_points=None):
        self.robot = robot
        self.thresholds = thresholds
        self.t_set = t_set
        self.t_reset = t_reset
        self.group_window = group_window
        self.collision_fit = collision_fit
        self.contact_points = contact_points or {}
        self._jac = {}

    def _jacobian_fn(self, link):
        if link not in self._jac:
            dyn = SymbolicDynamics(self.robot)
            point = self.contact_points.get(link, contact_point(self.robot, link))
            self._jac[link] = ca.Function("Jc", [dyn.q], [dyn.point_jacobian(link, point)])
        return self._jac[link]

    def detect(self, t, r, q=None):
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
                self._isolate_collision(ev, idx, r[seg], q[seg])
            events.append(ev)
        events.sort(key=lambda e: e.start)
        return events

    def _isolate_collision(self, ev, idx, r, q):
        """Name the contact link: from the deepest joint involved outwards, the first link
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
