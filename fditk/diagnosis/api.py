"""One call for a whole diagnosis of logs: fit, the model's nominal and validation RMS,
the model file of the improved robot; and writing what it found."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from fditk.diagnosis.estimator import DEFAULT_CANDIDATES, Diagnosis
from fditk.diagnosis.result import DiagnosisResult
from fditk.diagnosis.signals import residual_diagnostics
from fditk.io import RobotLog
from fditk.io.files import check_output_path, write_text
from fditk.model.modelfile import model_toml
from fditk.model.robots import Robot
from fditk.residuals.momentum import MomentumResidual, ResidualResult

__all__ = ["diagnose_logs", "save_model_of"]


def _residual(robot, logs, gain, method, t):
    gen = MomentumResidual(robot, gain, method=method)
    r = np.concatenate([gen.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs], axis=0)
    return ResidualResult(t, r, robot.joint_names, gain)


def diagnose_logs(robot: Robot, logs: RobotLog | Sequence[RobotLog], *, gain: float = 50.0,
                  method: str = "trapezoid", candidates: Sequence[str] | None = None,
                  links: bool = False, validate: RobotLog | None = None,
                  source: str | None = None, progress: Callable | None = None,
                  **options) -> DiagnosisResult:
    """Diagnose one or several logs of ``robot``: the effects it lacks and the error after.

    Parameters
    ----------
    robot : Robot
        The model (with any effects it already has).
    logs : RobotLog or sequence of RobotLog
        Logs with the robot's joints (several share the effects' parameters).
    gain : float, 1/s
        Residual gain K.
    method : {"trapezoid", "euler"}
        Residual discretization.
    candidates : sequence of str, optional
        Effects to try (default :data:`DEFAULT_CANDIDATES`).
    links : bool
        Also try link inertial corrections (``link_inertia``).
    validate : RobotLog, optional
        A held-out log: the residual RMS on it with the bare model, the model and
        the improved model (not used for fitting).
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
        (what the report plots) and ``model_text`` filled in.
    """
    logs = [logs] if isinstance(logs, RobotLog) else list(logs)
    cands = list(DEFAULT_CANDIDATES if candidates is None else candidates)
    if links and "link_inertia" not in cands:
        cands.append("link_inertia")
    diag = Diagnosis(robot, gain=gain, method=method, candidates=cands, **options)
    diag.fit(logs, progress=progress)
    res = diag.result_
    t = res.before.t
    bare = robot.without_effects()
    if robot.effects:
        res.nominal = _residual(bare, diag.logs_, gain, method, t)
    improved = res.improved_robot
    if validate is not None:
        v = validate.select(robot.joint_names)
        res.validation = {"log": str(v.path)}
        for key, model in (("nominal", bare), ("model", robot), ("improved", improved)):
            res.validation[key] = _residual(model, [v], gain, method, v.t).rms
    res.diagnostics = residual_diagnostics(diag.log_, res.before.r, res.after.r, res.joints)
    names = ", ".join(Path(p).name for p in res.logs)
    header = (f"written by: fditk diagnose {names}; residual RMS after [N m]: "
              + ", ".join(f"{j}={v:.4g}" for j, v in res.after.rms.items()))
    res.model_text = model_toml(improved, source, header)
    return res


def save_model_of(result: DiagnosisResult, path, *, force: bool = False, inputs=()) -> Path:
    """Write ``result.model_text`` (the model with the effects found) to ``path``.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is False, or it is one of ``inputs``.
    """
    check_output_path(path, inputs, force)
    write_text(path, result.model_text)
    result.outputs["model_file"] = str(path)
    return Path(path)
