"""Contact points and the links joints move: shared by simulation, FMU plants and detection."""
from __future__ import annotations

import numpy as np

from fditk.model.robots import Robot

__all__ = ["contact_point", "body_frame_of_joint"]


def contact_point(robot: Robot, link: str):
    """Default assumed contact point on a link: its centre of mass (link frame), else 0."""
    I = robot.link_inertias.get(link)
    if I is not None and I.mass > 0:
        return np.array(I.lever)
    return np.zeros(3)


def body_frame_of_joint(robot: Robot, joint: str):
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
