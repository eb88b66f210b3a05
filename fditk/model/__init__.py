"""The robot model: robots, physical effects, CasADi dynamics, contact points, plants,
trajectories, model files and simulation."""
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.effects import (
                                 EFFECTS,
                                 Confusion,
                                 Domain,
                                 Param,
                                 ActuatorGain,
                                 Armature,
                                 CoulombFriction,
                                 Effect,
                                 EffectError,
                                 LinkInertia,
                                 Payload,
                                 StribeckFriction,
                                 TorqueBias,
                                 ViscousFriction,
                                 make_effect,
                                 register_effect,
)
from fditk.model.modelfile import ModelFileError, load_model, save_model
from fditk.model.robots import ROBOTS, Robot, RobotModelError, load_robot, lock_missing
from fditk.model.simulate import SimulationResult, simulate

__all__ = ["SymbolicDynamics", "EFFECTS", "Confusion", "Domain", "Param", "ActuatorGain",
           "Armature", "CoulombFriction", "Effect",
           "EffectError", "LinkInertia", "Payload", "StribeckFriction", "TorqueBias",
           "ViscousFriction", "make_effect", "register_effect", "ModelFileError", "load_model",
           "save_model", "ROBOTS", "Robot", "RobotModelError", "load_robot", "lock_missing",
           "SimulationResult", "simulate"]
