"""What the robot is and how it moves: description, Lie maps, kinematics, exports."""

from safetouch.model.description import (
    CapsuleSpec,
    CuffSpec,
    JointSpec,
    LinkSpec,
    RobotDescription,
    load_description,
    parse_description,
)
from safetouch.model.robot import Robot, available_robots, load_robot

__all__ = [
    "CapsuleSpec",
    "CuffSpec",
    "JointSpec",
    "LinkSpec",
    "Robot",
    "RobotDescription",
    "available_robots",
    "load_description",
    "load_robot",
    "parse_description",
]
