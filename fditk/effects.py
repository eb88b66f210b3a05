"""Physical effects added to the rigid-body model (friction, armature, actuator effects).

An effect contributes, as CasADi expressions of the joint state, a term to the
generalized momentum ``p`` and a term to the generalized force acting on the
joints:

    p = M(q) dq + sum(p_e),     dp/dt = tau + sum(f_e) - beta(q, dq) + tau_ext

Every effect here is linear in its parameters, so the diagnosis can get its
regressor by differentiating with respect to them.
"""
from __future__ import annotations

import casadi as ca

__all__ = ["Effect", "ViscousFriction", "CoulombFriction", "Armature", "TorqueBias",
           "ActuatorGain", "EFFECTS"]


class Effect:
    """Base class of a physical effect on one joint.

    Subclasses set ``name``, ``param_names`` and ``units`` and implement
    :meth:`terms`.

    Parameters
    ----------
    joint : str
        Joint name as in the URDF.
    **values : float
        Parameter values, by the names in ``param_names``.
    """

    name = "effect"
    param_names: tuple = ()
    units: dict = {}
    defaults: dict = {}

    def __init__(self, joint, **values):
        unknown = set(values) - set(self.param_names)
        if unknown:
            raise TypeError(f"{self.name}: unknown parameter(s) {sorted(unknown)}; "
                            f"parameters are {list(self.param_names)}")
        self.joint = joint
        self.values = dict(self.defaults)
        self.values.update({k: float(v) for k, v in values.items()})
        missing = [p for p in self.param_names if p not in self.values]
        if missing:
            raise TypeError(f"{self.name}@{joint}: missing parameter(s) {missing}")

    @property
    def label(self) -> str:
        return f"{self.name}@{self.joint}"

    def check(self, robot):
        """Raise a clear error if the effect does not fit the robot."""
        robot.joint_index(self.joint)

    def terms(self, dyn, values):
        """``(p_extra, f_extra)`` as SX (nv, 1) for :class:`~fditk.dynamics.SymbolicDynamics`."""
        raise NotImplementedError

    def _unit(self, dyn, expr):
        i = dyn.robot.joint_index(self.joint)
        e = ca.SX.zeros(dyn.nv)
        e[i] = expr
        return e, i

    def __repr__(self):
        vals = ", ".join(f"{k}={v!r}" for k, v in self.values.items())
        return f"{type(self).__name__}({self.joint!r}, {vals})"


class ViscousFriction(Effect):
    """Viscous friction ``tau_f = -fv * dq`` (``fv`` in N m s/rad)."""

    name = "viscous_friction"
    param_names = ("fv",)
    units = {"fv": "N m s/rad"}

    def terms(self, dyn, values):
        i = dyn.robot.joint_index(self.joint)
        f, _ = self._unit(dyn, -values["fv"] * dyn.dq[i])
        return ca.SX.zeros(dyn.nv), f


class CoulombFriction(Effect):
    """Coulomb friction ``tau_f = -fc * tanh(dq / v_scale)`` (``fc`` in N m; ``v_scale`` rad/s)."""

    name = "coulomb_friction"
    param_names = ("fc", "v_scale")
    units = {"fc": "N m", "v_scale": "rad/s"}
    defaults = {"v_scale": 0.01}

    def terms(self, dyn, values):
        i = dyn.robot.joint_index(self.joint)
        f, _ = self._unit(dyn, -values["fc"] * ca.tanh(dyn.dq[i] / values["v_scale"]))
        return ca.SX.zeros(dyn.nv), f


class Armature(Effect):
    """Reflected rotor inertia ``inertia`` [kg m²]: adds ``inertia * dq`` to the momentum."""

    name = "armature"
    param_names = ("inertia",)
    units = {"inertia": "kg m^2"}

    def terms(self, dyn, values):
        i = dyn.robot.joint_index(self.joint)
        p, _ = self._unit(dyn, values["inertia"] * dyn.dq[i])
        return p, ca.SX.zeros(dyn.nv)


class TorqueBias(Effect):
    """Constant torque offset: ``tau_applied = tau_cmd + bias`` (N m)."""

    name = "torque_bias"
    param_names = ("bias",)
    units = {"bias": "N m"}

    def terms(self, dyn, values):
        f, _ = self._unit(dyn, values["bias"] + 0 * dyn.dq[0])
        return ca.SX.zeros(dyn.nv), f


class ActuatorGain(Effect):
    """Torque gain error: ``tau_applied = gain * tau_cmd`` (1 = nominal)."""

    name = "actuator_gain"
    param_names = ("gain",)
    units = {"gain": "-"}
    defaults = {"gain": 1.0}

    def terms(self, dyn, values):
        i = dyn.robot.joint_index(self.joint)
        f, _ = self._unit(dyn, (values["gain"] - 1.0) * dyn.tau[i])
        return ca.SX.zeros(dyn.nv), f


#: Effect classes by their interface name.
EFFECTS = {cls.name: cls for cls in
           (ViscousFriction, CoulombFriction, Armature, TorqueBias, ActuatorGain)}
