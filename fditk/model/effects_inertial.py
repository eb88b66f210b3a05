"""Inertial effects: a payload at the flange and corrections of a link's inertial
parameters (both keep the corrected bodies physically possible)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import EffectError
from fditk.model.effect_base import Domain, Effect, Param

__all__ = ["Payload", "LinkInertia"]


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
    linear_names = ("mass", "mx", "my", "mz")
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

    def to_linear(self, values):
        m = values["mass"]
        return [m] + [m * c for c in values["com"]]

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
    title = "a link inertia error"
    parameters = {"mass": Param("kg", null=0.0),
                  "first_moment": Param("kg m", default=[0.0] * 3, size=3),
                  "inertia": Param("kg m^2", default=[0.0] * 6, size=6)}
    main_parameter = "mass"
    linear_names = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    acts_on = "supports"
    priority = 7

    def to_linear(self, values):
        return [values["mass"], *values["first_moment"], *values["inertia"]]

    @classmethod
    def linear_terms(cls, dyn, joint, theta, **fixed):
        j = dyn.robot.joint_index(joint) + 1
        return Payload.body_terms(dyn, theta[:4], theta[4:10], joint_id=j)

    @classmethod
    def from_linear(cls, joint, theta, **fixed):
        th = [float(x) for x in theta]
        return cls(joint, mass=th[0], first_moment=th[1:4], inertia=th[4:10])


def _sym3(a):
    ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in a)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
