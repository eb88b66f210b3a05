"""Symbolic rigid-body dynamics in CasADi SX, built by walking a Pinocchio model.

The kinetic energy ``T(q, dq)`` and potential energy ``V(q)`` are written as
SX expressions from the model's tree (parents, joint placements, body
inertias, joint axes); everything the residual generators need comes from them
by automatic differentiation:

* generalized momentum ``p = dT/d(dq) = M(q) dq`` (plus effect terms),
* ``dT/dq = C(q, dq)^T dq``,
* gravity ``g(q) = dV/dq``,
* ``M(q) = d²T/d(dq)²`` and the Christoffel Coriolis matrix ``C(q, dq)``,
* frame Jacobians (``LOCAL_WORLD_ALIGNED`` or ``LOCAL``).

Continuous joints take an angle ``q`` (one coordinate per joint, ``nv`` in all).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.model.robots import Robot

__all__ = ["SymbolicDynamics"]


def _skew_np(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


class SymbolicDynamics:
    """CasADi SX dynamics of a :class:`~fditk.robots.Robot` (rigid bodies plus effects).

    Parameters
    ----------
    robot : Robot

    Attributes
    ----------
    q, dq, tau : casadi.SX, (nv, 1)
        Joint positions [rad or m], velocities [rad/s or m/s], commanded torques [N m or N].
    T, V : casadi.SX
        Kinetic [J] and potential [J] energy of the rigid bodies (plus armature).
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        m = robot.model
        nv = m.nv
        self.q = ca.SX.sym("q", nv)
        self.dq = ca.SX.sym("dq", nv)
        self.tau = ca.SX.sym("tau", nv)
        g = np.array(m.gravity.linear)
        # per joint: world rotation R, position p; body velocity (v, w) in local frame
        self._R = [ca.SX.eye(3)]
        self._p = [ca.SX.zeros(3)]
        self._v = [ca.SX.zeros(3)]
        self._w = [ca.SX.zeros(3)]
        T = 0
        V = 0
        subspaces = robot.motion_subspaces()
        for j in range(1, m.njoints):
            jm = m.joints[j]
            iv = jm.idx_v
            kind = robot.joint_kinds[j - 1]
            S = subspaces[j - 1][:, 0]
            qj, dqj = self.q[iv], self.dq[iv]
            place = m.jointPlacements[j]
            R0 = ca.DM(np.array(place.rotation))
            p0 = ca.DM(np.array(place.translation))
            if kind == "prismatic":
                axis = S[:3]
                RJ = ca.DM.eye(3)
                pJ = ca.DM(axis) * qj
            else:
                axis = S[3:]
                K = ca.DM(_skew_np(axis))
                RJ = ca.DM.eye(3) + ca.sin(qj) * K + (1 - ca.cos(qj)) * (K @ K)
                pJ = ca.SX.zeros(3)
            # placement of joint frame i in its parent frame: (R0 RJ, p0 + R0 pJ)
            Rl = R0 @ RJ
            pl = p0 + R0 @ pJ
            par = m.parents[j]
            Rp, pp, vp, wp = self._R[par], self._p[par], self._v[par], self._w[par]
            R = Rp @ Rl
            p = pp + Rp @ pl
            v = Rl.T @ (vp + ca.cross(wp, pl)) + ca.DM(S[:3]) * dqj
            w = Rl.T @ wp + ca.DM(S[3:]) * dqj
            self._R.append(R)
            self._p.append(p)
            self._v.append(v)
            self._w.append(w)
            I = m.inertias[j]
            mass = float(I.mass)
            c = ca.DM(np.array(I.lever))
            Ic = ca.DM(np.array(I.inertia))
            vc = v + ca.cross(w, c)
            T = T + 0.5 * mass * ca.dot(vc, vc) + 0.5 * ca.dot(w, Ic @ w)
            V = V - mass * ca.dot(ca.DM(g), p + R @ c)
        arm = np.array(m.armature)
        T = T + 0.5 * ca.dot(ca.DM(arm) * self.dq, self.dq)
        self.T = T
        self.V = V
        self._cache = {}

    def joint_frame_state(self, j: int):
        """Kinematics of joint ``j``'s frame (Pinocchio joint id, 0 = universe), as SX.

        Returns
        -------
        v, w : casadi.SX (3, 1)
            Linear [m/s] and angular [rad/s] velocity of the frame, in the frame.
        R : casadi.SX (3, 3)
            Rotation of the frame in the world.
        p : casadi.SX (3, 1)
            Position of the frame origin in the world [m].
        """
        return self._v[j], self._w[j], self._R[j], self._p[j]

    # ------------------------------------------------------------ expressions
    @property
    def nv(self) -> int:
        return self.robot.nv

    def _memo(self, key, build):
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    @property
    def p_rigid(self):
        """Rigid-body generalized momentum ``M(q) dq`` (SX, nv)."""
        return self._memo("p_rigid", lambda: ca.gradient(self.T, self.dq))

    @property
    def dT_dq(self):
        """``dT/dq = C(q, dq)^T dq`` (SX, nv), N m."""
        return self._memo("dT_dq", lambda: ca.gradient(self.T, self.q))

    @property
    def gravity(self):
        """Generalized gravity ``g(q) = dV/dq`` (SX, nv), N m."""
        return self._memo("g", lambda: ca.gradient(self.V, self.q))

    @property
    def mass_matrix(self):
        """Joint-space inertia ``M(q)`` (SX, nv x nv), kg m²."""
        return self._memo("M", lambda: ca.jacobian(self.p_rigid, self.dq))

    @property
    def coriolis_matrix(self):
        """Coriolis matrix ``C(q, dq)`` from Christoffel symbols (``dM/dt = C + C^T``)."""
        def build():
            M = self.mass_matrix
            Md = ca.jtimes(M, self.q, self.dq)            # dM/dt
            A = ca.jacobian(M @ self.dq, self.q)          # A_ij = sum_k dM_ik/dq_j dq_k
            return 0.5 * (Md + A - A.T)
        return self._memo("C", build)

    @property
    def beta(self):
        """``beta(q, dq) = g(q) - C(q, dq)^T dq`` (SX, nv), so that ``dp/dt = tau - beta``."""
        return self._memo("beta", lambda: self.gravity - self.dT_dq)

    def effect_terms(self, effects=None, params=None):
        """Momentum and generalized-force terms of the robot's effects.

        Parameters
        ----------
        effects : sequence of Effect, optional
            Defaults to the robot's effects.
        params : dict, optional
            ``{effect index: {parameter name: SX or float}}`` overriding values
            (used to build regressors by differentiation).

        Returns
        -------
        p_extra, f_extra : casadi.SX (nv, 1)
            Added to the momentum ``p`` and to the applied generalized force.
        """
        effects = self.robot.effects if effects is None else effects
        p_extra = ca.SX.zeros(self.nv)
        f_extra = ca.SX.zeros(self.nv)
        for k, e in enumerate(effects):
            values = dict(e.values)
            if params and k in params:
                values.update(params[k])
            dp, df = e.terms(self, values)
            p_extra += dp
            f_extra += df
        return p_extra, f_extra

    @property
    def momentum(self):
        """Total generalized momentum ``p`` (SX, nv): rigid bodies plus effects."""
        return self._memo("p", lambda: self.p_rigid + self.effect_terms()[0])

    @property
    def drift(self):
        """``a(q, dq, tau)`` with ``dp/dt = a + tau_ext``: applied torque plus effect forces minus beta."""
        return self._memo("a", lambda: self.tau + self.effect_terms()[1] - self.beta)

    # ------------------------------------------------------------- kinematics
    def frame_pose(self, frame):
        """World rotation (3x3) and position (3) of a Pinocchio frame (SX)."""
        m = self.robot.model
        fid = self._frame_id(frame)
        f = m.frames[fid]
        j = f.parentJoint
        Rf = ca.DM(np.array(f.placement.rotation))
        pf = ca.DM(np.array(f.placement.translation))
        return self._R[j] @ Rf, self._p[j] + self._R[j] @ pf

    def frame_velocity(self, frame):
        """World-aligned linear and angular velocity of a frame's origin (SX 3, 3)."""
        m = self.robot.model
        f = m.frames[self._frame_id(frame)]
        j = f.parentJoint
        pf = ca.DM(np.array(f.placement.translation))
        R = self._R[j]
        return R @ (self._v[j] + ca.cross(self._w[j], pf)), R @ self._w[j]

    def point_jacobian(self, frame, point=None):
        """Linear Jacobian (SX 3 x nv, world axes) of a point fixed in a frame.

        ``point`` is given in the frame's axes [m] (default its origin); ``J^T F`` is the
        joint torque of a world-axes force ``F`` acting there.
        """
        v, w = self.frame_velocity(frame)
        if point is not None:
            R, _ = self.frame_pose(frame)
            v = v + ca.cross(w, R @ ca.DM(np.asarray(point, dtype=float)))
        return ca.jacobian(v, self.dq)

    def inverse_dynamics(self) -> ca.Function:
        """``(q, dq, ddq) -> tau`` with the effects: ``tau = B^-1 (M_tot ddq + (dp/dq) dq - h)``.

        From ``dp/dt = a(q, dq, tau) = B tau + h``, the drift affine in the torque: ``h``
        is the drift at zero torque and ``B = da/dtau`` (the identity, or the actuator
        gains where the model has them).
        """
        ddq = ca.SX.sym("ddq", self.nv)
        p = self.momentum
        h = ca.substitute(self.drift, self.tau, ca.SX.zeros(self.nv))
        dp = ca.jacobian(p, self.dq) @ ddq + ca.jtimes(p, self.q, self.dq)
        # the drift is affine in the torque (an actuator gain scales it): solve for tau
        B = ca.substitute(ca.jacobian(self.drift, self.tau), self.tau, ca.SX.zeros(self.nv))
        tau = ca.solve(B, dp - h)
        return ca.Function("inverse_dynamics", [self.q, self.dq, ddq], [tau],
                           ["q", "dq", "ddq"], ["tau"])

    def frame_jacobian(self, frame, reference="LOCAL_WORLD_ALIGNED"):
        """Frame Jacobian (SX 6 x nv), rows ``[linear; angular]`` as in Pinocchio.

        Parameters
        ----------
        frame : str or int
            Frame name or id.
        reference : {"LOCAL_WORLD_ALIGNED", "WORLD_ALIGNED", "LOCAL"}
            ``LOCAL_WORLD_ALIGNED``: velocity of the frame origin in world axes;
            ``LOCAL``: the same expressed in the frame's axes.
        """
        v, w = self.frame_velocity(frame)
        J = ca.jacobian(ca.vertcat(v, w), self.dq)
        if reference in ("LOCAL_WORLD_ALIGNED", "WORLD_ALIGNED"):
            return J
        if reference == "LOCAL":
            R, _ = self.frame_pose(frame)
            return ca.vertcat(R.T @ J[:3, :], R.T @ J[3:, :])
        raise ValueError(f"reference must be 'LOCAL_WORLD_ALIGNED' or 'LOCAL', got {reference!r}")

    def _frame_id(self, frame):
        m = self.robot.model
        if isinstance(frame, (int, np.integer)):
            return int(frame)
        if not m.existFrame(frame):
            from fditk.model.robots import RobotModelError
            names = [f.name for f in m.frames]
            raise RobotModelError(f"robot {self.robot.name!r} has no frame {frame!r}; "
                                  f"frames are {names}")
        return m.getFrameId(frame)

    # -------------------------------------------------------------- functions
    def function(self, what: str) -> ca.Function:
        """A named CasADi Function of a quantity.

        ``what`` is one of ``"M"`` (q -> M), ``"g"`` (q -> g), ``"C"`` (q, dq -> C),
        ``"p"`` (q, dq -> p), ``"beta"`` (q, dq -> beta), ``"energy"`` (q, dq -> T, V),
        ``"ingredients"`` (q, dq, tau -> p, a).
        """
        q, dq, tau = self.q, self.dq, self.tau
        table = {
            "M": ([q], [self.mass_matrix], ["q"], ["M"]),
            "g": ([q], [self.gravity], ["q"], ["g"]),
            "C": ([q, dq], [self.coriolis_matrix], ["q", "dq"], ["C"]),
            "p": ([q, dq], [self.momentum], ["q", "dq"], ["p"]),
            "beta": ([q, dq], [self.beta], ["q", "dq"], ["beta"]),
            "energy": ([q, dq], [self.T, self.V], ["q", "dq"], ["T", "V"]),
            "ingredients": ([q, dq, tau], [self.momentum, self.drift],
                            ["q", "dq", "tau"], ["p", "a"]),
        }
        if what not in table:
            raise ValueError(f"unknown quantity {what!r}; choose from {sorted(table)}")
        ins, outs, iname, oname = table[what]
        return ca.Function(what, ins, outs, iname, oname)
