"""fditk: model-based fault detection, isolation and model-discrepancy diagnosis of robots.

Quick start::

    import fditk
    robot = fditk.load_robot("panda")                 # 7-joint arm, fingers locked
    log = fditk.read_robot_log("log.csv", robot.joint_names)
    gen = fditk.MomentumResidual(robot, gain=50.0)    # built once (generated C)
    r = gen.run(log.t, log.q, log.dq, log.tau)        # (n_samples, 7), N m
"""
from .bank import BankError, IOLog, ObserverBank, read_io_log, read_training_dir
from .codegen import CodegenError
from .dynamics import SymbolicDynamics
from .effects import (EFFECTS, ActuatorGain, Armature, CoulombFriction, Effect, EffectError,
                      LinkInertia, Payload, StribeckFriction, TorqueBias, ViscousFriction,
                      make_effect,
                      register_effect)
from .diagnosis import Diagnosis, FittedEffect
from .io import LogFormatError, RobotLog, read_robot_log, write_csv
from .modelfile import ModelFileError, load_model, save_model
from .residuals import MomentumResidual, OnlineResidual, ResidualResult, scan
from .robots import ROBOTS, Robot, RobotModelError, load_robot, lock_missing
from .simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "BankError", "IOLog", "ObserverBank", "read_io_log", "read_training_dir",
    "ActuatorGain", "Armature", "CodegenError", "CoulombFriction", "EFFECTS", "Effect",
    "EffectError", "Payload", "StribeckFriction", "make_effect", "register_effect",
    "Diagnosis", "FittedEffect", "ModelFileError", "load_model", "save_model", "LinkInertia",
    "LogFormatError", "MomentumResidual", "OnlineResidual", "ROBOTS", "ResidualResult", "Robot",
    "RobotLog", "RobotModelError", "SimulationResult", "SymbolicDynamics", "TorqueBias",
    "ViscousFriction", "load_robot", "lock_missing", "read_robot_log", "scan", "simulate",
    "write_csv",
]
