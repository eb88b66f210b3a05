"""One log, one task: what a Dask worker runs (importable, picklable arguments only).

A task never raises for a log that fails: its row carries the error (``"LogFormatError:
..."``) and the fleet goes on.
"""
from __future__ import annotations

import math
import os
import warnings
from datetime import datetime, timezone

import numpy as np

__all__ = ["diagnose_task", "detect_task", "empty_row", "log_time"]

#: Robots built in this process, by (spec, model file, joints of the log): a worker builds
#: each robot once for all the logs it gets.
_ROBOTS: dict = {}


def log_time(log_or_path) -> float:
    """When a log was recorded (Unix s): its own ``start_time`` (a bag's first stamp, a
    Parquet file's metadata), else the file's modification time."""
    start = getattr(log_or_path, "start_time", None)
    if start is not None:
        return float(start)
    path = getattr(log_or_path, "path", log_or_path)
    return float(os.stat(path).st_mtime)


def iso_time(unix: float | None):
    if unix is None or not math.isfinite(unix):
        return None
    try:
        return datetime.fromtimestamp(unix, timezone.utc).isoformat()
    except (OverflowError, OSError, ValueError):      # beyond the calendar
        return None


def empty_row(path, robot=None) -> dict:
    """The row of a log before (or without) a result."""
    try:
        unix = log_time(str(path))
    except OSError:
        unix = None
    return {"path": str(path), "time": iso_time(unix), "time_unix": unix, "robot": robot,
            "samples": None, "effects": [], "residual_rms": None, "residual_rms_after": None,
            "events": [], "error": None}


def _robot(spec: dict, joints):
    from fditk.model.modelfile import load_model
    from fditk.model.robots import load_robot, lock_missing

    key = (spec.get("robot"), spec.get("model"), tuple(joints))
    if key not in _ROBOTS:
        robot = load_model(spec["model"]) if spec.get("model") else load_robot(spec["robot"])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _ROBOTS[key] = lock_missing(robot, joints, where="log")
    return _ROBOTS[key]


def _read(path, spec):
    from fditk.io import log_format, log_joints, read_robot_log

    topic = spec.get("topic") if log_format(path) == "bag" else None   # bags only
    cols = spec.get("columns")
    robot = _robot(spec, log_joints(path, topic=topic, columns=cols))
    return robot, read_robot_log(path, robot.joint_names, topic=topic, columns=cols,
                                 velocity_from_position=spec.get("velocity_from_position",
                                                                 False), extra=False)


def _failed(row, exc) -> dict:
    row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def diagnose_task(path, spec: dict) -> dict:
    """Diagnose one log (:func:`fditk.diagnosis.diagnose_logs`): its fleet row.

    ``spec``: ``robot`` (name or URDF) or ``model`` (model file), ``gain`` (1/s),
    optional ``topic``, ``candidates``, ``links``.
    """
    from fditk.diagnosis import diagnose_logs

    row = empty_row(path, spec.get("robot") or spec.get("model"))
    try:
        robot, log = _read(path, spec)
        row["robot"] = robot.name
        unix = log_time(log)
        row["time"], row["time_unix"] = iso_time(unix), unix
        res = diagnose_logs(robot, [log], gain=spec.get("gain"),
                            candidates=spec.get("candidates"), links=spec.get("links"))
        d = res.to_dict()
        row.update(samples=int(res.samples), effects=d["effects"],
                   residual_rms=d["residual_rms"], residual_rms_after=d["residual_rms_after"])
    except Exception as exc:                  # reported in the row; the fleet goes on
        return _failed(row, exc)
    return row


def detect_task(path, spec: dict) -> dict:
    """Detect the events of one log (:func:`fditk.fdi.pipeline.detect_log`): its fleet row.

    ``spec`` as :func:`diagnose_task` plus ``nominal_until`` (s) or ``nominal`` (a path)
    and the detector's options (``t_set``, ``t_reset``, ``rule``, ``margin``, ...).
    """
    from fditk.fdi.pipeline import detect_log

    row = empty_row(path, spec.get("robot") or spec.get("model"))
    opts = {k: spec[k] for k in ("t_set", "t_reset", "rule", "margin", "collision_factor", "q",
                                 "resolution", "method") if spec.get(k) is not None}
    try:
        robot, log = _read(path, spec)
        row["robot"] = robot.name
        unix = log_time(log)
        row["time"], row["time_unix"] = iso_time(unix), unix
        nominal = spec.get("nominal")
        if nominal is not None:
            from fditk.io import read_robot_log

            kw = dict(columns=spec.get("columns"), extra=False,
                      velocity_from_position=spec.get("velocity_from_position", False))
            nominal = read_robot_log(nominal, robot.joint_names, **kw) \
                if isinstance(nominal, str) else \
                [read_robot_log(n, robot.joint_names, **kw) for n in nominal]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = detect_log(robot, log, nominal=nominal,
                             nominal_until=spec.get("nominal_until"),
                             gain=spec.get("gain") or 50.0, **opts)
        d = res.to_dict()
        rms = np.sqrt(np.mean(np.asarray(res.r, float) ** 2, axis=0))
        row.update(samples=int(res.n_samples), events=d["events"],
                   residual_rms={j: float(v) for j, v in zip(res.joints, rms)},
                   thresholds=d["thresholds"])
    except Exception as exc:                  # reported in the row; the fleet goes on
        return _failed(row, exc)
    return row
