"""One call for a whole diagnosis of logs: fit, the model's nominal and validation RMS,
the model file of the improved robot; and writing what it found."""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from fditk.diagnosis.estimator import DEFAULT_CANDIDATES, Diagnosis
from fditk.diagnosis.excitation import DiagnosisError
from fditk.diagnosis.result import DiagnosisResult
from fditk.diagnosis.signals import residual_diagnostics
from fditk.io import RobotLog
from fditk.io.files import check_output_path, write_text
from fditk.model.log_checks import check_positions
from fditk.model.modelfile import model_toml
from fditk.model.robots import Robot
from fditk.residuals.momentum import MomentumResidual, ResidualResult

__all__ = ["diagnose_logs", "save_model_of", "links_excited"]


def _residual(robot, logs, gain, method, t):
    gen = MomentumResidual(robot, gain, method=method)
    r = np.concatenate([gen.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)
    return ResidualResult(t, r, robot.joint_names, gain)


def diagnose_logs(robot: Robot, logs: RobotLog | Sequence[RobotLog], *,
                  gain: float | None = None,
                  method: str = "trapezoid", candidates: Sequence[str] | None = None,
                  links: bool | None = None, validate: RobotLog | None = None,
                  source: str | None = None, progress: Callable | None = None,
                  **options) -> DiagnosisResult:
    """Diagnose one or several logs of ``robot``: the effects it lacks and the error after.

    Parameters
    ----------
    robot : Robot
        The model (with any effects it already has).
    logs : RobotLog or sequence of RobotLog
        Logs with the robot's joints (several share the effects' parameters).
    gain : float, 1/s, optional
        Residual gain K (default: chosen from the logs, see ``result.gain_choice``).
    method : {"trapezoid", "euler"}
        Residual discretization.
    candidates : sequence of str, optional
        Effects to try (default :data:`DEFAULT_CANDIDATES`).
    links : bool, optional
        Also try link inertial corrections (``link_inertia``).  Default (None): when
        ``candidates`` is not given and the logs move at least two joints (what a
        correction of the links' inertias needs to be told from a payload or an
        armature); ``False`` never.
    validate : RobotLog, optional
        A held-out log of the same robot and joints as ``logs``: the residual RMS on it
        with the bare model, the model and the improved model (not used for fitting).
    source : str, optional
        Robot source written in the model file (default the robot's own).
    progress : callable, optional
        ``progress(step, total, text)``.
    **options
        Further :class:`Diagnosis` parameters (``folds``, ``alpha``, ...).

    Returns
    -------
    DiagnosisResult
        With ``nominal`` (when the model has effects), ``validation``, ``diagnostics``
        (what the report plots) and ``model_text`` filled in.  Effects the logs do not
        excite are listed in ``unexcited`` and fits outside a parameter's domain in
        ``outside_domain``; neither is an effect, nor in ``model_text``.

    Raises
    ------
    DiagnosisError
        No joint moves, or every torque is zero (nothing can be claimed), or ``validate``
        is a log of other joints.
    LogFormatError
        A log whose positions lie outside the joint limits (e.g. in degrees).
    """
    logs = [logs] if isinstance(logs, RobotLog) else list(logs)
    if validate is not None:
        _check_validation_log(robot, logs, validate)
    cands = list(DEFAULT_CANDIDATES if candidates is None else candidates)
    if links is None:
        links = candidates is None and links_excited(robot, logs)
    if links and "link_inertia" not in cands:
        cands.append("link_inertia")
    diag = Diagnosis(robot, gain=gain, method=method, candidates=cands, **options)
    diag.fit(logs, progress=progress)
    fitted = diag.result_
    wall, cpu = time.perf_counter(), time.process_time()
    t = fitted.before.t
    bare = robot.without_effects()
    gain = fitted.gain
    nominal = _residual(bare, diag.logs_, gain, method, t) if robot.effects else None
    if options.get("check"):
        robot = diag.robot_
    improved = fitted.improved_robot
    validation = None
    if validate is not None:
        v = validate.select(robot.joint_names)
        validation = {"log": str(v.path)}
        for key, model in (("nominal", bare), ("model", robot), ("improved", improved)):
            validation[key] = _residual(model, [v], gain, method, v.t).rms
    diagnostics = residual_diagnostics(diag.log_, fitted.before.r, fitted.after.r,
                                       fitted.joints)
    names = ", ".join(Path(p).name for p in fitted.logs)
    header = (f"written by: fditk diagnose {names}; residual RMS after [N m]: "
              + ", ".join(f"{j}={v:.4g}" for j, v in fitted.after.rms.items()))
    model_text = model_toml(improved, source, header, gain=gain)
    timings = {k: dict(v) for k, v in fitted.timings.items()}
    spent = timings.setdefault("report", {"wall_s": 0.0, "cpu_s": 0.0})
    spent["wall_s"] += time.perf_counter() - wall
    spent["cpu_s"] += time.process_time() - cpu
    # the estimator's result with what only the whole diagnosis knows, built in one call
    return dataclasses.replace(fitted, nominal=nominal, validation=validation,
                               diagnostics=diagnostics, model_text=model_text, timings=timings)


def links_excited(robot, logs) -> bool:
    """Whether the logs move at least two of the robot's joints (each over more than a
    hundredth of a radian or millimetre-scale range and with a varying velocity)."""
    moving = 0
    for i, j in enumerate(robot.joint_names):
        for lg in logs:
            if j not in lg.joints:
                continue
            k = lg.joints.index(j)
            if np.ptp(lg.q[:, k]) > 1e-2 and np.std(lg.dq[:, k]) > 1e-3:
                moving += 1
                break
    return moving >= 2


def _check_validation_log(robot, logs, validate):
    """Refuse a validation log of another robot or other joints than the logs fitted."""
    if not isinstance(validate, RobotLog):
        raise DiagnosisError(f"validate={validate!r} must be a RobotLog (read_robot_log)",
                             parameter="validate")
    missing = [j for j in robot.joint_names if j not in validate.joints]
    fitted = [set(lg.joints) for lg in logs if isinstance(lg, RobotLog)]
    other = fitted and set(validate.joints) != fitted[0] and \
        set(validate.joints) - set(robot.joint_names) - set(robot.locked)
    if missing or other:
        what = (f"lacks the joints {missing}" if missing else
                f"has joints {sorted(other)} that the logs fitted do not have")
        raise DiagnosisError(
            f"validate={validate.path}: the validation log {what}; robot {robot.name!r} "
            f"has {robot.joint_names} (the logs fitted: {sorted(fitted[0]) if fitted else []}): "
            "validate with a log of the same robot and joints", parameter="validate")
    check_positions(robot, validate.select(robot.joint_names))


def save_model_of(result: DiagnosisResult, path, *, force: bool = False, inputs=()) -> Path:
    """Write ``result.model_text`` (the model with the effects found) to ``path``.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is False, or it is one of ``inputs``.
    EffectError
        The improved robot has an effect outside its domain (nothing is written).
    """
    if getattr(result.improved_robot, "effects", None):
        model_toml(result.improved_robot)          # raises on an effect outside its domain
    check_output_path(path, inputs, force)
    write_text(path, result.model_text)
    return Path(path)
