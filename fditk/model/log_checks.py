"""Checks of a log against the robot it claims to come from (units, limits).

Positions beyond the URDF's joint limits are normal on real robots (the URDF's limits are
often narrower than the hardware's; an acrobot or a pendubot swings up past +-pi; a
continuous joint winds): they are a warning, never a refusal.  A log is refused only when
its positions *cannot* be radians:

* the velocity column disagrees with the derivative of ``q`` by the factor 180/pi
  (``q`` in degrees, ``dq`` in rad/s): ``dq_j`` against the central difference of
  ``q_j``, the factor that fits best is 57.3, not 1; or
* most samples lie more than a full turn (2 pi) beyond the joint's limits while the
  values divided by 180/pi fit the limits (``q`` and ``dq`` both in degrees, which the
  derivative cannot tell).
"""
from __future__ import annotations

import warnings

import numpy as np

from fditk.errors import JointLimitWarning, LogFormatError

__all__ = ["check_positions"]

#: Share of samples more than a turn beyond a joint's limits above which the log is taken
#: for degrees (when divided by 180/pi they fit).
OUTSIDE_SHARE = 0.5
#: Tolerance on the limits (rad or m): URDF limits are often a little tight.
LIMIT_MARGIN = 0.1
#: The derivative of q matches 180/pi x dq this much better than dq itself: degrees.
DEGREE_FIT_RATIO = 0.3


def check_positions(robot, log) -> None:
    """Refuse a log whose positions cannot be radians; warn about positions beyond limits.

    Parameters
    ----------
    robot : fditk.Robot
    log : fditk.RobotLog or any object with ``joints``, ``q`` ``(n, nv)`` [rad] and
        optionally ``t`` ``(n,)`` [s], ``dq`` ``(n, nv)`` [rad/s] and ``path``
        With ``log.joints`` a subset of ``robot.joint_names``.

    Raises
    ------
    LogFormatError
        Naming the column, why its values cannot be radians (the derivative of ``q`` is
        180/pi times ``dq``; or most samples a turn beyond the joint limits and, divided by
        180/pi, within them) and that the log looks like it holds degrees.

    Warns
    -----
    JointLimitWarning
        Samples beyond a joint's limits (by more than 0.1): the joint, the share and the
        largest excess [rad or m]; the log is accepted.
    """
    notes = []
    for i, j in enumerate(log.joints):
        lim = robot.limits.get(j) or {}
        lo, hi = float(lim.get("lower", -np.inf)), float(lim.get("upper", np.inf))
        dq = getattr(log, "dq", None)
        note = _check_joint(np.asarray(log.q[:, i], float), lo, hi, getattr(log, "t", None),
                            None if dq is None else np.asarray(dq, float)[:, i],
                            f"{getattr(log, 'path', None) or 'the log'}, column 'q_{j}'",
                            f"q_{j}, dq_{j}", robot.name)
        if note:
            notes.append(note)
    for note in notes:                    # only once no joint is refused
        warnings.warn(note, JointLimitWarning, stacklevel=2)


def _check_joint(q, lo, hi, t, dq, where, columns, robot_name):
    """The warning about one joint's positions beyond its limits (or None); raise if they
    cannot be radians."""
    bounded = np.isfinite(lo) and np.isfinite(hi) and hi > lo
    excess = np.maximum(lo - q, q - hi) if bounded else np.zeros_like(q)
    out = float(np.mean(excess > LIMIT_MARGIN)) if q.size else 0.0
    limits_text = (f"; {100 * out:.0f} % of the samples lie outside the joint limits "
                   f"[{lo:g}, {hi:g}] of {robot_name!r}") if bounded else ""
    why = None
    if dq is not None and t is not None:
        why = _derivative_says_degrees(np.asarray(t, float), q, dq)
    far = float(np.mean(excess > 2 * np.pi)) if q.size else 0.0
    if why is None and bounded and far > OUTSIDE_SHARE:
        qr = np.deg2rad(q)
        if np.mean((qr < lo - LIMIT_MARGIN) | (qr > hi + LIMIT_MARGIN)) < OUTSIDE_SHARE:
            why = (f"{100 * far:.0f} % of the samples lie more than a turn (2 pi) beyond "
                   f"the limits and divided by 180/pi they fit")
    if why is not None:
        raise LogFormatError(f"{where}: the values cannot be radians: {why}{limits_text}; "
                             f"the log looks like it holds degrees ({columns} must be in "
                             f"rad, rad/s)")
    if out == 0:
        return None
    return (f"{where}{limits_text}, by up to {float(excess.max()):.3g} (rad or m): accepted "
            f"(the URDF's limits are often narrower than the hardware's; a swing-up or a "
            f"continuous joint goes past them); check the URDF's <limit> if this is not "
            f"expected")


def _derivative_says_degrees(t, q, dq):
    """Why ``q`` looks like degrees against ``dq`` in rad/s, or None: the central difference
    of ``q`` fits ``180/pi * dq`` much better than ``dq`` (only where the joint moves)."""
    if t.size < 5 or dq.shape != q.shape or not np.all(np.isfinite(dq)):
        return None
    dt = np.diff(t)
    if np.any(dt <= 0):
        return None
    dqn = np.gradient(q, t)
    moving = np.abs(dq) > 0.1 * np.max(np.abs(dq)) if np.any(dq) else np.zeros(dq.shape, bool)
    if moving.sum() < 5:
        return None
    err1 = float(np.median(np.abs(dqn[moving] - dq[moving])))
    err57 = float(np.median(np.abs(dqn[moving] - np.rad2deg(dq[moving]))))
    if err57 < DEGREE_FIT_RATIO * err1:
        k = float(np.median(dqn[moving] / dq[moving]))
        return (f"its derivative is {k:.3g} x dq (180/pi = 57.3), where radians give 1 "
                f"(median errors {err57:.3g} vs {err1:.3g} rad/s)")
    return None
