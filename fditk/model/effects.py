"""Physical effects added to the rigid-body model (friction, armature, payload, actuators).

An effect contributes, as CasADi expressions of the joint state, a term to the
generalized momentum ``p`` and a term to the generalized force acting on the
joints:

    p = M(q) dq + sum(p_e),     dp/dt = tau + sum(f_e) - beta(q, dq) + tau_ext

Each effect is linear in a few *linear coordinates* (``linear_names``), from
which the diagnosis builds its regressors by differentiation; ``from_linear``
turns fitted coordinates back into the effect's interface parameters.

Every effect class carries its own rules (as scikit-learn estimators declare
``_parameter_constraints``): ``parameters`` (unit, :class:`Domain`, default,
null value of each), ``main_parameter`` (what a diagnosis reports as the size and
``--add EFFECT@JOINT=VALUE`` sets), ``std_from_linear`` (how its uncertainty is
reported), ``confusions`` (what it can be mistaken for, and when), ``priority``,
``acts_on`` and ``refines``.  The diagnosis, the model-file loader and
:func:`register_effect` read these; nobody keeps a second table.

==================  =====================  ============================================
effect              parameters             meaning
==================  =====================  ============================================
viscous_friction    fv [N m s/rad] >= 0    tau_f = -fv dq
coulomb_friction    fc [N m] >= 0,         tau_f = -fc tanh(dq / v_scale); v_scale (the
                    v_scale [rad/s] > 0    transition velocity) estimated by a diagnosis
stribeck_friction   fs >= fc >= 0, vs > 0  tau_f = -(fc + (fs - fc) exp(-(dq/vs)^2)) tanh(dq/v_scale)
armature            inertia [kg m^2] >= 0  p += inertia dq (fitted up to 10 max_t M_jj)
payload             mass [kg] > 0, com [m] a body on the last link (10 inertial parameters, PSD)
torque_bias         bias [N m]             tau_applied = tau_cmd + bias
actuator_gain       gain [-] in (0, 10]    tau_applied = gain tau_cmd (estimated in [0.5, 1.5])
==================  =====================  ============================================

Users can add their own effect class with :func:`register_effect`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import EffectError
from fditk.model.effect_base import (
    ANY,
    MOVES,
    NEVER_REVERSES,
    STEADY_TORQUE,
    TORQUE_VARIES,
    V_SCALE,
    Confusion,
    Domain,
    Effect,
    Param,
    _idx,
    _unit,
)
from fditk.model.effects_inertial import LinkInertia, Payload

__all__ = ["Effect", "ViscousFriction", "CoulombFriction", "StribeckFriction", "Armature",
           "Payload", "TorqueBias", "ActuatorGain", "LinkInertia", "EFFECTS", "register_effect",
           "make_effect", "EffectError", "Domain", "Param", "Confusion", "NEVER_REVERSES",
           "STEADY_TORQUE", "V_SCALE", "MOVES", "TORQUE_VARIES"]

#: Plausible band of an estimated actuator gain (a diagnosis never saves one outside it).
GAIN_BAND = (0.5, 1.5)

_FRICTION = ("friction must oppose the motion (tau_f = -{k} ...); use a non-negative value, "
             "and if a fit gave a negative one check the sign convention of the log's torques "
             "(tau = commanded/applied)")


class ViscousFriction(Effect):
    """Viscous friction ``tau_f = -fv * dq`` (``fv`` in N m s/rad)."""

    name = "viscous_friction"
    title = "viscous friction"
    parameters = {"fv": Param("N m s/rad", Domain(0.0, why=_FRICTION), null=0.0)}
    main_parameter = "fv"
    linear_names = ("fv",)
    priority = 1

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, -theta[0] * dyn.dq[_idx(dyn, joint)])


_VSCALE = Param("rad/s", Domain(0.0, low_open=True), default=V_SCALE)
#: Transition velocities of Coulomb friction a diagnosis profiles [rad/s]: from a sharp
#: sign (2 mrad/s, below any encoder-derived velocity's resolution at 1 kHz) to a soft
#: sigmoid (0.5 rad/s, beyond which tanh(dq/v_scale) is viscous friction within the
#: velocities robots reach); the estimate stays within these.
V_SCALE_GRID = tuple(float(x) for x in np.geomspace(0.002, 0.5, 13))
_REVERSE = "reverse the joint"
_VARY = "vary the joint's load (torque) more"


class CoulombFriction(Effect):
    """Coulomb friction ``tau_f = -fc * tanh(dq / v_scale)`` (``fc`` N m, ``v_scale`` rad/s)."""

    name = "coulomb_friction"
    title = "Coulomb friction"
    parameters = {"fc": Param("N m", Domain(0.0, why=_FRICTION), null=0.0),
                  "v_scale": _VSCALE}
    main_parameter = "fc"
    linear_names = ("fc",)
    priority = 0
    shape = {"v_scale": V_SCALE_GRID}
    confusions = (Confusion("torque_bias", NEVER_REVERSES, _REVERSE),
                  Confusion("actuator_gain", NEVER_REVERSES + " and " + STEADY_TORQUE,
                            _REVERSE))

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

    ``fc`` Coulomb level [N m], ``fs`` static (breakaway) level [N m], ``fs >= fc >= 0``;
    ``vs`` Stribeck velocity [rad/s]; linear in (fc, fs) for a given ``vs``.
    """

    name = "stribeck_friction"
    title = "Stribeck friction"
    parameters = {"fc": Param("N m", Domain(0.0, why=_FRICTION), null=0.0),
                  "fs": Param("N m", Domain(0.0, why=_FRICTION)),
                  "vs": Param("rad/s", Domain(0.0, low_open=True), null=0.1),
                  "v_scale": Param("rad/s", Domain(0.0, low_open=True), default=V_SCALE,
                                   reported=False)}
    main_parameter = "fc"
    linear_names = ("fc", "dfs")
    priority = 2
    refines = "coulomb_friction"
    grid = {"vs": tuple(float(x) for x in np.geomspace(0.02, 1.0, 9))}

    def problems(self):
        out = super().problems()
        fc, fs = self.values["fc"], self.values["fs"]
        if not out and fs < fc:
            out.append(f"fs = {fs:g} < fc = {fc:g}, but the static (breakaway) level fs must "
                       "be at least the Coulomb level fc (valid range fs >= fc)")
        return out

    @classmethod
    def from_main(cls, joint, value=None):
        fc = 0.0 if value is None else float(value)
        return cls(joint, fc=fc, fs=fc, vs=cls.parameters["vs"].null)

    def terms(self, dyn, values):
        return self.linear_terms(dyn, self.joint, self.to_linear(values), values["vs"],
                                 values["v_scale"])

    # linear coordinates (fc, fs - fc): both >= 0 is the whole domain, as bounds
    def to_linear(self, values):
        return [values["fc"], values["fs"] - values["fc"]]

    @classmethod
    def linear_bounds(cls, **fixed):
        return np.zeros(2), np.full(2, np.inf)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        fc, dfs = float(theta[0]), float(theta[1])
        return cls(joint, fc=fc, fs=fc + dfs, **fixed)

    @classmethod
    def std_from_linear(cls, theta, sd):
        return {"fc": float(sd[0]), "fs": float(np.hypot(sd[0], sd[1]))}

    @classmethod
    def linear_terms(cls, dyn, joint, theta, vs=0.1, v_scale=V_SCALE):
        """``theta = (fc, fs - fc)``: ``-(fc + (fs - fc) exp(-(dq/vs)^2)) tanh(dq/v_scale)``."""
        i = _idx(dyn, joint)
        E = ca.exp(-(dyn.dq[i] / vs) ** 2)
        sgn = ca.tanh(dyn.dq[i] / v_scale)
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, -(theta[0] + theta[1] * E) * sgn)


