"""The base of physical effects: :class:`Effect` and the rules it declares
(:class:`Param`, :class:`Domain`, :class:`Confusion`).

Every effect class carries its own rules, as scikit-learn estimators declare
``_parameter_constraints``: its parameters with unit, domain and null value, its
main parameter, how its uncertainty is reported and what it can be confused with.
The concrete effects and the registry are in :mod:`fditk.model.effects`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from fditk.errors import EffectError

__all__ = ["Effect", "Domain", "Param", "Confusion", "ANY", "V_SCALE", "NEVER_REVERSES",
           "STEADY_TORQUE", "MOVES", "TORQUE_VARIES"]

#: Velocity scale of the smooth sign used by Coulomb and Stribeck friction [rad/s].
V_SCALE = 0.01

#: Conditions of a log under which two effects look alike (see :class:`Confusion`).
NEVER_REVERSES = "the joint never reverses"
STEADY_TORQUE = "the joint's torque hardly varies (e.g. a steady gravity load)"

#: What a log must show for an effect to be excited (see ``Effect.excited_by``): a joint it
#: acts on moves, or the torque of its joint varies.
MOVES = "moves"
TORQUE_VARIES = "torque_varies"


@dataclass(frozen=True)
class Domain:
    """The valid values of a parameter (each element of a vector parameter).

    Parameters
    ----------
    low, high : float
        Bounds (``-inf``/``inf``: none).
    low_open : bool
        ``low`` itself is excluded (``> low`` rather than ``>= low``).
    why : str
        Why values below ``low`` are wrong (``{k}`` is replaced by the parameter name).
    why_high : str
        Why values above ``high`` are implausible.
    band : (float, float), optional
        The plausible band a diagnosis may estimate the parameter in (narrower than the
        domain: an actuator gain of 0.02 is a valid model, but a diagnosis that needs it
        has found a broken actuator or a wrong torque column, a *finding*, not an effect
        to save).  The joint constrained estimate keeps the parameter inside it.
    why_band : str
        What an estimate outside ``band`` means (``{k}`` the parameter, ``{v}`` the value,
        ``{pct}`` the value in per cent, ``{joint}`` the joint).
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    why: str = ""
    why_high: str = ""
    band: tuple | None = None
    why_band: str = ""

    @property
    def fit_bounds(self) -> tuple:
        """``(low, high)`` a diagnosis estimate must respect: the band, else the domain."""
        return tuple(self.band) if self.band is not None else (self.low, self.high)

    def band_problem(self, k: str, v: float, joint=None) -> str | None:
        """None if ``v`` lies in the plausible band (or there is none), else the finding."""
        if self.band is None or (self.band[0] <= v <= self.band[1]):
            return None
        why = self.why_band.format(k=k, v=v, pct=100 * v, joint=joint) if self.why_band else ""
        return (f"{k} = {v:.3g} is outside the plausible band [{self.band[0]:g}, "
                f"{self.band[1]:g}]" + (f": {why}" if why else ""))

    def __str__(self) -> str:
        lo = "(" if self.low_open or self.low == -math.inf else "["
        hi = ")" if self.high == math.inf else "]"
        return f"{lo}{self.low:g}, {self.high:g}{hi}"

    def contains(self, v: float) -> bool:
        above = v > self.low if self.low_open else v >= self.low
        return bool(math.isfinite(v) and above and v <= self.high)

    def problem(self, k: str, v: float) -> str | None:
        """None if ``v`` is valid, else a message naming ``k``, ``v`` and the valid range."""
        if self.contains(v):
            return None
        if not math.isfinite(v):
            return f"{k} = {v} must be finite (valid range {self})"
        if v > self.high:
            why = f"; {self.why_high}" if self.why_high else ""
            return f"{k} = {v:g} is implausible (valid range {self}){why}"
        if self.low_open:
            why = f": {self.why.format(k=k)}" if self.why else ""
            return f"{k} = {v:g} must be > {self.low:g} (valid range {self}){why}"
        why = f", but {self.why.format(k=k)}" if self.why else ""
        return f"{k} = {v:g} < {self.low:g}{why} (valid range {self})"


