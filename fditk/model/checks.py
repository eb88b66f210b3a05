"""Checks of a log against the robot it claims to come from (units, limits)."""
from __future__ import annotations

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["check_positions"]

#: Share of samples outside a joint's limits above which the log is refused.
OUTSIDE_SHARE = 0.5
#: Tolerance on the limits (rad or m): URDF limits are often a little tight.
LIMIT_MARGIN = 0.1


def check_positions(robot, log) -> None:
    """Refuse a log whose positions mostly lie outside the URDF's joint limits.

    Parameters
    ----------
    robot : fditk.Robot
    log : fditk.RobotLog
        With ``log.joints`` a subset of ``robot.joint_names``.

    Raises
    ------
    LogFormatError
        Naming the joint, the share of samples outside ``[lower, upper]`` and, when the
        values divided by 180/pi fit the limits, that they look like degrees.
    """
    limits = robot.limits
    for i, j in enumerate(log.joints):
        lim = limits.get(j)
        if lim is None:
            continue
        lo, hi = float(lim["lower"]), float(lim["upper"])
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            continue
        q = log.q[:, i]
        out = np.mean((q < lo - LIMIT_MARGIN) | (q > hi + LIMIT_MARGIN))
        if out <= OUTSIDE_SHARE:
            continue
        qr = np.deg2rad(q)
        out_rad = np.mean((qr < lo - LIMIT_MARGIN) | (qr > hi + LIMIT_MARGIN))
        hint = (f"; divided by 180/pi they fit: the log looks like it holds degrees "
                f"(q_{j}, dq_{j} must be in rad, rad/s)") if out_rad <= 0.05 else (
                "; check the column's unit and the URDF")
        raise LogFormatError(f"{log.path}, column 'q_{j}': {100 * out:.0f} % of the samples lie "
                             f"outside the joint limits [{lo:g}, {hi:g}] of {robot.name!r}"
                             f"{hint}")
