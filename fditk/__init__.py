"""fditk: model-based fault detection, isolation and model-discrepancy diagnosis of robots.

The rooms (a log travels io -> model -> residuals -> diagnosis / fdi / bank -> result):

* :mod:`fditk.io`: log readers and the one safe file writer;
* :mod:`fditk.model`: robots, physical effects, CasADi dynamics, plants, model files,
  simulation;
* :mod:`fditk.residuals`: the generalized-momentum and F/T-sensor residual generators;
* :mod:`fditk.codegen`: CasADi -> C -> cached shared libraries;
* :mod:`fditk.diagnosis`: which physical effect the model lacks;
* :mod:`fditk.fdi`: thresholds, detection and isolation of faults and collisions;
* :mod:`fditk.bank`: the learned RBF observer bank of the soft-trunk paper;
* :mod:`fditk.fmu`: FMU export and co-simulation.

Results: every computation returns one result object, complete when it is returned
(nothing sets its attributes afterwards), and every public result class
(:class:`fditk.result.Result`: ``DetectionResult``, ``DiagnosisResult``, ``ResidualResult``,
``IsolationResult``, ...) answers the same four calls, so a user learns them once:

* ``to_dict()``: JSON-ready plain values (``json.dumps(d, allow_nan=False)`` works; an
  undefined number is ``None``), the JSON the command line writes;
* ``summary()``: the text the command line prints;
* ``plot(ax=None)``: draws on ``ax`` (one Axes, or one per joint or mode; default a new
  figure) and returns the list of matplotlib artists it drew;
* ``report(folder, *, force=False)``: PNG figures and one self-contained HTML page in
  ``folder``, whose path it returns; a folder that holds files is written into only with
  ``force=True``, else :class:`OutputExistsError`.

Quick start::

    import fditk
    robot = fditk.load_robot("panda")                 # 7-joint arm, fingers locked
    log = fditk.read_robot_log("log.csv", robot.joint_names)
    gen = fditk.MomentumResidual(robot, gain=50.0)    # built once (generated C)
    r = gen.run(log.t, log.q, log.dq, log.tau)        # (n_samples, 7), N m
"""
import importlib as _importlib
import logging as _logging

from fditk.errors import (DetectionError, DiagnosisError, FditkError, FditkWarning,
                          NominalDataWarning, OutputExistsError, ResidualInputError,
                          SimulationError)

# The public names of the rooms, imported on first use (PEP 562): ``import fditk`` and the
# command line's start-up then cost only what the command touches.
_LAZY = {
    "fditk.bank": ("BankError", "IOLog", "IsolationResult", "ObserverBank", "read_io_log",
                   "read_training_dir"),
    "fditk.codegen": ("CodegenError",),
    "fditk.design": ("ExcitationError", "ExcitationResult", "design_excitation"),
    "fditk.diagnosis": ("Diagnosis", "DiagnosisResult", "FittedEffect", "diagnose_logs"),
    "fditk.fdi": ("DetectionResult", "Event", "FaultDetector", "IsolationLogic", "Thresholds",
                  "calibrate_thresholds", "detect_log", "isolability_analysis",
                  "isolation_matrix", "structural_analysis"),
    "fditk.fmu": ("FMUError", "cosimulate", "export_plant", "export_robot_fmu"),
    "fditk.io": ("LogFormatError", "RobotLog", "read_robot_log", "write_csv", "write_json"),
    "fditk.model": ("EFFECTS", "ROBOTS", "ActuatorGain", "Armature", "CoulombFriction",
                    "Domain", "Effect", "EffectError", "Param", "LinkInertia",
                    "ModelFileError", "Payload", "Robot", "RobotModelError",
                    "SimulationResult", "StribeckFriction", "SymbolicDynamics", "TorqueBias",
                    "ViscousFriction", "load_model", "load_robot", "lock_missing",
                    "make_effect", "register_effect", "save_model", "simulate"),
    "fditk.residuals": ("ForceSensorResidual", "MomentumResidual", "OnlineResidual",
                        "ResidualResult", "scan", "scan_columns"),
}
_HOME = {name: module for module, names in _LAZY.items() for name in names}


def __getattr__(name):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'fditk' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_HOME))


__version__ = "0.1.0"

_logging.getLogger("fditk").addHandler(_logging.NullHandler())

__all__ = [
    # errors
    "FditkError", "FditkWarning", "NominalDataWarning", "BankError", "CodegenError",
    "DetectionError", "DiagnosisError", "EffectError", "FMUError", "LogFormatError",
    "ModelFileError", "OutputExistsError", "ResidualInputError", "RobotModelError",
    "SimulationError",
    # io
    "RobotLog", "read_robot_log", "write_csv", "write_json",
    # model
    "ROBOTS", "Robot", "load_robot", "lock_missing", "SymbolicDynamics", "EFFECTS", "Effect",
    "Domain", "Param", "ActuatorGain", "Armature", "CoulombFriction", "LinkInertia", "Payload",
    "StribeckFriction", "TorqueBias", "ViscousFriction", "make_effect", "register_effect",
    "load_model", "save_model", "SimulationResult", "simulate",
    # residuals
    "MomentumResidual", "OnlineResidual", "ResidualResult", "scan", "scan_columns",
    "ForceSensorResidual",
    # diagnosis
    "Diagnosis", "DiagnosisResult", "FittedEffect", "diagnose_logs",
    # design
    "ExcitationError", "ExcitationResult", "design_excitation",
    # fdi
    "DetectionResult", "Event", "FaultDetector", "IsolationLogic", "Thresholds",
    "calibrate_thresholds", "detect_log", "isolability_analysis", "isolation_matrix",
    "structural_analysis",
    # bank
    "IOLog", "IsolationResult", "ObserverBank", "read_io_log", "read_training_dir",
    # fmu
    "cosimulate", "export_plant", "export_robot_fmu",
]
