"""What the robot does with what it feels: goal motion, elbow self-motion, hand guiding,
protective stop — composed by :class:`HapticController` (paper §3)."""

from safetouch.control.config import (
    ISO_TS_15066_QUASI_STATIC_N,
    ControllerConfig,
    load_config,
    parse_config,
)
from safetouch.control.controller import HapticController
from safetouch.control.robot_interface import KinematicRobot, RobotInterface
from safetouch.control.safety import SafetySupervisor
from safetouch.control.types import (
    ControllerStatus,
    JointCommand,
    JointState,
    SafetyEvent,
    SkinInput,
)
from safetouch.errors import CommandRejectedError, ConfigError, TargetError

__all__ = [
    "ISO_TS_15066_QUASI_STATIC_N",
    "CommandRejectedError",
    "ConfigError",
    "ControllerConfig",
    "ControllerStatus",
    "HapticController",
    "JointCommand",
    "JointState",
    "KinematicRobot",
    "RobotInterface",
    "SafetyEvent",
    "SafetySupervisor",
    "SkinInput",
    "TargetError",
    "load_config",
    "parse_config",
]
