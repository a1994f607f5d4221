"""safetouch — artificial skin, closed-form redundancy and attractor dynamics for safe
physical human-robot interaction (after Iossifidis, "Development of a Haptic Interface
for Safe Human Robot Collaboration", 2014)."""

from safetouch.errors import (
    JointInputError,
    NoFeasibleArmAngleError,
    NoSolutionError,
    PoseInputError,
    RobotDescriptionError,
    SafetouchError,
    SingularPoseError,
    UnknownRobotError,
    UnreachableError,
)
from safetouch.model import Robot, RobotDescription, available_robots, load_robot
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.srs import pose_from_approach

__version__ = "0.1.0"

__all__ = [
    "Capsule",
    "JointInputError",
    "NoFeasibleArmAngleError",
    "NoSolutionError",
    "PoseInputError",
    "Robot",
    "RobotDescription",
    "RobotDescriptionError",
    "SafetouchError",
    "SingularPoseError",
    "Sphere",
    "UnknownRobotError",
    "UnreachableError",
    "__version__",
    "available_robots",
    "load_robot",
    "pose_from_approach",
]
