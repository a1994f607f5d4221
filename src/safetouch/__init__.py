"""safetouch — artificial skin, closed-form redundancy and attractor dynamics for safe
physical human-robot interaction (after Iossifidis, "Development of a Haptic Interface
for Safe Human Robot Collaboration", 2014)."""

from safetouch.errors import (
    JointInputError,
    RobotDescriptionError,
    SafetouchError,
    UnknownRobotError,
)
from safetouch.model import Robot, RobotDescription, available_robots, load_robot

__version__ = "0.1.0"

__all__ = [
    "JointInputError",
    "Robot",
    "RobotDescription",
    "RobotDescriptionError",
    "SafetouchError",
    "UnknownRobotError",
    "__version__",
    "available_robots",
    "load_robot",
]
