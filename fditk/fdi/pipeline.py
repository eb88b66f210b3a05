"""One call per question: detection on a log (:func:`detect_log`) and the structural
isolability of a robot's residuals (:func:`isolability_analysis`)."""
from __future__ import annotations

import warnings

from fditk.errors import NominalDataWarning
from fditk.fdi.detector import FaultDetector
from fditk.fdi.isolability import (
    isolation_matrix,
    robot_signatures,
    structural_analysis,
)
from fditk.fdi.result import DetectionResult, IsolabilityResult
from fditk.fdi.thresholds import (
    DetectionError,
    calibrate_thresholds,
    suspicious_message,
)
from fditk.model.robots import Robot

__all__ = ["detect_log", "isolability_analysis"]


def _as_log(log, robot):
    """A log with ``t, q, dq, tau`` in the robot's joint order (read from a path if given)."""
    import os

    from fditk.io import RobotLog, read_robot_log

    if isinstance(log, (str, os.PathLike)):
        return read_robot_log(log, robot.joint_names)
    if isinstance(log, RobotLog):
        return log if log.joints == robot.joint_names else log.select(robot.joint_names)
    if not all(hasattr(log, a) for a in ("t", "q", "dq", "tau")):
        raise DetectionError(f"a log must be a path, a RobotLog or have t, q, dq, tau "
                             f"(e.g. a SimulationResult); got {type(log).__name__}")
    if list(getattr(log, "joints", robot.joint_names)) != robot.joint_names:
        raise DetectionError(f"the log's joints {log.joints} are not the robot's "
                             f"{robot.joint_names}; read it with read_robot_log(path, "
                             "robot.joint_names)")
    return log


def _name(log, default):
    return str(getattr(log, "path", "") or "") or default


def detect_log(robot: Robot, log, *, nominal=None, nominal_until: float | None = None,
               gain=50.0, method: str = "trapezoid", t_set: float = 0.02,
               t_reset: float = 0.03, rule: str = "peak", margin: float = 1.5,
               collision_factor: float | None = None) -> DetectionResult:
    """Thresholds from fault-free data, then the events of a log.

    The residual of ``robot`` (with its effects) runs on the log; thresholds come from
    its fault-free start (``nominal_until``) or from a separate fault-free log
    (``nominal``).  When the model has effects, the thresholds the bare model would
    need on the same data are computed too (what the effects bought).  Events that
    start inside the nominal segment are dropped.

    Parameters
    ----------
    robot : Robot
    log : path, RobotLog or SimulationResult
        The log to monitor (``t, q, dq, tau`` of the robot's joints).
    nominal : path, RobotLog or SimulationResult, optional
        A fault-free log for the thresholds.
    nominal_until : float, s, optional
        The log is fault-free up to this time.  Give exactly one of ``nominal`` and
        ``nominal_until``.
    gain : float or (nv,) array, 1/s
        Residual gain ``K``.
    method : {"trapezoid", "euler"}
        Residual discretization.
    t_set, t_reset : float, s
        Dynamic filtering times.
    rule : {"peak", "quantile"}
    margin : float
    collision_factor : float, optional
        Second (collision) threshold level = factor x the first.

    Returns
    -------
    DetectionResult

    Raises
    ------
    DetectionError
        Neither or both of ``nominal`` / ``nominal_until``, or fewer than 10 samples
        before ``nominal_until``.

    Warns
    -----
    NominalDataWarning
        The nominal data does not look fault-free (also in ``thresholds.suspicious``).
    """
    from fditk.residuals.momentum import MomentumResidual

    if (nominal_until is None) == (nominal is None):
        raise DetectionError("give exactly one of nominal_until (seconds: a fault-free start "
                             "of the log) and nominal (a fault-free log) for the thresholds")
    log = _as_log(log, robot)
    name = _name(log, "the log")
    gen = MomentumResidual(robot, gain, method=method)
    r = gen.run(log.t, log.q, log.dq, log.tau)
    bare = robot.without_effects() if robot.effects else None
    gen0 = MomentumResidual(bare, gain, method=method) if bare is not None else None
    if nominal_until is not None:
        m = log.t <= nominal_until
        if m.sum() < 10:
            raise DetectionError(f"nominal_until={nominal_until}: only {int(m.sum())} samples "
                                 f"of {name} lie before it (the log starts at "
                                 f"t={log.t[0]:.3f} s); need at least 10")
        t_nom, r_nom = log.t[m], r[m]
        where = f"{name} up to t = {nominal_until} s"
        r0 = gen0.run(log.t, log.q, log.dq, log.tau)[m] if gen0 is not None else None
        nom = {"log": None, "until": float(nominal_until), "samples": int(m.sum())}
    else:
        nlog = _as_log(nominal, robot)
        t_nom, r_nom = nlog.t, gen.run(nlog.t, nlog.q, nlog.dq, nlog.tau)
        where = _name(nlog, "the nominal log")
        r0 = gen0.run(nlog.t, nlog.q, nlog.dq, nlog.tau) if gen0 is not None else None
        nom = {"log": _name(nlog, None), "until": None, "samples": int(nlog.t.shape[0])}
    thr = calibrate_thresholds(t_nom, r_nom, robot.joint_names, rule=rule, margin=margin,
                               collision_factor=collision_factor, warn=False)
    if thr.suspicious:                  # warned here, to point at the caller's line
        warnings.warn(suspicious_message(thr.suspicious), NominalDataWarning, stacklevel=2)
    thr0 = (calibrate_thresholds(t_nom, r0, robot.joint_names, rule=rule, margin=margin,
                                 warn=False) if r0 is not None else None)
    det = FaultDetector(robot, thr, t_set=t_set, t_reset=t_reset)
    events = det.detect(log.t, r, log.q)
    if nominal_until is not None:
        events = [e for e in events if e.start > nominal_until]
    return DetectionResult(robot.name, list(robot.joint_names), events, thr, thr0, where, nom,
                           gain, method, t_set, t_reset, log.t, r, _name(log, ""))


def isolability_analysis(robot: Robot, ft_frame: str | None = None,
                         ft_axes=(0, 2)) -> IsolabilityResult:
    """Signature table, detectability, isolability and isolation matrix of a robot's faults.

    Faults: actuator faults, collisions on each link and (with ``ft_frame``) F/T-sensor
    faults; residuals: the momentum residual and, with a sensor, the adjoint residual
    ``r_F`` (see :func:`fditk.fdi.isolability.robot_signatures`).

    Parameters
    ----------
    robot : Robot
    ft_frame : str, optional
        Frame of a force sensor.
    ft_axes : sequence of int
        Measured world force axes (0 = x, 1 = y, 2 = z), one per joint.

    Returns
    -------
    IsolabilityResult
    """
    names, sig = robot_signatures(robot, ft_frame, tuple(ft_axes))
    return IsolabilityResult(robot.name, names, sig, structural_analysis(sig),
                             isolation_matrix(sig))
