"""Physical effects added to the rigid-body model (friction, armature, payload, actuators).

An effect contributes, as CasADi expressions of the joint state, a term to the
generalized momentum ``p`` and a term to the generalized force acting on the
joints:

    p = M(q) dq + sum(p_e),     dp/dt = tau + sum(f_e) - beta(q, dq) + tau_ext

Each effect is linear in a few *linear coordinates* (``linear_names``), from
which the diagnosis builds its regressors by differentiation; ``from_linear``
turns fitted coordinates back into the effect's interface parameters.

Interface names (used by the CLI, JSON and model files):

==================  =====================  ============================================
effect              parameters             meaning
==================  =====================  ============================================
viscous_friction    fv [N m s/rad]         tau_f = -fv dq
coulomb_friction    fc [N m]               tau_f = -fc tanh(dq / v_scale), v_scale 0.01 rad/s
stribeck_friction   fc, fs [N m], vs       tau_f = -(fc + (fs - fc) exp(-(dq/vs)^2)) tanh(dq/v_scale)
armature            inertia [kg m^2]       reflected rotor inertia, p += inertia dq
payload             mass [kg], com [m]     point-mass payload at com in the last link's frame
torque_bias         bias [N m]             tau_applied = tau_cmd + bias
actuator_gain       gain [-]               tau_applied = gain tau_cmd
==================  =====================  ============================================

Users can add their own per-joint effect with :func:`register_effect`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import EffectError

__all__ = ["Effect", "ViscousFriction", "CoulombFriction", "StribeckFriction", "Armature",
           "Payload", "TorqueBias", "ActuatorGain", "LinkInertia", "EFFECTS", "register_effect",
           "make_effect", "EffectError"]

#: Velocity scale of the smooth sign used by Coulomb and Stribeck friction [rad/s].
V_SCALE = 0.01



class Effect:
    """Base class of a physical effect.

    Subclasses set ``name``, ``param_names``, ``units`` and ``linear_names`` and
    implement :meth:`terms`, :meth:`linear_terms` and :meth:`from_linear`.

    Parameters
    ----------
    joint : str or None
        Joint name as in the URDF (None for whole-robot effects such as payload).
    **values : float
        Parameter values, by the names in ``param_names``.
    """

    name = "effect"
    param_names: tuple = ()
    units: dict = {}
    defaults: dict = {}
    linear_names: tuple = ()
    per_joint = True

    def __init__(self, joint=None, **values):
        unknown = set(values) - set(self.param_names)
        if unknown:
            raise TypeError(f"{self.name}: unknown parameter(s) {sorted(unknown)}; "
                            f"parameters are {list(self.param_names)}")
        if self.per_joint and joint is None:
            raise TypeError(f"{self.name} needs a joint")
        self.joint = joint
        self.values = dict(self.defaults)
        for k, v in values.items():
            self.values[k] = v if isinstance(v, (list, tuple, np.ndarray)) else float(v)
        missing = [p for p in self.param_names if p not in self.values]
        if missing:
            raise TypeError(f"{self.name}@{joint}: missing parameter(s) {missing}")

    @property
    def label(self) -> str:
        return f"{self.name}@{self.joint}" if self.per_joint else self.name

    @property
    def joints(self) -> list:
        return [self.joint] if self.per_joint else []

    def check(self, robot):
        """Raise a clear error if the effect does not fit the robot."""
        if self.per_joint:
            robot.joint_index(self.joint)

    def terms(self, dyn, values):
        """``(p_extra, f_extra)`` as SX (nv, 1) for :class:`~fditk.dynamics.SymbolicDynamics`."""
        return self.linear_terms(dyn, self.joint, self.to_linear(values))

    # -- linear parametrization (used by the diagnosis)
    def to_linear(self, values) -> list:
        """Linear coordinates of the given interface values."""
        return [values[k] for k in self.linear_names]

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        """``(p_extra, f_extra)`` for linear coordinates ``theta`` (SX or floats)."""
        raise NotImplementedError

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        """An instance from fitted linear coordinates."""
        return cls(joint, **dict(zip(cls.linear_names, map(float, theta))), **fixed)

    def public_parameters(self) -> dict:
        """Parameters for JSON and model files (numbers, or lists for vectors)."""
        out = {}
        for k in self.param_names:
            v = self.values[k]
            out[k] = [float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(v)
        return out

    def __repr__(self):
        vals = ", ".join(f"{k}={v!r}" for k, v in self.public_parameters().items())
        j = f"{self.joint!r}, " if self.per_joint else ""
        return f"{type(self).__name__}({j}{vals})"


def _unit(dyn, joint, expr):
    e = ca.SX.zeros(dyn.nv)
    e[dyn.robot.joint_index(joint)] = expr
    return e


def _idx(dyn, joint):
    return dyn.robot.joint_index(joint)


class ViscousFriction(Effect):
    """Viscous friction ``tau_f = -fv * dq`` (``fv`` in N m s/rad)."""

    name = "viscous_friction"
    param_names = ("fv",)
    units = {"fv": "N m s/rad"}
    linear_names = ("fv",)

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, -theta[0] * dyn.dq[_idx(dyn, joint)])


class CoulombFriction(Effect):
    """Coulomb friction ``tau_f = -fc * tanh(dq / v_scale)`` (``fc`` N m, ``v_scale`` rad/s)."""

    name = "coulomb_friction"
    param_names = ("fc", "v_scale")
    units = {"fc": "N m", "v_scale": "rad/s"}
    defaults = {"v_scale": V_SCALE}
    linear_names = ("fc",)

    def terms(self, dyn, values):
        i = _idx(dyn, self.joint)
        return ca.SX.zeros(dyn.nv), _unit(dyn, self.joint, -values["fc"] * ca.tanh(
            dyn.dq[i] / values["v_scale"]))

    @classmethod
    def linear_terms(cls, dyn, joint, theta, v_scale=V_SCALE):
        i = _idx(dyn, joint)
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, -theta[0] * ca.tanh(dyn.dq[i] / v_scale))


class StribeckFriction(Effect):
    """Stribeck friction ``-(fc + (fs - fc) exp(-(dq/vs)^2)) tanh(dq / v_scale)``.

    ``fc`` Coulomb level [N m], ``fs`` static (breakaway) level [N m], ``vs``
    Stribeck velocity [rad/s]; linear in (fc, fs) for a given ``vs``.
    """

    name = "stribeck_friction"
    param_names = ("fc", "fs", "vs", "v_scale")
    units = {"fc": "N m", "fs": "N m", "vs": "rad/s", "v_scale": "rad/s"}
    defaults = {"v_scale": V_SCALE}
    linear_names = ("fc", "fs")

    def terms(self, dyn, values):
        return self.linear_terms(dyn, self.joint, [values["fc"], values["fs"]], values["vs"],
                                 values["v_scale"])

    @classmethod
    def linear_terms(cls, dyn, joint, theta, vs=0.1, v_scale=V_SCALE):
        i = _idx(dyn, joint)
        E = ca.exp(-(dyn.dq[i] / vs) ** 2)
        sgn = ca.tanh(dyn.dq[i] / v_scale)
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, -(theta[0] * (1 - E) + theta[1] * E) * sgn)


class Armature(Effect):
    """Reflected rotor inertia ``inertia`` [kg m²]: adds ``inertia * dq`` to the momentum."""

    name = "armature"
    param_names = ("inertia",)
    units = {"inertia": "kg m^2"}
    linear_names = ("inertia",)

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        return _unit(dyn, joint, theta[0] * dyn.dq[_idx(dyn, joint)]), ca.SX.zeros(dyn.nv)


class TorqueBias(Effect):
    """Constant torque offset: ``tau_applied = tau_cmd + bias`` (N m)."""

    name = "torque_bias"
    param_names = ("bias",)
    units = {"bias": "N m"}
    linear_names = ("bias",)

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, theta[0] + 0 * dyn.q[0])


class ActuatorGain(Effect):
    """Torque gain error: ``tau_applied = gain * tau_cmd`` (1 = nominal)."""

    name = "actuator_gain"
    param_names = ("gain",)
    units = {"gain": "-"}
    defaults = {"gain": 1.0}
    linear_names = ("gain_error",)

    def to_linear(self, values):
        return [values["gain"] - 1.0]

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, theta[0] * dyn.tau[_idx(dyn, joint)])

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        return cls(joint, gain=1.0 + float(theta[0]))


class Payload(Effect):
    """A payload (point mass, optionally with inertia) carried by the last link.

    Parameters
    ----------
    mass : float, kg
        Negative when the model carries more than the robot.
    com : (3,) sequence, m
        Centre of mass in the last link's (last joint's) frame.
    inertia : (6,) sequence, kg m², optional
        ``ixx, ixy, ixz, iyy, iyz, izz`` about the centre of mass, default 0.
    """

    name = "payload"
    param_names = ("mass", "com", "inertia")
    units = {"mass": "kg", "com": "m", "inertia": "kg m^2"}
    defaults = {"com": [0.0, 0.0, 0.0], "inertia": [0.0] * 6}
    linear_names = ("mass", "mx", "my", "mz")
    per_joint = False

    def __init__(self, joint=None, **values):
        super().__init__(None, **values)
        com = np.asarray(self.values["com"], float).reshape(-1)
        iner = np.asarray(self.values["inertia"], float).reshape(-1)
        if com.size != 3:
            raise EffectError(f"payload: com must have 3 values [x, y, z] m, got {com.size}")
        if iner.size != 6:
            raise EffectError("payload: inertia must have 6 values ixx, ixy, ixz, iyy, iyz, izz")
        self.values["com"], self.values["inertia"] = list(com), list(iner)

    def to_linear(self, values):
        m = values["mass"]
        return [m] + [m * c for c in values["com"]]

    def origin_inertia(self) -> list:
        """Inertia about the link frame's origin, ``ixx, ixy, ixz, iyy, iyz, izz`` (kg m²)."""
        m = self.values["mass"]
        c = np.asarray(self.values["com"], float)
        Ic = _sym3(self.values["inertia"])
        Io = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        return [Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]]

    def terms(self, dyn, values):
        return self.body_terms(dyn, self.to_linear(values), self.origin_inertia())

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        """Terms linear in (m, m c); the rotational inertia about the origin left at 0."""
        return cls.body_terms(dyn, theta, [0.0] * 6)

    @staticmethod
    def body_terms(dyn, theta, inertia_origin, joint_id=None):
        """Momentum and force of a body on the last link, linear in its dynamic parameters.

        ``theta = (m, m cx, m cy, m cz)``; ``inertia_origin`` the 6 entries of the
        rotational inertia about the frame origin.  With the body velocity ``(v, w)``
        of the last joint's frame, ``T = 1/2 m |v|² + v . (w x m c) + 1/2 w^T I_o w`` and
        ``V = -g . (m p + R m c)``.
        """
        m, h = theta[0], ca.vertcat(*theta[1:4])
        j = dyn.robot.model.njoints - 1 if joint_id is None else joint_id
        v, w, R, p = dyn._v[j], dyn._w[j], dyn._R[j], dyn._p[j]
        a = inertia_origin
        Io = ca.vertcat(ca.horzcat(a[0], a[1], a[2]), ca.horzcat(a[1], a[3], a[4]),
                        ca.horzcat(a[2], a[4], a[5]))
        T = 0.5 * m * ca.dot(v, v) + ca.dot(v, ca.cross(w, h)) + 0.5 * ca.dot(w, Io @ w)
        g = ca.DM(np.array(dyn.robot.model.gravity.linear))
        V = -ca.dot(g, m * p + R @ h)
        return ca.gradient(T, dyn.dq), ca.gradient(T, dyn.q) - ca.gradient(V, dyn.q)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        m = float(theta[0])
        com = [float(x) / m for x in theta[1:4]] if abs(m) > 1e-9 else [0.0, 0.0, 0.0]
        return cls(mass=m, com=com)