class Armature(Effect):
    """Reflected rotor inertia ``inertia`` [kg m²]: adds ``inertia * dq`` to the momentum."""

    name = "armature"
    title = "armature (rotor inertia)"
    parameters = {"inertia": Param("kg m^2", Domain(
        0.0, 100.0, why="a reflected rotor inertia is not negative",
        why_high="the unit is kg m^2 (reflected rotor inertia, gear ratio squared times rotor "
                 "inertia)"), null=0.0)}
    main_parameter = "inertia"
    linear_names = ("inertia",)
    priority = 4
    #: largest plausible reflected rotor inertia over the joint's own (link-side) inertia
    INERTIA_RATIO = 10.0

    @classmethod
    def data_band(cls, robot, joint, q):
        """Plausible band ``[0, 10 max_t M_jj(q_t)]`` of the armature a diagnosis estimates.

        The reflected rotor inertia ``N^2 J_rotor`` adds to the joint's diagonal inertia
        ``M_jj(q)``.  Drives are sized so that the motor accelerates the link, not mostly
        itself: the load-to-reflected-rotor inertia ratio of servo drives is kept near
        1:1 to 10:1, and robot joints with high-ratio harmonic drives (wrists) reach a
        reflected rotor inertia of a few times the link's.  A rotor inertia more than ten
        times the largest ``M_jj`` the joint has along the log would spend over 90 % of
        every torque accelerating the motor itself: not a drive anyone builds, and a fit
        needing it only compensates something else (a torque that does not reach the
        joint: a broken actuator or a wrong column).  A joint that hardly carries inertia
        (a last wrist joint) is judged on a tenth of the largest ``M_jj`` of the robot,
        as its torque floor is.  Outside the band the fit is a finding, never an effect.
        """
        import pinocchio as pin

        model = robot.model
        data = model.createData()
        q = np.asarray(q, float)
        qs = robot.configuration(q[::max(1, len(q) // 200)])   # 200 states suffice
        diag = np.array([np.diag(pin.crba(model, data, qi)) for qi in qs])
        top = diag.max(axis=0)
        j = model.joints[robot.joint_index(joint) + 1].idx_v
        ref = max(float(top[j]), 0.1 * float(top.max()))
        hi = cls.INERTIA_RATIO * ref
        why = (f"a reflected rotor inertia of {{v:.3g}} kg m^2 on {joint} would be more than "
               f"{cls.INERTIA_RATIO:g} times the inertia it drives ({ref:.3g} kg m^2: the "
               f"joint's own, at most {top[j]:.3g} along the log, or a tenth of the robot's "
               "largest): no drive is built so; the fit only compensates a torque that does "
               "not reach the joint (a broken actuator or a wrong tau column)")
        return np.array([0.0]), np.array([hi]), why

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        return _unit(dyn, joint, theta[0] * dyn.dq[_idx(dyn, joint)]), ca.SX.zeros(dyn.nv)


class TorqueBias(Effect):
    """Constant torque offset: ``tau_applied = tau_cmd + bias`` (N m)."""

    name = "torque_bias"
    title = "a torque bias"
    parameters = {"bias": Param("N m", null=0.0)}
    main_parameter = "bias"
    linear_names = ("bias",)
    priority = 3
    excited_by = ()
    confusions = (Confusion("coulomb_friction", NEVER_REVERSES, _REVERSE),
                  Confusion("actuator_gain", STEADY_TORQUE, _VARY))

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, theta[0] + 0 * dyn.q[0])


class ActuatorGain(Effect):
    """Torque gain error: ``tau_applied = gain * tau_cmd`` (1 = nominal, within (0, 10])."""

    name = "actuator_gain"
    title = "an actuator gain error"
    parameters = {"gain": Param("-", Domain(
        0.0, 10.0, low_open=True, why_high="gain is applied over commanded torque (1 = nominal)",
        band=GAIN_BAND,
        why_band="the actuator on {joint} would deliver {pct:.3g} % of the commanded torque: "
                 "a broken actuator or a wrong tau column (units, sign, another signal), "
                 "not a model effect; check the log's torque column"),
        default=1.0, null=1.0)}
    main_parameter = "gain"
    linear_names = ("gain_error",)
    priority = 5
    excited_by = (TORQUE_VARIES,)
    confusions = (Confusion("torque_bias", STEADY_TORQUE, _VARY),
                  Confusion("coulomb_friction", NEVER_REVERSES + " and " + STEADY_TORQUE,
                            _VARY))

    def to_linear(self, values):
        return [values["gain"] - 1.0]

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        return ca.SX.zeros(dyn.nv), _unit(dyn, joint, theta[0] * dyn.tau[_idx(dyn, joint)])

    @classmethod
    def linear_bounds(cls, **fixed):
        lo, hi = cls.parameters["gain"].domain.band
        return np.array([lo - 1.0]), np.array([hi - 1.0])

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        return cls(joint, gain=1.0 + float(theta[0]))

    @classmethod
    def std_from_linear(cls, theta, sd):
        return {"gain": float(sd[0])}


#: Effect classes by their interface name.
EFFECTS = {cls.name: cls for cls in (ViscousFriction, CoulombFriction, StribeckFriction,
                                     Armature, Payload, TorqueBias, ActuatorGain, LinkInertia)}


def register_effect(effect, param_names=None, force=None, momentum=None, units=None, *,
                    domains=None, main_parameter=None):
    """Register a user-defined effect: a declared :class:`Effect` subclass, or a per-joint
    effect linear in its parameters built from callables.

    A class declares what the built-in effects declare: ``name`` (the interface
    name, unique), ``parameters`` (name -> :class:`Param` with unit, :class:`Domain`
    and null value), ``main_parameter`` (one of them: the size a diagnosis reports,
    what ``--add NAME@JOINT=VALUE`` sets), ``linear_names`` and the classmethod
    ``linear_terms(dyn, joint, theta)`` returning ``(p_extra, f_extra)`` (SX, nv).
    Optional: ``title``, ``confusions``, ``priority``, ``acts_on``, ``from_linear`` /
    ``to_linear`` (when the linear coordinates are not the parameters),
    ``std_from_linear``.  The diagnosis fits it, model files save it and loading
    checks its values against the domains.

    Parameters
    ----------
    effect : type or str
        An :class:`Effect` subclass, or the interface name of an effect built from
        ``force`` / ``momentum`` (e.g. ``"position_ripple"``).
    param_names : sequence of str
        With a name: the parameters (also its linear coordinates).
    force : callable, optional
        ``force(q_i, dq_i, tau_i, q, dq, params) -> SX`` scalar generalized force on
        the joint (``params`` a list of SX/float in ``param_names`` order).
    momentum : callable, optional
        Same signature, a momentum term (e.g. a rotor inertia).
    units : dict, optional
        Unit of each parameter.
    domains : dict, optional
        :class:`Domain` of each parameter (default: any finite value).
    main_parameter : str, optional
        Default: the first parameter.

    Returns
    -------
    type
        The registered :class:`Effect` subclass (also in :data:`EFFECTS`).

    Examples
    --------
    >>> class Ripple(Effect):
    ...     name = "ripple"
    ...     parameters = {"a": Param("N m", Domain(0.0, 5.0), null=0.0)}
    ...     main_parameter = "a"
    ...     linear_names = ("a",)
    ...     @classmethod
    ...     def linear_terms(cls, dyn, joint, theta, **fixed):
    ...         i = dyn.robot.joint_index(joint)
    ...         f = ca.SX.zeros(dyn.nv)
    ...         f[i] = theta[0] * ca.sin(6 * dyn.q[i])
    ...         return ca.SX.zeros(dyn.nv), f
    >>> register_effect(Ripple)
    >>> register_effect("ripple2", ["a"], force=lambda qi, dqi, ti, q, dq, p: p[0] * ca.sin(6 * qi))
    """
    if isinstance(effect, type):
        return _register_class(effect)
    name = effect
    if name in EFFECTS:
        raise EffectError(f"an effect named {name!r} exists already")
    if force is None and momentum is None:
        raise EffectError("register_effect needs force=, momentum= or both")
    units, domains = dict(units or {}), dict(domains or {})

    def linear_terms(cls, dyn, joint, theta, **fixed):
        i = _idx(dyn, joint)
        args = (dyn.q[i], dyn.dq[i], dyn.tau[i], dyn.q, dyn.dq, list(theta))
        pe = _unit(dyn, joint, momentum(*args)) if momentum else ca.SX.zeros(dyn.nv)
        fe = _unit(dyn, joint, force(*args)) if force else ca.SX.zeros(dyn.nv)
        return pe, fe

    params = {k: Param(units.get(k, ""), domains.get(k, ANY), null=0.0) for k in param_names}
    cls = type(name, (Effect,), {
        "name": name, "title": name, "parameters": params, "linear_names": tuple(param_names),
        "main_parameter": main_parameter or tuple(param_names)[0],
        "linear_terms": classmethod(linear_terms)})
    return _register_class(cls)


def _register_class(cls):
    """Check an effect class's declarations, then add it to :data:`EFFECTS`."""
    where = f"register_effect({cls.__name__})"
    if not issubclass(cls, Effect) or cls is Effect:
        raise EffectError(f"{where}: an effect class must subclass fditk.Effect")
    if not isinstance(cls.name, str) or not cls.name.isidentifier() or cls.name == "effect":
        raise EffectError(f"{where}: name must be an identifier (the interface name), got "
                          f"{cls.name!r}")
    if cls.name in EFFECTS:
        raise EffectError(f"an effect named {cls.name!r} exists already")
    if not cls.parameters or not all(isinstance(p, Param) for p in cls.parameters.values()):
        raise EffectError(f"{where}: parameters must map each parameter name to a Param(unit, "
                          "Domain(...), null=...)")
    if cls.main_parameter not in cls.parameters:
        raise EffectError(f"{where}: main_parameter must be one of {list(cls.parameters)}, got "
                          f"{cls.main_parameter!r}")
    if not cls.linear_names:
        raise EffectError(f"{where}: linear_names must name the linear coordinates")
    if getattr(cls.linear_terms, "__func__", None) is Effect.linear_terms.__func__:
        raise EffectError(f"{where}: implement the classmethod linear_terms(dyn, joint, theta)")
    if cls.acts_on not in ("joint", "supports", "robot") or \
            (cls.acts_on == "robot") == bool(cls.per_joint):
        raise EffectError(f"{where}: acts_on must be 'joint' or 'supports' (per_joint = True) "
                          f"or 'robot' (per_joint = False), got {cls.acts_on!r}")
    if not all(isinstance(c, Confusion) for c in cls.confusions):
        raise EffectError(f"{where}: confusions must be Confusion(other, when, fix) entries")
    EFFECTS[cls.name] = cls
    return cls


def make_effect(name, joint=None, **values) -> Effect:
    """An effect by interface name, e.g. ``make_effect("viscous_friction", "j1", fv=0.3)``."""
    if name not in EFFECTS:
        raise EffectError(f"unknown effect {name!r}; known effects are {sorted(EFFECTS)}")
    try:
        return EFFECTS[name](joint, **values)
    except TypeError as exc:
        raise EffectError(str(exc)) from None
