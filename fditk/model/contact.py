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
    joint; the centre of mass does not.

    Returns
    -------
    (3,) array, m
        In the link frame's axes.
    """
    I = robot.link_inertias.get(link)
    if I is not None and I.mass > 0:
        return np.array(I.lever)
    return np.zeros(3)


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