class LinkInertia(Effect):
    """A correction of the inertial parameters of the body moved by a joint.

    The 10 standard dynamic parameters of the body (all links rigidly attached
    to ``joint``), expressed in the joint's frame, change by

    Parameters
    ----------
    mass : float, kg
    first_moment : (3,) sequence, kg m
        Change of ``mass * com``.
    inertia : (6,) sequence, kg m²
        Change of the rotational inertia about the joint frame's origin
        (``ixx, ixy, ixz, iyy, iyz, izz``).

    Only some combinations (the base parameters) are identifiable from joint
    torques; the diagnosis reports what the log determines.
    """

    name = "link_inertia"
    param_names = ("mass", "first_moment", "inertia")
    units = {"mass": "kg", "first_moment": "kg m", "inertia": "kg m^2"}
    defaults = {"first_moment": [0.0] * 3, "inertia": [0.0] * 6}
    linear_names = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")

    def to_linear(self, values):
        return [values["mass"], *values["first_moment"], *values["inertia"]]

    @classmethod
    def linear_terms(cls, dyn, joint, theta):
        j = dyn.robot.joint_index(joint) + 1
        return Payload.body_terms(dyn, theta[:4], theta[4:10], joint_id=j)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        th = [float(x) for x in theta]
        return cls(joint, mass=th[0], first_moment=th[1:4], inertia=th[4:10])


