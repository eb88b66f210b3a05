"""Residuals for force/torque-sensor faults, built on the transposed-Jacobian adjoint.

With a force sensor at a frame measuring ``F_m`` while the true force is
``F = F_m + f_F`` (``f_F`` the sensor fault), the robot obeys
``dp/dt = a(q, dq, tau) + J^T(q) (F_m + f_F)``.  Premultiplying by
``A(q) = adj(J^T(q))`` (so that ``A J^T = det(J) I``, with no inverse and hence no
singularity problem) gives, for ``p~ = A p``,

    d p~/dt = dA/dt p + A (a + J^T F_m) + det(J) f_F,

and the residual ``r_F = K (p~ - s)``, ``ds/dt = dA/dt p + A (a + J^T F_m) + r_F``
obeys ``dr_F/dt = K (det(J) f_F - r_F)``: decoupled per force component,
modulated by ``det J`` (``l1 l2 sin q2`` for the planar 2R robot).  (The lecture
writes ``dr/dt = -K r + det(J) f_F``; this is the same filter with unit DC gain.)

The momentum residual with the measured force in the model,
``r_M -> tau_f + J^T f_F``, is the other half of the non-concurrent isolation scheme.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import ResidualInputError, RobotModelError
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot
from fditk.residuals._inputs import (
    as_gain,
    check_backend,
    check_log,
    first_nonfinite,
    overflow_error,
)
from fditk.residuals.recursion import scan, theta_of

__all__ = ["ForceSensorResidual", "adjugate"]


def adjugate(B: ca.SX) -> ca.SX:
    """Symbolic adjugate of a square SX matrix (``adj(B) B = det(B) I``)."""
    n = B.shape[0]
    if n == 1:
        return ca.SX.ones(1, 1)
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            rows = [k for k in range(n) if k != i]
            cols = [k for k in range(n) if k != j]
            C[i, j] = (-1) ** (i + j) * ca.det(B[rows, cols])
    return C.T


class ForceSensorResidual:
    """F/T-sensor fault residual ``r_F`` and force-aware momentum residual ``r_M``.

    Both are the residual recursion of :mod:`fditk.residuals.recursion` on their own
    ingredients (``A p``, ``dA/dt p + A (a + J^T F_m)`` and its zero-torque part for
    ``r_F``; ``p``, ``a + J^T F_m`` and its zero-torque part for ``r_M``).

    Parameters
    ----------
    robot : Robot
    frame : str
        Frame of the force sensor (its origin is where the force acts).
    axes : sequence of int
        Which world force components the sensor measures (0 = x, 1 = y, 2 = z); as
        many as the robot has joints (square Jacobian).
    gain : float or (nv,) array, 1/s
        Diagonal of ``K`` (the same for ``r_M`` and ``r_F``).
    method : {"trapezoid", "euler"}
    backend : {"auto", "c", "casadi"}
        How the ingredients are evaluated: generated C (``"c"``, error if it cannot be
        built), the CasADi virtual machine (``"casadi"``) or C falling back to the virtual
        machine with one warning (``"auto"``).  Compiled on the first :meth:`run`.
    """

    def __init__(self, robot: Robot, frame: str, axes=(0, 2), gain=50.0,
                 method: str = "trapezoid", *, backend: str = "auto"):
        if not isinstance(robot, Robot):
            raise RobotModelError(f"robot must be a fditk Robot (see fditk.load_robot), got "
                                  f"{robot!r}")
        axes = list(axes)
        if any(a not in (0, 1, 2) for a in axes) or len(set(axes)) != len(axes):
            raise ResidualInputError(f"axes must be distinct world force components 0 (x), "
                                     f"1 (y), 2 (z), got {axes}")
        if len(axes) != robot.nv:
            raise ResidualInputError(f"the F/T residual needs a square Jacobian: {len(axes)} "
                                     f"force axes for {robot.nv} joints; pass axes with "
                                     f"{robot.nv} entries")
        theta_of(method)
        self.robot = robot
        self.frame = frame
        self.axes = axes
        self.method = method
        self.requested_backend = check_backend(backend)
        self.backend = None          # "c" or "casadi" once run
        self.K = as_gain(gain, robot.nv)
        dyn = SymbolicDynamics(robot)
        self.dynamics = dyn
        v, _ = dyn.frame_velocity(frame)
        J = ca.jacobian(v, dyn.dq)[axes, :]                   # (m, nv), world axes
        Fm = ca.SX.sym("F", len(axes))
        JT = J.T
        A = adjugate(JT)
        Adot = ca.jtimes(A, dyn.q, dyn.dq)
        p = dyn.momentum
        a = dyn.drift + JT @ Fm
        h = ca.substitute(a, dyn.tau, ca.SX.zeros(robot.nv))
        pt = A @ p
        at = Adot @ p + A @ a
        ht = Adot @ p + A @ h
        self.J = ca.Function("J", [dyn.q], [J], ["q"], ["J"])
        self.det = ca.Function("detJ", [dyn.q], [ca.det(J)], ["q"], ["det"])
        name = "".join(ch if ch.isalnum() else "_" for ch in f"{robot.name}_{frame}")
        self.ingredients = ca.Function(
            f"fditk_ft_{name}_ingredients", [dyn.q, dyn.dq, dyn.tau, Fm],
            [pt, at, ht, p, a, h], ["q", "dq", "tau", "F"],
            ["p_tilde", "a_tilde", "h_tilde", "p", "a", "h"])
        self._evaluator = None

    @property
    def gain(self) -> np.ndarray:
        """The diagonal of ``K``, 1/s (``(nv,)`` array)."""
        return self.K

    def _ingredients_fn(self):
        if self._evaluator is None:
            from fditk.codegen.build import compiled

            f = self.ingredients
            if self.requested_backend == "casadi":
                self.backend = "casadi"
            else:
                (f,) = compiled([f], f.name().removesuffix("ingredients"),
                                strict=self.requested_backend == "c")
                self.backend = "casadi" if f is self.ingredients else "c"
            self._evaluator = f
        return self._evaluator

    def run(self, t, q, dq, tau, F) -> tuple[np.ndarray, np.ndarray]:
        """Both residuals of a log.

        Parameters
        ----------
        t : (n,) array, s
        q, dq, tau : (n, nv) arrays
        F : (n, m) array, N
            Measured force components (``axes``), world axes.

        Returns
        -------
        r_M : (n, nv) array, N m
            Momentum residual with the measured force in the model: ``tau_f + J^T f_F``.
        r_F : (n, m) array
            Adjoint residual: ``det(J) f_F`` through ``K/(s+K)``, blind to nothing but
            actuator faults through ``A tau_f``.

        Raises
        ------
        ResidualInputError
            Naming the array, sample and column of a bad input, or the largest usable gain.
        """
        nv, m = self.robot.nv, len(self.axes)          # m == nv: a square Jacobian
        t, q, dq, tau, F = check_log(t, self.K, nv, q=q, dq=dq, tau=tau, F=F)
        n = t.shape[0]
        if n == 0:
            return np.zeros((0, nv)), np.zeros((0, m))
        f = self._ingredients_fn().map(n)
        pt, at, ht, p, a, h = (np.array(o).T for o in f(q.T, dq.T, tau.T, F.T))
        P, A, H = np.hstack([pt, p]), np.hstack([at, a]), np.hstack([ht, h])
        with np.errstate(over="ignore", invalid="ignore"):
            # one run of the recursion on the stacked channels [r_F, r_M]
            r = scan(t, P, A, np.concatenate([self.K, self.K]), self.method, None, H)
        k = first_nonfinite(P, A, H, r)
        if k is not None:
            raise overflow_error(k, t, q=q, dq=dq, tau=tau, F=F)
        return r[:, m:], r[:, :m]
