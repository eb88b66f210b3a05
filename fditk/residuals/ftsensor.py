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

Any other premultiplier ``A(q)`` with ``A J^T = diag(g(q))`` keeps the components
decoupled, each with its own modulation ``g_k(q)``: the lecture's Pendubot variant
``diag{s2, 1} J^{-T}`` (end-effector-frame Jacobian, ``g = (sin q2, 1)``, bounded
everywhere) is :func:`fditk_models.planar_2r.lecture_ft_premultiplier`.

**Frames.**  ``expressed_in="world"`` takes ``F_m`` in world axes (``J`` the world
linear Jacobian of the sensor's origin); ``expressed_in="sensor"`` takes it in the
sensor's own axes, as a wrist sensor reports it, with ``J_s = R^T J`` (``R`` the sensor
frame's world rotation, the lecture's "Jacobian expressed in the end-effector frame").
A sensor's bias or scale fault is constant in its own frame, so only the sensor-frame
residual isolates it to one component; in world axes the same bias turns with the arm
(``f_F,world = R f_F``) and spreads over the components.  The frame also changes the
signature table: ``r_M`` sees ``J^T f_F`` and ``r_F`` sees an actuator fault through
``A e_i``, and both depend on the axes chosen.  For the planar 2R robot with the tip
frame (``x`` along link 2) the world-axis table is the lecture's
(``f_tau1: 10|11, f_tau2: 01|11, f_Fx: 11|10, f_Fy: 11|01`` as ``r_M | r_F``); in the
sensor frame ``J_s^T e_x = (l1 s2, 0)``, so ``f_Fx: 10|10`` - the same signature (and
the same joint torque direction) as ``f_tau1: 10|10`` - while ``f_tau2: 01|11`` and
``f_Fy: 11|01``: a force bias along the last link is indistinguishable from a bias on
the first actuator, by these or any residuals of the joint dynamics.  Use
:func:`fditk.fdi.signatures_from_gains` with ``self.J`` to get the table of a given
sensor.

