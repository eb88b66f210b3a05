"""Robots known by short name: the fixed-base arms of example-robot-data."""
from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from fditk.errors import RobotModelError

__all__ = ["ROBOTS", "robots_dir"]


@dataclass(frozen=True)
class _RobotEntry:
    path: str                 # relative to example-robot-data's robots folder
    lock: tuple = ()          # joints locked by default (grippers, fingers)
    description: str = ""


#: Short names of the fixed-base arms shipped by example-robot-data.
ROBOTS: dict[str, _RobotEntry] = {
    "panda": _RobotEntry("panda_description/urdf/panda.urdf",
                         ("panda_finger_joint1", "panda_finger_joint2"),
                         "Franka Emika Panda, 7-joint arm (fingers locked)"),
    "ur3": _RobotEntry("ur_description/urdf/ur3_robot.urdf", (), "Universal Robots UR3"),
    "ur5": _RobotEntry("ur_description/urdf/ur5_robot.urdf", (), "Universal Robots UR5"),
    "ur10": _RobotEntry("ur_description/urdf/ur10_robot.urdf", (), "Universal Robots UR10"),
    "xarm7": _RobotEntry("xarm_description/urdf/xarm7.urdf", (), "UFactory xArm 7"),
    "z1": _RobotEntry("z1_description/urdf/z1.urdf", ("jointGripper",),
                      "Unitree Z1, 6-joint arm (gripper locked)"),
    "so100": _RobotEntry("so_arm_description/urdf/so100.urdf", ("gripper",),
                         "SO-100 arm, 5 joints (gripper locked)"),
    "so101": _RobotEntry("so_arm_description/urdf/so101.urdf", ("gripper",),
                         "SO-101 arm, 5 joints (gripper locked)"),
    "kinova": _RobotEntry("kinova_description/robots/kinova.urdf", (),
                          "Kinova Jaco 2 (j2s6s200), continuous joints"),
    "double_pendulum": _RobotEntry("double_pendulum_description/urdf/double_pendulum.urdf", (),
                                   "double pendulum, 2 revolute joints"),
    "double_pendulum_continuous": _RobotEntry(
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf", (),
        "double pendulum, 2 continuous joints"),
    "finger_edu": _RobotEntry("finger_edu_description/robots/finger_edu.urdf", (),
                              "TriFinger finger (edu), 3 joints"),
    "asr_twodof": _RobotEntry("asr_twodof_description/urdf/TwoDofs.urdf", (),
                              "ASR planar two-DoF arm"),
    "talos_left_arm": _RobotEntry("talos_data/robots/talos_left_arm.urdf",
                                  ("gripper_left_joint",), "TALOS left arm (gripper locked)"),
}


def robots_dir() -> Path:
    """Folder holding example-robot-data's URDFs (``.../example-robot-data/robots``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover - install issue
        raise RobotModelError(
            "example-robot-data is not installed: `pip install example-robot-data`, "
            "or pass a URDF path instead of a robot name") from exc
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
