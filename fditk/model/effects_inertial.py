"""Inertial effects: a payload at the flange and corrections of a link's inertial
parameters (both keep the corrected bodies physically possible)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import EffectError
from fditk.model.effect_base import Domain, Effect, Param

__all__ = ["Payload", "LinkInertia", "pseudo_inertia", "pseudo_inertia_min_eig",
           "body_parameters"]


class Payload(Effect):
    """A payload (point mass, optionally with inertia) carried by the last link.

    Parameters
    ----------
    mass : float, kg
        Positive (a model that carries more than the robot needs lighter links, not a
        negative payload: try the link inertial corrections).
    com : (3,) sequence, m
        Centre of mass in the last link's (last joint's) frame, each coordinate within 2 m.
    inertia : (6,) sequence, kg m², optional
        ``ixx, ixy, ixz, iyy, iyz, izz`` about the centre of mass, default 0.
    """

    name = "payload"
    title = "a payload"
    parameters = {"mass": Param("kg", Domain(
        0.0, low_open=True, why="a payload has a positive mass (give it, e.g. payload=1.2); a "
        "model heavier than the robot needs lighter links, not a negative payload"), null=0.0),
                  "com": Param("m", Domain(-2.0, 2.0, why="a payload sits on the link",
                                           why_high="a payload sits on the link"),
                               default=[0.0, 0.0, 0.0], size=3),
                  "inertia": Param("kg m^2", default=[0.0] * 6, size=6, reported=False)}
    main_parameter = "mass"
    linear_names = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    per_joint = False
    acts_on = "robot"
    priority = 6

    def __init__(self, joint=None, **values):
        for k, size, what in (("com", 3, "[x, y, z] m"),
                              ("inertia", 6, "ixx, ixy, ixz, iyy, iyz, izz")):
            if k in values:
                v = np.asarray(values[k], float).reshape(-1)
                if v.size != size:
                    raise EffectError(f"payload: {k} must have {size} values {what}, got "
                                      f"{v.size}")
                values[k] = [float(x) for x in v]
        super().__init__(None, **values)
        self.values["com"] = [float(x) for x in self.values["com"]]
        self.values["inertia"] = [float(x) for x in self.values["inertia"]]

    @classmethod
    def estimated_parameters(cls) -> tuple:
        """All three: the fit gives the ten inertial parameters (``inertia`` unreported)."""
        return ("mass", "com", "inertia")

    def to_linear(self, values):
        """All ten inertial parameters: ``m, m c, I_origin`` (inertia about the link origin)."""
        m = values["mass"]
        c = np.asarray(values["com"], float)
        Ic = _sym3(values["inertia"])
        Io = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        return [m, *(m * c), Io[0, 0], Io[0, 1], Io[0, 2], Io[1, 1], Io[1, 2], Io[2, 2]]

    def problems(self):
        out = super().problems()
        if not out:
            lam = pseudo_inertia_min_eig(self.to_linear(self.values))
            m = self.values["mass"]
            scale = m * (1.0 + float(np.dot(self.values["com"], self.values["com"])))
            if lam < -1e-6 * scale:
                out.append("the inertia about the centre of mass is not that of a physical "
                           f"body (pseudo-inertia eigenvalue {lam:.3g} < 0: each principal "
                           "moment must not exceed the sum of the other two)")
        return out

    @classmethod
    def linear_bounds(cls, **fixed):
        lo = np.full(10, -np.inf)
        lo[0] = 0.0
        return lo, np.full(10, np.inf)

    @classmethod
    def inertial_body(cls, robot, joint):
        """The payload alone is a physical body (its pseudo-inertia PSD, mass >= 0)."""
        return list(range(10)), np.zeros(10)

    @classmethod
    def admissible_linear(cls, theta):
        """A centre of mass within 2 m of the link (else it is a first-moment error)."""
        return bool(np.linalg.norm(np.asarray(theta[1:4], float)) <= 2.0 * abs(theta[0]))

    @classmethod
    def std_from_linear(cls, theta, sd):
        m = float(theta[0])
        return {"mass": float(sd[0]),
                "com": [float(s / abs(m)) if abs(m) > 1e-9 else float("inf") for s in sd[1:4]]}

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
    def linear_terms(cls, dyn, joint, theta, **fixed):
        """Terms linear in ``(m, m c, I_origin)``."""
        return cls.body_terms(dyn, theta[:4], theta[4:10])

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
        v, w, R, p = dyn.joint_frame_state(j)
        a = inertia_origin
        Io = ca.vertcat(ca.horzcat(a[0], a[1], a[2]), ca.horzcat(a[1], a[3], a[4]),
                        ca.horzcat(a[2], a[4], a[5]))
        T = 0.5 * m * ca.dot(v, v) + ca.dot(v, ca.cross(w, h)) + 0.5 * ca.dot(w, Io @ w)
        g = ca.DM(np.array(dyn.robot.model.gravity.linear))
        V = -ca.dot(g, m * p + R @ h)
        return ca.gradient(T, dyn.dq), ca.gradient(T, dyn.q) - ca.gradient(V, dyn.q)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        th = np.asarray(theta, float)
        m = float(th[0])
        c = th[1:4] / m if abs(m) > 1e-12 else np.zeros(3)
        if th.size < 10:
            return cls(mass=m, com=[float(x) for x in c])
        Io = _sym3(th[4:10])
        Ic = Io - m * (c @ c * np.eye(3) - np.outer(c, c))
        return cls(mass=m, com=[float(x) for x in c],
                   inertia=[Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]])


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
    title = "a link inertia error"
    parameters = {"mass": Param("kg", null=0.0),
                  "first_moment": Param("kg m", default=[0.0] * 3, size=3),
                  "inertia": Param("kg m^2", default=[0.0] * 6, size=6)}
    main_parameter = "mass"
    linear_names = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    acts_on = "supports"
    priority = 7

    @classmethod
    def estimated_parameters(cls) -> tuple:
        """All three: the fit gives the ten inertial parameters."""
        return ("mass", "first_moment", "inertia")

    def to_linear(self, values):
        return [values["mass"], *values["first_moment"], *values["inertia"]]

    @classmethod
    def inertial_body(cls, robot, joint):
        """The URDF body moved by ``joint`` plus the correction stays physical."""
        return list(range(10)), body_parameters(robot, joint)

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        j = dyn.robot.joint_index(joint) + 1
        return Payload.body_terms(dyn, theta[:4], theta[4:10], joint_id=j)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        th = [float(x) for x in theta]
        th += [0.0] * (10 - len(th))          # (m, m c) alone: no inertia correction
        return cls(joint, mass=th[0], first_moment=th[1:4], inertia=th[4:10])


def _sym3(a):
    ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in a)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def pseudo_inertia(x) -> np.ndarray:
    """The 4x4 pseudo-inertia ``[[tr(I)/2 1 - I, m c], [(m c)^T, m]]`` of a body's ten
    parameters ``x = (m, m c, I_origin)`` (Wensing, Kim and Slotine 2017): the body is
    physically possible iff it is positive semi-definite."""
    x = np.asarray(x, float)
    Io = _sym3(x[4:10])
    P = np.zeros((4, 4))
    P[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    P[:3, 3] = P[3, :3] = x[1:4]
    P[3, 3] = x[0]
    return P


def pseudo_inertia_min_eig(x) -> float:
    """Smallest eigenvalue of :func:`pseudo_inertia` (>= 0: a physical body)."""
    return float(np.linalg.eigvalsh(pseudo_inertia(x)).min())


def body_parameters(robot, joint) -> np.ndarray:
    """The ten parameters ``(m, m c, I_origin)`` of the URDF body moved by ``joint`` in its
    joint frame (all links rigidly attached to it)."""
    jid = robot.model.getJointId(joint)
    nom = robot.model.inertias[jid]
    m0 = float(nom.mass)
    c0 = np.array(nom.lever)
    I0 = np.array(nom.inertia) + m0 * (c0 @ c0 * np.eye(3) - np.outer(c0, c0))
    return np.concatenate([[m0], m0 * c0, [I0[0, 0], I0[0, 1], I0[0, 2], I0[1, 1], I0[1, 2],
                                           I0[2, 2]]])
