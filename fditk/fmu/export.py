"""Robot plants and other CasADi plants as FMUs, in C: FMI 3.0 model exchange, FMI 3.0
co-simulation and FMI 2.0 co-simulation (:mod:`fditk.fmu.cgen`).

A robot plant is :func:`fditk.model.plant.robot_plant` (the robot's symbolic dynamics,
rigid bodies plus its effects) with the actuator faults and a contact force as inputs
and the physical parameters as tunable FMU parameters:

    inputs     tau_<joint>             commanded torque [N m]
               scale_<joint>           actuator effectiveness (1 healthy, 0 lost), start 1
               bias_<joint>            added actuator torque [N m], start 0
               F_x, F_y, F_z           force on the contact link at its centre of mass,
                                       world axes [N] (optional)
               Fbias_x, Fbias_y, Fbias_z  force-sensor fault: the sensor reads F + Fbias
    parameters <effect>_<joint>_<parameter>  every parameter of the robot's effects
                                       (e.g. viscous_friction_joint1_fv [N m s/rad])
               payload_mass [kg], payload_com_x/y/z [m]  a point payload on the last
                                       link (mass 0: none), the robot's own if it has one
               link_mass_<joint> [kg]  mass of the link the joint moves (its first
                                       moment and inertia scale with it)
               rk4_step [s]            co-simulation: largest RK4 step
    states     q_<joint>, dq_<joint>   (outputs as well; start values settable)
    outputs    tau_applied_<joint>, F_meas_x..z (contact FMUs: the force sensor)

Every kind is generated from the same ``DaeBuilder`` (:func:`robot_plant_dae`) and the
same CasADi function; the binary links libm and needs nothing else at run time, and the
C sources travel in ``sources/``.  The kind of :func:`export_dae_fmu` is its ``kind``
argument or, for plant packages that call it without one, the :func:`fmu_kind` context.

Stepping FMUs (:class:`FMUPlant`, :class:`CoSimPlant`, :func:`open_plant`) lives in
:mod:`fditk.fmu.stepping`; the names are re-exported here.
"""
from __future__ import annotations

import contextlib
import contextvars
import logging
import re
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from fditk.errors import FMUError
from fditk.io.files import atomic_write, check_output_path
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.plant import forward_dynamics
from fditk.model.robots import Robot

from fditk.fmu.cgen import KINDS
from fditk.fmu.stepping import CoSimPlant, FMUPlant, open_plant  # noqa: E402  (re-export)

__all__ = ["FMUError", "robot_plant_dae", "export_robot_fmu", "export_dae_fmu", "fmu_kind",
           "KINDS", "FMUPlant", "CoSimPlant", "open_plant"]

log = logging.getLogger("fditk")

_KIND = contextvars.ContextVar("fditk_fmu_kind", default="me3")

#: Default RK4 step [s] of a co-simulation FMU (a 1 ms communication step in 4 substeps).
RK4_STEP = 2.5e-4


@contextlib.contextmanager
def fmu_kind(kind: str):
    """Within the block, :func:`export_dae_fmu` calls without ``kind`` build ``kind``
    (``"me3"``, ``"cs3"`` or ``"cs2"``): how a plant package's own ``export(path)`` makes
    every kind."""
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r}; choose one of {sorted(KINDS)}")
    token = _KIND.set(kind)
    try:
        yield kind
    finally:
        _KIND.reset(token)


