"""The robot plant and its integrator: one definition for simulation, FMUs and co-simulation.

The plant is the robot's symbolic dynamics *with its effects*, driven through faulty
actuators and pushed by a contact force.  With the momentum ``p(q, dq)`` linear in
``dq`` and ``dp/dt = a(q, dq, tau_applied) + tau_ext``,

    M_tot(q) ddq = a(q, dq, tau_applied) + tau_ext + J_c(q)^T F - (dp/dq) dq,
    M_tot = dp/d(dq),
    tau_applied = clip(scale * tau, -limit, limit) + bias,

with ``J_c`` the translational Jacobian (world axes) of the contact point on the contact
link.  :func:`robot_plant` is that right-hand side as one CasADi function of the state
``x = (q, dq)``; :func:`rk4` is the one classic Runge-Kutta 4 step (inputs held over the
step, ``substeps`` steps per call) that CasADi graphs and NumPy callers share;
:func:`discretize` turns a right-hand side into a CasADi step function with it.

Used by :func:`fditk.model.simulate.simulate`, the FMU exports
(:mod:`fditk.fmu.export`, :mod:`fditk.fmu.fmi2`), :class:`fditk.fmu.FMUPlant` and the
soft trunk of ``fditk_models``.
"""
from __future__ import annotations

from typing import Callable

import casadi as ca

from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot

__all__ = ["forward_dynamics", "robot_plant", "rk4", "discretize", "PLANT_INPUTS"]

#: Inputs of :func:`robot_plant` after the state ``x``, in order.
PLANT_INPUTS = ("tau", "scale", "bias", "limit", "tau_ext", "F")


def forward_dynamics(dyn: SymbolicDynamics, tau_applied, tau_ext):
    """Joint accelerations of the plant for applied and external joint torques.

    Parameters
    ----------
    dyn : SymbolicDynamics
        The robot's symbolic dynamics (its symbols ``dyn.q``, ``dyn.dq`` stay free).
    tau_applied, tau_ext : (nv,) SX, N m
        Torque the actuators apply and external joint torque.

    Returns
    -------
    ddq : (nv,) SX, rad/s²
        ``M_tot^-1 (a(q, dq, tau_applied) + tau_ext - (dp/dq) dq)``.
    """
    p = dyn.momentum
    Mt = ca.jacobian(p, dyn.dq)
    dpdq_dq = ca.jtimes(p, dyn.q, dyn.dq)
    a = ca.substitute(dyn.drift, dyn.tau, tau_applied)
    return ca.solve(Mt, a + tau_ext - dpdq_dq)


def robot_plant(robot: Robot, *, contact_link: str | None = None,
                contact_point=None, dyn: SymbolicDynamics | None = None) -> ca.Function:
    """The robot plant ``plant(x, tau, scale, bias, limit, tau_ext, F) -> (dx, tau_applied)``.

    Parameters
    ----------
    robot : Robot
        The plant: its rigid bodies and its effects.
    contact_link : str, optional
        Link (frame) on which the contact force ``F`` acts; without it ``F`` is ignored.
    contact_point : (3,) array, m, optional
        Where on ``contact_link`` the force acts, in the link frame's axes.  Default: the
        link's centre of mass (:func:`fditk.model.contact.contact_point`), as the FMU
        plants and the collision isolation of :mod:`fditk.fdi` assume.
    dyn : SymbolicDynamics, optional
        The robot's symbolic dynamics, if the caller has built it already.

    Returns
    -------
    casadi.Function
        Inputs ``x`` (2 nv: ``q`` [rad], ``dq`` [rad/s]), ``tau`` (nv, commanded torque
        [N m]), ``scale`` (nv, actuator effectiveness: 1 healthy, 0 lost), ``bias`` (nv,
        torque the actuators add [N m]), ``limit`` (nv, actuator torque limit [N m]; pass
        ``inf`` where there is none), ``tau_ext`` (nv, external joint torque [N m]),
        ``F`` (3, contact force in world axes [N]).  Outputs ``dx = (dq, ddq)`` (2 nv)
        and ``tau_applied`` (nv, N m).
    """
    dyn = dyn or SymbolicDynamics(robot)
    nv = robot.nv
    sc, bi, lim, te = (ca.SX.sym(nm, nv) for nm in ("scale", "bias", "limit", "tau_ext"))
    F = ca.SX.sym("F", 3)
    tau_app = ca.fmin(ca.fmax(sc * dyn.tau, -lim), lim) + bi
    ext = te
    if contact_link is not None:
        if contact_point is None:
            from fditk.model.contact import contact_point as default_point
            contact_point = default_point(robot, contact_link)
        Jc = dyn.point_jacobian(contact_link, contact_point)
        ext = te + Jc.T @ F
    ddq = forward_dynamics(dyn, tau_app, ext)
    x = ca.vertcat(dyn.q, dyn.dq)
    return ca.Function("plant", [x, dyn.tau, sc, bi, lim, te, F],
                       [ca.vertcat(dyn.dq, ddq), tau_app],
                       ["x", *PLANT_INPUTS], ["dx", "tau_applied"])


def rk4(f: Callable, x, h, substeps: int = 1, t=0.0):
    """Classic Runge-Kutta 4 over ``h``: ``substeps`` steps of ``h / substeps``.

    The one integrator of fditk: CasADi symbols (``SX``, ``MX``) and NumPy arrays go
    through the same arithmetic, so a graph and a NumPy loop give the same numbers.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` (the inputs held over the step, zero-order hold).
    x : (nx,) array or CasADi expression
        State at ``t``.
    h : float or CasADi expression, s
        Step length.
    substeps : int
        RK4 steps per call.
    t : float, s
        Time at the start of the step (passed on to ``f``).

    Returns
    -------
    x_next : like ``x``
        State at ``t + h``.
    """
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    hs = h / substeps
    for _ in range(int(substeps)):
        k1 = f(t, x)
        k2 = f(t + hs / 2, x + hs / 2 * k1)
        k3 = f(t + hs / 2, x + hs / 2 * k2)
        k4 = f(t + hs, x + hs * k3)
        x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = t + hs
    return x


def discretize(f: ca.Function, substeps: int = 1, name: str = "step") -> ca.Function:
    """The RK4 step of a right-hand side ``f(x, *u) -> (dx, *y)``.

    Parameters
    ----------
    f : casadi.Function
        First input the state, first output its derivative; the other inputs are held
        over the step, the other outputs are evaluated at the start of the step.
    substeps : int
        RK4 steps per call.
    name : str

    Returns
    -------
    casadi.Function
        ``step(x, *u, h) -> (x_next, *y)`` with ``f``'s input names plus ``"h"`` [s]
        and outputs ``"x_next"`` plus ``f``'s other output names.
    """
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    h = ca.SX.sym("h")
    x, u = args[0], args[1:]
    outs = f(*args)
    outs = list(outs) if isinstance(outs, (list, tuple)) else [outs]
    x_next = rk4(lambda _t, xx: f(xx, *u)[0] if f.n_out() > 1 else f(xx, *u), x, h, substeps)
    return ca.Function(name, [*args, h], [x_next, *outs[1:]],
                       [*f.name_in(), "h"], ["x_next", *f.name_out()[1:]])