def _sym3(a):
    ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in a)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


#: Effect classes by their interface name.
EFFECTS = {cls.name: cls for cls in (ViscousFriction, CoulombFriction, StribeckFriction,
                                     Armature, Payload, TorqueBias, ActuatorGain, LinkInertia)}


def register_effect(name, param_names, force=None, momentum=None, units=None):
    """Register a user-defined per-joint effect, linear in its parameters.

    Parameters
    ----------
    name : str
        Interface name (e.g. ``"position_ripple"``).
    param_names : sequence of str
    force : callable, optional
        ``force(q_i, dq_i, tau_i, q, dq, params) -> SX`` scalar generalized force on
        the joint (``params`` a list of SX/float in ``param_names`` order).
    momentum : callable, optional
        Same signature, a momentum term (e.g. a rotor inertia).
    units : dict, optional

    Returns
    -------
    type
        The new :class:`Effect` subclass (also in :data:`EFFECTS`).

    Examples
    --------
    >>> register_effect("ripple", ["a"], force=lambda qi, dqi, ti, q, dq, p: p[0] * ca.sin(6 * qi))
    """
    if name in EFFECTS:
        raise EffectError(f"an effect named {name!r} exists already")
    if force is None and momentum is None:
        raise EffectError("register_effect needs force=, momentum= or both")

    def linear_terms(cls, dyn, joint, theta):
        i = _idx(dyn, joint)
        args = (dyn.q[i], dyn.dq[i], dyn.tau[i], dyn.q, dyn.dq, list(theta))
        pe = _unit(dyn, joint, momentum(*args)) if momentum else ca.SX.zeros(dyn.nv)
        fe = _unit(dyn, joint, force(*args)) if force else ca.SX.zeros(dyn.nv)
        return pe, fe

    cls = type(name, (Effect,), {
        "name": name, "param_names": tuple(param_names), "linear_names": tuple(param_names),
        "units": dict(units or {}), "linear_terms": classmethod(linear_terms)})
    EFFECTS[name] = cls
    return cls


def make_effect(name, joint=None, **values) -> Effect:
    """An effect by interface name, e.g. ``make_effect("viscous_friction", "j1", fv=0.3)``."""
    if name not in EFFECTS:
        raise EffectError(f"unknown effect {name!r}; known effects are {sorted(EFFECTS)}")
    try:
        return EFFECTS[name](joint, **values)
    except TypeError as exc:
        raise EffectError(str(exc)) from None