def _ident(s: str) -> str:
    """``s`` with every character that is not a letter, digit or ``_`` replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_]", "_", s)


_SUFFIX = {3: ("x", "y", "z"), 6: ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}


class _TunableDynamics(SymbolicDynamics):
    """The robot's symbolic dynamics with its effects' parameters (and a payload) as symbols.

    ``effect_terms()`` (what ``momentum`` and ``drift`` use) evaluates every effect at
    symbolic parameter values; the payload's terms are built from its symbolic mass and
    centre of mass (:meth:`fditk.model.effects_inertial.Payload.body_terms`, its inertia
    about the centre of mass held).
    """

    def __init__(self, robot: Robot):
        from fditk.model.effects_inertial import Payload

        super().__init__(robot)
        self.params = []              # (name, SX, start, unit, description, min)
        self._generic = {}
        self._others = [e for e in robot.effects if not isinstance(e, Payload)]
        for k, e in enumerate(self._others):
            vals = {}
            for pname, par in e.parameters.items():
                v = e.values[pname]
                dom = getattr(par, "domain", None)
                lo = dom.low if dom is not None and dom.low > -float("inf") else None
                base = _ident(f"{e.name}_{e.joint}_{pname}" if e.joint else
                              f"{e.name}_{pname}")
                if par.size == 1:
                    s = ca.SX.sym(base)
                    self.params.append((base, s, float(v), par.unit,
                                        f"{e.title} ({pname})", lo))
                    vals[pname] = s
                else:
                    vec = [float(x) for x in v]
                    names = _SUFFIX.get(len(vec), [str(i) for i in range(len(vec))])
                    syms = []
                    for nm, x in zip(names, vec):
                        s = ca.SX.sym(f"{base}_{nm}")
                        self.params.append((f"{base}_{nm}", s, x, par.unit,
                                            f"{e.title} ({pname} {nm})", lo))
                        syms.append(s)
                    vals[pname] = syms
            self._generic[k] = vals
        pay = next((e for e in robot.effects if isinstance(e, Payload)), None)
        m0 = pay.values["mass"] if pay else 0.0
        c0 = pay.values["com"] if pay else [0.0, 0.0, 0.0]
        self._pay_inertia = pay.values["inertia"] if pay else [0.0] * 6
        m = ca.SX.sym("payload_mass")
        self.params.append(("payload_mass", m, float(m0), "kg",
                            "payload on the last link (0: none)", 0.0))
        com = []
        for a, c in zip("xyz", c0):
            s = ca.SX.sym(f"payload_com_{a}")
            self.params.append((f"payload_com_{a}", s, float(c), "m",
                                f"payload centre of mass, {a} in the last joint's frame",
                                None))
            com.append(s)
        self._pay = (m, com)
        # link masses: each moving body's mass, its first moment and inertia scaled with it
        self._links = []
        model = robot.model
        for j in range(1, model.njoints):
            I = model.inertias[j]
            m0 = float(I.mass)
            if m0 <= 0:
                continue
            jn = _ident(robot.joint_names[j - 1]) if j - 1 < len(robot.joint_names) else str(j)
            s = ca.SX.sym(f"link_mass_{jn}")
            self.params.append((f"link_mass_{jn}", s, m0, "kg",
                                f"mass of the link {jn} moves (its first moment and inertia "
                                "scale with it)", 0.0))
            c = np.array(I.lever, float)
            Io = np.array(I.inertia, float) + m0 * (c @ c * np.eye(3) - np.outer(c, c))
            theta = [m0, *(m0 * c), Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2],
                     Io[2, 2]]
            self._links.append((j, s / m0 - 1.0, theta))

    def effect_terms(self, effects=None, params=None):
        if effects is not None or params is not None:
            return super().effect_terms(effects, params)
        from fditk.model.effects_inertial import Payload

        p, f = super().effect_terms(self._others, self._generic)
        m, c = self._pay
        c = ca.vertcat(*c)
        a = self._pay_inertia
        Ic = ca.vertcat(ca.horzcat(a[0], a[1], a[2]), ca.horzcat(a[1], a[3], a[4]),
                        ca.horzcat(a[2], a[4], a[5]))
        Io = Ic + m * (ca.dot(c, c) * ca.SX.eye(3) - c @ c.T)
        io = [Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]]
        dp, df = Payload.body_terms(self, [m, *(m * c[i] for i in range(3))], io)
        p, f = p + dp, f + df
        for j, ds, theta in self._links:
            dp, df = Payload.body_terms(self, [ds * x for x in theta[:4]],
                                        [ds * x for x in theta[4:]], joint_id=j)
            p, f = p + dp, f + df
        return p, f


def robot_plant_dae(robot: Robot, name: str | None = None,
                    contact_link: str | None = None) -> ca.DaeBuilder:
    """The robot plant as a CasADi ``DaeBuilder`` (variables: see the module docstring).

    Parameters
    ----------
    robot : Robot
        The plant (rigid bodies and effects).
    name : str, optional
        Model name (default ``fditk_<robot name>``), made a C identifier.
    contact_link : str, optional
        Link that takes the contact force ``F_x..F_z`` at its centre of mass, with a force
        sensor there (outputs ``F_meas_x..z``).
    """
    nv = robot.nv
    dyn = _TunableDynamics(robot)
    dae = ca.DaeBuilder(_ident(name or f"fditk_{robot.name}"))
    J = [_ident(j) for j in robot.joint_names]
    kinds = getattr(robot, "joint_kinds", ["revolute"] * nv)
    lin = [k == "prismatic" for k in kinds]
    q = [dae.add(f"q_{j}", "output", {"unit": "m" if p else "rad",
                                      "description": f"position of {j}"})
         for j, p in zip(J, lin)]
    dq = [dae.add(f"dq_{j}", "output", {"unit": "m/s" if p else "rad/s",
                                        "description": f"velocity of {j}"})
          for j, p in zip(J, lin)]
    tu = ["N" if p else "N m" for p in lin]
    tau = [dae.add(f"tau_{j}", "input", {"start": 0.0, "unit": u,
                                         "description": f"commanded torque of {j}"})
           for j, u in zip(J, tu)]
    scale = [dae.add(f"scale_{j}", "input", {
        "start": 1.0, "description": f"actuator effectiveness of {j} (1 healthy, 0 lost)"})
        for j in J]
    bias = [dae.add(f"bias_{j}", "input", {"start": 0.0, "unit": u,
                                           "description": f"torque the actuator of {j} adds"})
            for j, u in zip(J, tu)]
    F = [dae.add(f"F_{a}", "input", {"start": 0.0, "unit": "N",
                                     "description": f"contact force on {contact_link}, {a}"})
         for a in "xyz"] if contact_link else [0.0, 0.0, 0.0]
    if contact_link:
        Fb = [dae.add(f"Fbias_{a}", "input", {"start": 0.0, "unit": "N",
                                              "description": f"force-sensor fault, {a}"})
              for a in "xyz"]
        Fm = [dae.add(f"F_meas_{a}", "output", {"unit": "N",
                                                "description": f"force sensor, {a}"})
              for a in "xyz"]
        for a in range(3):
            dae.eq(Fm[a], F[a] + Fb[a])
    psym = {}
    for pname, s, start, unit, desc, lo in dyn.params:
        opts = {"start": start, "description": desc}
        if unit:
            opts["unit"] = unit
        if lo is not None:
            opts["min"] = lo
        psym[pname] = (s, dae.add(pname, "parameter", "tunable", opts))
    # robot_plant builds a closed Function, which cannot hold the parameter symbols: the
    # same right-hand side from its public pieces, as a function of the parameters
    names = list(psym)
    sc, bi, Fs = ca.SX.sym("scale", nv), ca.SX.sym("bias", nv), ca.SX.sym("F", 3)
    tau_app = sc * dyn.tau + bi
    ext = ca.SX.zeros(nv)
    if contact_link:
        from fditk.model.contact import contact_point
        ext = dyn.point_jacobian(contact_link, contact_point(robot, contact_link)).T @ Fs
    ddq = forward_dynamics(dyn, tau_app, ext)
    P = ca.vertcat(*(psym[n][0] for n in names)) if names else ca.SX(0, 1)
    fp = ca.Function("plant_p", [ca.vertcat(dyn.q, dyn.dq), dyn.tau, sc, bi, Fs, P],
                     [ddq, tau_app])
    ddq, tapp = fp(ca.vertcat(*q, *dq), ca.vertcat(*tau), ca.vertcat(*scale),
                   ca.vertcat(*bias), ca.vertcat(*F),
                   ca.vertcat(*(psym[n][1] for n in names)) if names else ca.MX(0, 1))
    tout = [dae.add(f"tau_applied_{j}", "output", {
        "unit": u, "description": f"torque the actuator of {j} applied"})
        for j, u in zip(J, tu)]
    for i in range(nv):
        dae.eq(dae.der(q[i]), dq[i])
        dae.eq(dae.der(dq[i]), ddq[i])
        dae.eq(tout[i], tapp[i])
    return dae


def export_robot_fmu(robot: Robot, path, *, contact_link: str | None = None,
                     kind: str = "me3", rk4_step: float = RK4_STEP,
                     force: bool = False) -> Path:
    """Build an FMU of the robot plant at ``path``.

    The fditk model (robot source and effects) travels inside the archive as
    ``extra/org.fditk/model.toml`` (FMI 3.0) or ``resources/model.toml`` (FMI 2.0), so
    :func:`fditk.fmu.cosimulate` can build the controller and the residual generator
    for it.

    Parameters
    ----------
    robot : Robot
    path : path-like
        The ``.fmu`` file; its stem names the model.
    contact_link : str, optional
        See :func:`robot_plant_dae`.
    kind : {"me3", "cs3", "cs2"}
        FMI 3.0 model exchange (default), FMI 3.0 co-simulation, FMI 2.0 co-simulation.
    rk4_step : float, s
        Co-simulation: the default of the FMU's ``rk4_step`` parameter.
    force : bool
        Replace an existing file (else :class:`fditk.errors.OutputExistsError`).

    Returns
    -------
    Path
        The FMU written.
    """
    from fditk.model.modelfile import model_toml

    path = check_output_path(Path(path).resolve(), force=force)
    text = model_toml(robot, header=f"contact_link = {contact_link or ''}")
    return export_dae_fmu(robot_plant_dae, path, args=(robot, path.stem, contact_link),
                          extra={"model.toml": text}, kind=kind, rk4_step=rk4_step,
                          description=f"robot plant {robot.name} exported by fditk",
                          force=force)


def export_dae_fmu(build: Callable[..., ca.DaeBuilder], path, *, args=(), kwargs=None,
                   extra: dict | None = None, kind: str | None = None,
                   rk4_step: float | None = None, description: str = "",
                   force: bool = False) -> Path:
    """Any CasADi ``DaeBuilder`` as an FMU at ``path`` (:func:`fditk.fmu.cgen.build_fmu`).

    Parameters
    ----------
    build : callable
        A function that returns the ``DaeBuilder``: ``build(*args, **kwargs)``.
    path : path-like
        The ``.fmu`` file; its stem (made a C identifier) is the model identifier.
    args, kwargs
        Arguments of ``build``.
    extra : dict, optional
        File name -> text, stored under ``extra/org.fditk/`` (FMI 3.0) or ``resources/``
        (FMI 2.0) in the archive.
    kind : {"me3", "cs3", "cs2"}, optional
        Default: the :func:`fmu_kind` context (``"me3"`` outside one).
    rk4_step : float, s, optional
        Co-simulation: default of the ``rk4_step`` parameter (:data:`RK4_STEP`).
    description : str
    force : bool
        Replace an existing file (else :class:`fditk.errors.OutputExistsError`).

    Returns
    -------
    Path
        The FMU written.
    """
    from fditk.fmu.cgen import build_fmu

    if isinstance(build, ca.DaeBuilder):
        raise TypeError("export_dae_fmu takes the function that builds the DaeBuilder "
                        "(e.g. robot_plant_dae) and its args, not a DaeBuilder")
    kind = kind or _KIND.get()
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r}; choose one of {sorted(KINDS)}")
    path = check_output_path(Path(path).resolve(), force=force)
    dae = build(*tuple(args), **dict(kwargs or {}))
    ident = _ident(path.stem)
    ident = ident if ident[:1].isalpha() else f"fmu_{ident}"
    data = build_fmu(dae, kind, ident=ident, model_name=dae.name(),
                     extra=extra, rk4_step=rk4_step or RK4_STEP, description=description)
    atomic_write(path, data, force=force)
    log.info("FMU (FMI %s %s) written to %s", *KINDS[kind], path)
    return path
