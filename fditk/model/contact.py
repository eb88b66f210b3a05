"""Contact points, their Jacobians and the links joints move: shared by simulation, FMU
plants, detection and isolability."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import RobotModelError
from fditk.model.robots import Robot

__all__ = ["contact_point", "contact_jacobian", "body_frame_of_joint"]


def contact_point(robot: Robot, link: str) -> np.ndarray:
    """Default assumed contact point on a link: its centre of mass, else its origin.

    A link's origin lies on its own joint axis, where a force makes no torque on that
    joint; the centre of mass usually does not.  When it does too (URDFs that put the
    inertial origin on the joint axis, e.g. the UR5's shoulder and wrist links: a collision
    there would be invisible to the link's own joint, on ``shoulder_link`` to every joint),
    the point is moved off the axis by the link's radius of gyration about the axis,
    ``sqrt(a^T I_c a / m)`` (where its mass is, on average), but at most half the link's
    length (the distance from its joint to the farthest joint or frame it carries: URDF
    inertias of simple shapes can be far off), towards the next joint's origin if that lies
    off the axis, else along the link frame's axis most perpendicular to the joint axis.

    Returns
    -------
    (3,) array, m
        In the link frame's axes.
    """
    I = robot.link_inertias.get(link)
    if I is None or not I.mass > 0:
        return np.zeros(3)
    c = np.array(I.lever, float)
    own = _own_axis(robot, link)
    if own is None:
        return c
    axis, origin, children = own
    d = c - origin
    if np.linalg.norm(d - (d @ axis) * axis) >= 1e-3:
        return c
    rg = float(np.sqrt(max(axis @ np.asarray(I.inertia, float) @ axis, 0.0) / I.mass))
    length = max((float(np.linalg.norm(x - origin)) for x in children), default=0.0)
    if length > 0:
        rg = min(rg, 0.5 * length)
    n = None
    for x in children:
        x = x - origin
        perp = x - (x @ axis) * axis
        if np.linalg.norm(perp) > 1e-3:
            n = perp / np.linalg.norm(perp)
            break
    if n is None:
        e = np.eye(3)[int(np.argmin(np.abs(axis)))]
        n = e - (e @ axis) * axis
        n /= np.linalg.norm(n)
    return c + rg * n


def _own_axis(robot: Robot, link: str):
    """``(axis, origin, children)`` of the revolute joint that moves ``link``, in the link
    frame's axes [m]: unit axis, a point on it, the origins of its child joints and of the
    other frames on the joint; None for a
    link on the base or a non-revolute joint."""
    m = robot.model
    if not m.existFrame(link):
        return None
    f = m.frames[m.getFrameId(link)]
    jid = f.parentJoint
    if jid == 0:
        return None
    jm = m.joints[jid]
    jd = jm.createData()
    import pinocchio as pin

    jm.calc(jd, pin.neutral(m))
    S = np.array(jd.S, float).reshape(6, -1)
    if S.shape[1] != 1 or np.linalg.norm(S[3:, 0]) < 1e-9:
        return None
    R, p = f.placement.rotation, f.placement.translation
    axis = R.T @ (S[3:, 0] / np.linalg.norm(S[3:, 0]))
    origin = -R.T @ p
    children = [R.T @ (np.array(m.jointPlacements[k].translation) - p)
                for k in range(1, m.njoints) if m.parents[k] == jid]
    children += [R.T @ (np.array(g.placement.translation) - p) for g in m.frames
                 if g.parentJoint == jid and g.name != link]
    return axis, origin, children


def contact_jacobian(robot: Robot, link: str, point=None) -> ca.Function:
    """Linear Jacobian of a contact point on a link, as a CasADi function of ``q``.

    ``J_c(q)^T F`` is the joint torque [N m] of a world-axes force ``F`` [N] acting at the
    point (the collision model ``r ≈ J_c^T F_c`` of the momentum residual).

    Parameters
    ----------
    robot : Robot
    link : str
        A frame of the robot (a link name).
    point : (3,) array, m, optional
        Contact point in the link frame's axes; default :func:`contact_point` (the
        link's centre of mass, else its origin).

    Returns
    -------
    casadi.Function
        ``Jc(q) -> J``: ``q`` the ``(nv,)`` joint positions, ``J`` the ``(3, nv)``
        Jacobian in world axes [m/rad].  Call it with a NumPy array; ``np.array(...)`` of
        the result is the NumPy matrix.

    Raises
    ------
    RobotModelError
        ``link`` is not a frame of the robot.
    """
    from fditk.model.dynamics import SymbolicDynamics

    if not robot.model.existFrame(link):
        raise RobotModelError(f"robot {robot.name!r} has no link {link!r}; links: "
                              f"{', '.join(robot.link_names())}")
    if point is None:
        point = contact_point(robot, link)
    point = np.asarray(point, float)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise RobotModelError(f"contact point on {link!r} must be 3 finite numbers [m], got "
                              f"{point!r}")
    dyn = SymbolicDynamics(robot)
    return ca.Function("Jc", [dyn.q], [dyn.point_jacobian(link, point)], ["q"], ["J"])


def body_frame_of_joint(robot: Robot, joint: str) -> str:
    """Name of the link (BODY frame) a joint moves."""
    import pinocchio as pin

    m = robot.model
    jid = m.getJointId(joint)
    best = None
    for f in m.frames:
        if f.parentJoint == jid and f.type == pin.FrameType.BODY:
            if np.allclose(f.placement.homogeneous, np.eye(4)):
                return f.name
            best = best or f.name
    return best or joint
