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

Quick start::

    import fditk
    robot = fditk.load_robot("panda")                 # 7-joint arm, fingers locked
    log = fditk.read_robot_log("log.csv", robot.joint_names)
    gen = fditk.MomentumResidual(robot, gain=50.0)    # built once (generated C)
    r = gen.run(log.t, log.q, log.dq, log.tau)        # (n_samples, 7), N m
"""
import logging as _logging

from fditk.bank import (BankError, IOLog, IsolationResult, ObserverBank, read_io_log,
                        read_training_dir)
from fditk.codegen import CodegenError
from fditk.design import ExcitationError, ExcitationResult, design_excitation
from fditk.diagnosis import Diagnosis, DiagnosisResult, FittedEffect, diagnose_logs
from fditk.errors import (DetectionError, DiagnosisError, FditkError, FditkWarning,
                          NominalDataWarning, OutputExistsError, ResidualInputError,
                          SimulationError)
from fditk.fdi import (DetectionResult, Event, FaultDetector, IsolationLogic, Thresholds,
                       calibrate_thresholds, detect_log, isolability_analysis, isolation_matrix,
                       structural_analysis)
from fditk.fmu import FMUError, cosimulate, export_plant, export_robot_fmu
from fditk.io import LogFormatError, RobotLog, read_robot_log, write_csv, write_json
from fditk.model import (EFFECTS, ROBOTS, ActuatorGain, Armature, CoulombFriction, Domain,
                         Effect, EffectError, Param, LinkInertia, ModelFileError, Payload, Robot,
                         RobotModelError, SimulationResult, StribeckFriction, SymbolicDynamics,
                         TorqueBias, ViscousFriction, load_model, load_robot, lock_missing,
                         make_effect, register_effect, save_model, simulate)
from fditk.residuals import (ForceSensorResidual, MomentumResidual, OnlineResidual,
                             ResidualResult, scan, scan_columns)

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