Discretisation: as for the momentum residual (:mod:`fditk.residuals.recursion`), the
torque is held over each sample; its part ``A(q) tau`` of ``d p~/dt`` is integrated over
the step with ``A`` by the trapezoidal rule, ``dt (A_k + A_{k+1}) / 2 tau_k``
(``method="trapezoid"``; holding ``A_k tau_k`` instead leaves an error first order in
``dt``).  The measured force, a sampled signal, is integrated by the trapezoidal rule.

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
        Which force components the sensor measures (0 = x, 1 = y, 2 = z, of the axes
        ``expressed_in`` names); as many as the robot has joints (square Jacobian).
    gain : float or (nv,) array, 1/s
        Diagonal of ``K`` (the same for ``r_M`` and ``r_F``).
    method : {"trapezoid", "euler"}
    backend : {"auto", "c", "casadi"}
        How the ingredients are evaluated: generated C (``"c"``, error if it cannot be
        built), the CasADi virtual machine (``"casadi"``) or C falling back to the virtual
        machine with one warning (``"auto"``).  Compiled on the first :meth:`run`.
    expressed_in : {"world", "sensor"}
        Axes of the measured force and of its faults: world axes (default) or the sensor
        frame's own axes (``J_s = R^T J``; see the module docstring for how this changes
        the signature table).
    premultiplier : callable, optional
        ``premultiplier(q, J) -> A`` with ``q`` the SX joint positions ``(nv,)`` and
        ``J`` the SX Jacobian ``(m, nv)`` in the chosen axes, returning the SX ``(m, m)``
        matrix ``A(q)`` that multiplies the momentum equation.  ``A J^T`` must be
        diagonal, ``diag(g(q))``: then ``r_F[k] -> g_k(q) f_F[k]`` through ``K/(s+K)``.
        Default: the adjugate ``adj(J^T)`` (``g = det J`` for every component).

    Attributes
    ----------
    J : casadi.Function
        ``q -> J`` ``(m, nv)``, the Jacobian in the chosen axes.
    det : casadi.Function
        ``q -> det J``.
    modulation : casadi.Function
        ``q -> g`` ``(m,)``, the diagonal of ``A J^T``: the gain from ``f_F`` to ``r_F``.

    Raises
    ------
    ResidualInputError
        Axes, frame choice or a premultiplier that does not decouple the components.
    """

    def __init__(self, robot: Robot, frame: str, axes=(0, 2), gain=50.0,
                 method: str = "trapezoid", *, backend: str = "auto",
                 expressed_in: str = "world", premultiplier=None):
        if not isinstance(robot, Robot):
            raise RobotModelError(f"robot must be a fditk Robot (see fditk.load_robot), got "
                                  f"{robot!r}")
        axes = list(axes)
        if any(a not in (0, 1, 2) for a in axes) or len(set(axes)) != len(axes):
            raise ResidualInputError(f"axes must be distinct force components 0 (x), "
                                     f"1 (y), 2 (z), got {axes}")
        if expressed_in not in ("world", "sensor"):
            raise ResidualInputError(f"expressed_in must be 'world' (world axes) or 'sensor' "
                                     f"(the sensor frame's own axes), got {expressed_in!r}")
        if premultiplier is not None and not callable(premultiplier):
            raise ResidualInputError(f"premultiplier must be a callable (q, J) -> A(q) or "
                                     f"None (the adjugate of J^T), got {premultiplier!r}")
        if len(axes) != robot.nv:
            raise ResidualInputError(f"the F/T residual needs a square Jacobian: {len(axes)} "
                                     f"force axes for {robot.nv} joints; pass axes with "
                                     f"{robot.nv} entries")
        theta_of(method)
        self.robot = robot
        self.frame = frame
        self.axes = axes
        self.expressed_in = expressed_in
        self.method = method
        self.requested_backend = check_backend(backend)
        self.backend = None          # "c" or "casadi" once run
        self.K = as_gain(gain, robot.nv)
        dyn = SymbolicDynamics(robot)
        self.dynamics = dyn
        v, _ = dyn.frame_velocity(frame)
        Jw = ca.jacobian(v, dyn.dq)                           # (3, nv), world axes
        if expressed_in == "sensor":
            R, _ = dyn.frame_pose(frame)
            Jw = R.T @ Jw                                     # the sensor's own axes
        J = Jw[axes, :]                                       # (m, nv)
        Fm = ca.SX.sym("F", len(axes))
        JT = J.T
        if premultiplier is None:
            A = adjugate(JT)
        else:
            A = ca.SX(premultiplier(dyn.q, J))
            if A.shape != (len(axes), len(axes)):
                raise ResidualInputError(f"premultiplier returned a {A.shape[0]}x{A.shape[1]} "
                                         f"matrix; it must be {len(axes)}x{len(axes)} "
                                         f"(one row per force component)")
        G = A @ JT
        self.modulation = ca.Function("modulation", [dyn.q], [ca.diag(G)], ["q"], ["g"])
        if premultiplier is not None:
            self._check_decoupled(ca.Function("AJT", [dyn.q], [G]))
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

    def _check_decoupled(self, fG, n_states=5):
        """``A J^T`` diagonal at random states, or a ResidualInputError."""
        gen = np.random.default_rng(0)
        for _ in range(n_states):
            q = self.robot.random_state(gen)[0]
            G = np.array(fG(q))
            off = G - np.diag(np.diag(G))
            if np.abs(off).max() > 1e-9 * max(np.abs(G).max(), 1.0):
                raise ResidualInputError(
                    f"premultiplier: A J^T is not diagonal at q = {np.round(q, 3).tolist()} "
                    f"(largest off-diagonal {np.abs(off).max():.3g}), so the force components "
                    f"would not be decoupled; A must make A J^T diagonal for the axes "
                    f"{self.axes} expressed in the {self.expressed_in!r} frame")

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
            Measured force components (``axes``), in world axes or the sensor's own
            (``expressed_in``).

        Returns
        -------
        r_M : (n, nv) array, N m
            Momentum residual with the measured force in the model: ``tau_f + J^T f_F``.
        r_F : (n, m) array
            Adjoint residual: ``g(q) f_F`` through ``K/(s+K)`` (``g = det J`` with the
            adjugate, :attr:`modulation` in general), and actuator faults through
            ``A tau_f``.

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
        if self.method == "trapezoid" and n > 1:
            # the torque is held over each step while A(q) moves: its part of d p~/dt is
            # int A(q) dt tau_k = dt (A_k + A_{k+1}) / 2 tau_k (else an error first order
            # in dt, dt dA/dt tau / 2); A_{k+1} tau_k from the ingredients at the next state
            nxt = self._ingredients_fn().map(n - 1)(q[1:].T, dq[1:].T, tau[:-1].T, F[1:].T)
            held_next = np.array(nxt[1]).T - np.array(nxt[2]).T
            held = at - ht
            held[:-1] = 0.5 * (held[:-1] + held_next)
            at = ht + held
        P, A, H = np.hstack([pt, p]), np.hstack([at, a]), np.hstack([ht, h])
        with np.errstate(over="ignore", invalid="ignore"):
            # one run of the recursion on the stacked channels [r_F, r_M]
            r = scan(t, P, A, np.concatenate([self.K, self.K]), self.method, None, H)
        k = first_nonfinite(P, A, H, r)
        if k is not None:
            raise overflow_error(k, t, q=q, dq=dq, tau=tau, F=F)
        return r[:, m:], r[:, :m]