ANY = Domain()


@dataclass(frozen=True)
class Param:
    """One interface parameter of an effect.

    Parameters
    ----------
    unit : str
    domain : Domain
    default : float or list, optional
        Used when a model file or constructor leaves the parameter out (None: required).
    null : float or list, optional
        The value meaning "no effect" (what ``--add EFFECT@JOINT`` without a value uses).
    size : int
        1 for a number, else the length of the vector.
    reported : bool
        Shown in a diagnosis's summary and report (False for fixed settings such as
        a smoothing scale, which a fit never changes).
    """

    unit: str
    domain: Domain = ANY
    default: object = None
    null: object = None
    size: int = 1
    reported: bool = True


@dataclass(frozen=True)
class Confusion:
    """Another effect this one looks like on some logs.

    Parameters
    ----------
    other : str
        The other effect's name.
    when : str
        The log condition under which their responses coincide.
    fix : str
        How to excite the joint to tell them apart.
    """

    other: str
    when: str
    fix: str


class Effect:
    """Base class of a physical effect.

    Subclasses set ``name``, ``parameters`` (name -> :class:`Param`),
    ``main_parameter`` and ``linear_names``, and implement :meth:`linear_terms`
    (and :meth:`from_linear` / :meth:`to_linear` when the linear coordinates are not
    the parameters themselves).  ``param_names``, ``units`` and ``defaults`` are
    derived from ``parameters``.

    Class attributes read by the diagnosis
    --------------------------------------
    title : str
        The effect in words ("Coulomb friction").
    confusions : tuple of Confusion
    priority : int
        When two effects fit a joint equally and the log cannot tell them apart, the
        lower priority (the more common physical explanation) is named.
    acts_on : {"joint", "supports", "robot"}
        The residual it changes: its joint, the joints supporting its body, or all.
    refines : str or None
        An effect it upgrades (Stribeck refines Coulomb); never reported as a confusion.
    grid : dict
        Non-linear parameters held fixed during the fit, with the values tried.
    shape : dict
        Non-linear shape parameters the diagnosis estimates (a profile over the values
        given, then refined between the best and its neighbours), e.g. Coulomb
        friction's transition velocity; unlike ``grid``, they do not make separate
        candidates and are not part of the candidate's label.
    excited_by : tuple of {MOVES, TORQUE_VARIES}
        What a log must show on the effect's joints for the diagnosis to fit it (besides a
        measured torque on each of them); otherwise nothing is claimed about it.

    Parameters
    ----------
    joint : str or None
        Joint name as in the URDF (None for whole-robot effects such as payload).
    **values : float
        Parameter values, by the names in ``param_names``.

    Raises
    ------
    EffectError
        A value outside its parameter's :class:`Domain` (every way a model is given,
        the constructor, ``--add``, model files and ``Robot.with_effects``, enforces them).
    """

    name = "effect"
    title = "an effect"
    parameters: dict = {}
    main_parameter: str | None = None
    linear_names: tuple = ()
    per_joint = True
    acts_on = "joint"
    confusions: tuple = ()
    priority = 100
    refines: str | None = None
    grid: dict = {}
    shape: dict = {}
    excited_by: tuple = (MOVES,)
    # derived from ``parameters`` (kept as attributes for readers of the old interface)
    param_names: tuple = ()
    units: dict = {}
    defaults: dict = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "parameters" not in cls.__dict__ and "param_names" in cls.__dict__:
            # an old-style class (param_names, units, defaults): any finite value is valid
            units, defaults = cls.__dict__.get("units", {}), cls.__dict__.get("defaults", {})
            cls.parameters = {k: Param(units.get(k, ""), default=defaults.get(k))
                              for k in cls.__dict__["param_names"]}
        cls.param_names = tuple(cls.parameters)
        cls.units = {k: p.unit for k, p in cls.parameters.items()}
        cls.defaults = {k: p.default for k, p in cls.parameters.items() if p.default is not None}

    def __init__(self, joint=None, **values):
        unknown = set(values) - set(self.param_names)
        if unknown:
            raise TypeError(f"{self.name}: unknown parameter(s) {sorted(unknown)}; "
                            f"parameters are {list(self.param_names)}")
        if self.per_joint and joint is None:
            raise TypeError(f"{self.name} needs a joint")
        self.joint = joint
        self.values = {k: (list(v) if isinstance(v, (list, tuple)) else v)
                       for k, v in self.defaults.items()}
        for k, v in values.items():
            self.values[k] = v if isinstance(v, (list, tuple, np.ndarray)) else float(v)
        missing = [p for p in self.param_names if p not in self.values]
        if missing:
            raise TypeError(f"{self.name}@{joint}: missing parameter(s) {missing}")
        self.validate()

    @property
    def label(self) -> str:
        return f"{self.name}@{self.joint}" if self.per_joint else self.name

    @property
    def joints(self) -> list:
        return [self.joint] if self.per_joint else []

    def check(self, robot):
        """Raise a clear error if the effect does not fit the robot or a value is outside
        its parameter's domain (:meth:`validate`; what ``Robot.with_effects`` calls)."""
        if self.per_joint:
            robot.joint_index(self.joint)
        self.validate()

    def problems(self) -> list:
        """What is wrong with the values (sizes and :class:`Domain` of each), as messages."""
        out = []
        for k, p in self.parameters.items():
            v = self.values[k]
            vec = np.asarray(v, float).reshape(-1)
            if (p.size > 1) != isinstance(v, (list, tuple, np.ndarray)) or vec.size != p.size:
                shape = "a number" if p.size == 1 else f"a list of {p.size} numbers"
                out.append(f"{k} must be {shape} [{p.unit}]")
                continue
            for x in vec:
                msg = p.domain.problem(k, float(x))
                if msg:
                    out.append(msg)
                    break
        return out

    def validate(self):
        """Raise :class:`EffectError` if a value is outside its parameter's domain."""
        bad = self.problems()
        if bad:
            raise EffectError(f"{self.label}: " + "; ".join(bad))
        return self

    def terms(self, dyn, values):
        """``(p_extra, f_extra)`` as SX (nv, 1) for :class:`~fditk.dynamics.SymbolicDynamics`."""
        return self.linear_terms(dyn, self.joint, self.to_linear(values))

    # -- linear parametrization (used by the diagnosis)
    def to_linear(self, values) -> list:
        """Linear coordinates of the given interface values."""
        return [values[k] for k in self.linear_names]

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        """``(p_extra, f_extra)`` for linear coordinates ``theta`` (SX or floats)."""
        raise NotImplementedError

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        """An instance from fitted linear coordinates."""
        return cls(joint, **dict(zip(cls.linear_names, map(float, theta))), **fixed)

    @classmethod
    def from_main(cls, joint, value=None):
        """An instance with the main parameter at ``value`` (else its null), others null."""
        vals = {k: p.null for k, p in cls.parameters.items()
                if p.null is not None and p.default is None}
        if value is not None:
            vals[cls.main_parameter or cls.param_names[0]] = float(value)
        return cls(joint, **vals)

    @classmethod
    def linear_bounds(cls, **fixed) -> tuple:
        """``(low, high)`` arrays of the linear coordinates a diagnosis estimate must respect.

        Read from the parameters' domains (their plausible ``band`` when declared) for the
        linear coordinates that are parameters; an effect whose coordinates are not its
        parameters overrides this.  The joint estimate keeps every coordinate inside.
        """
        lo = np.full(len(cls.linear_names), -np.inf)
        hi = np.full(len(cls.linear_names), np.inf)
        for i, k in enumerate(cls.linear_names):
            if k in cls.parameters and cls.parameters[k].size == 1:
                lo[i], hi[i] = cls.parameters[k].domain.fit_bounds
        return lo, hi

    @classmethod
    def inertial_body(cls, robot, joint):
        """For an effect on a body's 10 inertial parameters: ``(columns, base)``, the
        positions of ``(m, m c, I_origin)`` among the linear coordinates and the body's
        own parameters they correct (the joint estimate keeps the pseudo-inertia of
        ``base + theta[columns]`` positive semi-definite); None for other effects."""
        return None

    @classmethod
    def band_problem(cls, joint, theta, **fixed) -> str | None:
        """None if the (unconstrained) linear coordinates lie in every parameter's plausible
        band, else the finding (e.g. an actuator delivering 2 % of its torque)."""
        try:
            eff = cls.from_linear(joint, theta, **fixed)
        except (EffectError, TypeError, ValueError, ZeroDivisionError):
            return None
        for k, p in cls.parameters.items():
            if p.size == 1 and p.domain.band is not None:
                msg = p.domain.band_problem(k, float(eff.values[k]), joint)
                if msg:
                    return msg
        return None

    @classmethod
    def data_band(cls, robot, joint, q):
        """A plausible band of the linear coordinates set by the robot and the log.

        Some bands are physical only relative to the joint they act on (a reflected rotor
        inertia against the joint's own inertia along the log).

        Parameters
        ----------
        robot : Robot
        joint : str or None
        q : (n, nq) array, rad
            The logged positions.

        Returns
        -------
        None (the default: the declared domains and bands only), or ``(low, high, why)``:
        arrays of the linear coordinates' band and the finding's text for a plain
        least-squares fit outside it (``{v}`` the value, ``{hi}`` the upper edge).
        """
        return None

    @classmethod
    def admissible_linear(cls, theta) -> bool:
        """Whether fitted linear coordinates are plausible beyond the domains (e.g. a
        payload's centre of mass near its link); the domains are :meth:`linear_problem`'s."""
        return True

    @classmethod
    def linear_problem(cls, joint, theta, **fixed) -> str | None:
        """None if fitted linear coordinates give a valid effect, else why not (the domain
        message of the parameter outside its domain)."""
        try:
            cls.from_linear(joint, theta, **fixed)
        except EffectError as exc:
            msg = str(exc)
            for label in (f"{cls.name}@{joint}: ", f"{cls.name}: "):
                msg = msg[len(label):] if msg.startswith(label) else msg
            return msg
        except (TypeError, ValueError, ZeroDivisionError) as exc:
            return f"{cls.name}: {exc}"
        return None

    @classmethod
    def std_from_linear(cls, theta, sd) -> dict:
        """One standard deviation per reported parameter from those of the linear ones."""
        return {nm: float(s) for nm, s in zip(cls.linear_names, sd)}

    @classmethod
    def estimated_parameters(cls) -> tuple:
        """Parameters a diagnosis estimates from a log: those its linear fit gives (the
        keys of :meth:`std_from_linear`), the ``shape`` parameters it profiles and the
        ``grid`` parameters whose value it picks; it holds the others at their value
        (:meth:`fixed_parameters`).  A class whose linear coordinates give parameters
        :meth:`std_from_linear` does not name overrides it."""
        n = len(cls.linear_names)
        lin = set(cls.std_from_linear(np.ones(n), np.ones(n))) if n else set()
        return tuple(k for k in cls.param_names if k in lin or k in cls.shape or k in cls.grid)

    @classmethod
    def fixed_parameters(cls) -> tuple:
        """Parameters a diagnosis never estimates: constants it holds at their value (e.g.
        Stribeck friction's ``v_scale``); a found effect's value of them is no finding."""
        est = set(cls.estimated_parameters())
        return tuple(k for k in cls.param_names if k not in est)

    def reported_parameters(self) -> dict:
        """:meth:`public_parameters` a diagnosis shows (``Param.reported``)."""
        return {k: v for k, v in self.public_parameters().items()
                if self.parameters[k].reported}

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
