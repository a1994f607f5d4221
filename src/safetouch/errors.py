"""One exception hierarchy for safetouch, rooted in :class:`SafetouchError`.

Errors caused by bad input are also :class:`ValueError` subclasses, so callers that
already catch ``ValueError`` keep working.
"""

from __future__ import annotations


class SafetouchError(Exception):
    """Base class of every error safetouch raises on purpose."""


class FileFieldError(SafetouchError, ValueError):
    """Bad content of a file a user wrote: the message names the file, the field and the
    problem (``source: field: problem``); the three parts are kept as attributes."""

    def __init__(self, source: str, field: str, problem: str) -> None:
        self.source = source
        self.field = field
        self.problem = problem
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {problem}")


class RobotDescriptionError(FileFieldError):
    """A robot description (TOML) is malformed or physically inconsistent.

    The message names the file, the field and what is wrong, e.g.
    ``cora.toml: joint[2].axis: not a unit vector (norm 1.2)``.
    """


class UnknownRobotError(SafetouchError, ValueError):
    """A robot name that is neither a shipped robot nor an existing file."""


class JointInputError(SafetouchError, ValueError):
    """A joint configuration of the wrong shape, or with NaN or inf in it."""


class UnreachableError(SafetouchError, ValueError):
    """A tool pose the SRS arm cannot reach with the given prefix (trunk) angles.

    The wrist centre is farther from the shoulder than upper arm + forearm, or nearer
    than their difference. ``distance`` is how far (m) the shoulder–wrist distance lies
    outside the reachable shell ``[|l_u − l_f|, l_u + l_f]`` (always > 0).
    """

    def __init__(self, message: str, distance: float) -> None:
        self.distance = distance
        super().__init__(message)


class SingularPoseError(SafetouchError, ValueError):
    """A pose on a kinematic singularity where the arm angle is undefined.

    Either the wrist centre sits on the shoulder centre, or the elbow is straight
    (redundancy-circle radius r ≈ 0). ``measure`` is the offending distance (m).
    """

    def __init__(self, message: str, measure: float) -> None:
        self.measure = measure
        super().__init__(message)


class NoSolutionError(SafetouchError, ValueError):
    """No inverse-kinematics branch at the requested arm angle is within the joint limits."""


class NoFeasibleArmAngleError(SafetouchError, ValueError):
    """No arm angle satisfies every constraint (joint limits, wrist rule, obstacles)."""


class PoseInputError(SafetouchError, ValueError):
    """A tool pose of the wrong shape, non-finite, or whose rotation is not orthonormal."""


class SkinError(SafetouchError, ValueError):
    """Bad input to the skin code: a pad index, a touch, a fault or a layout that is wrong.

    The message names the value and what is wrong, e.g. ``Touch.u = 1.5: must lie in [0, 1]``.
    """


class CalibrationError(SkinError):
    """A skin calibration that cannot be fitted, read or applied (names file, pad, field)."""


class SerialLinkError(SafetouchError):
    """The serial link to a skin board failed: the port cannot be opened or was lost."""


class ConfigError(SafetouchError, ValueError):
    """A controller configuration value is missing, unknown or out of range."""


class TargetError(SafetouchError, ValueError):
    """A target pose or position that is malformed or not finite."""


class CommandRejectedError(SafetouchError, ValueError):
    """A joint command that would break the robot's limits or contains NaN/inf."""


class RenderError(SafetouchError):
    """Offscreen rendering is impossible here (no OpenGL backend, or the world will not
    load); callers can skip the rendered parts of a report with the message."""


class ScenarioError(FileFieldError):
    """A scenario file that cannot be read or describes an impossible run.

    The message names the file, the field and what is wrong, e.g.
    ``fig6.toml: start: 7 values, the robot cora has 8 joints``.
    """


class SimulationWarning(SafetouchError):
    """MuJoCo raised a simulation warning (instability, contact overflow …): the run is
    not trustworthy and was stopped."""


class ModelInputError(SafetouchError, ValueError):
    """A bad argument to the model other than a pose or a joint vector: an obstacle
    (``Sphere``/``Capsule`` with a non-finite point or negative radius, or not an
    obstacle at all), a clearance margin, a branch index or a Jacobian frame name."""


class DynamicsError(SafetouchError, ValueError):
    """Bad input to the rigid-body dynamics or the collision observer: a joint vector of
    the wrong shape, an unknown link, a zero direction, a gain or threshold out of range.

    The message names the value and what is wrong, e.g. ``gain * dt = 1.5: must be < 1``.
    """


class UnreachableTargetError(TargetError, UnreachableError):
    """A hand target the arm cannot reach with its trunk (prefix) joints held.

    Both a :class:`TargetError` and an :class:`UnreachableError`: ``distance`` is how far
    (m) the target's wrist centre lies outside the reachable shell around the shoulder.
    """


class ObstacleError(SafetouchError, ValueError, TypeError):
    """An obstacle that is neither a Sphere nor a Capsule, or a packed obstacle array that
    is not (k, 7) (a ``TypeError`` too, for callers that catch the wrong-type case)."""


class MessageError(SafetouchError, ValueError):
    """A value that cannot become a ROS 2 message (wrong shape, a stamp that is not a
    finite time ≥ 0, an unknown type name) or bytes that do not decode as the type."""


class BagError(SafetouchError):
    """A rosbag2 folder that is missing, unreadable or not a bag, or one that cannot be
    written (its folder exists already). The message names the path and the problem."""


class RosLinkError(SafetouchError, ValueError):
    """The Zenoh / rmw_zenoh link: a malformed endpoint, topic name or attachment, or a
    router that cannot be reached or started. The message names the value and the problem."""


class LiveError(SafetouchError, OSError):
    """The live app cannot start: its port is taken (the message names host and port)."""


class RobotConnectionError(SafetouchError, OSError):
    """A hardware robot that cannot be reached, refuses the connection, lost it mid-run or
    ended the motion with an error (reflex, protocol violation). The message names the
    host and what happened; the controller is stopped when this is raised in a run."""


class NotClosedFormError(SafetouchError, ValueError):
    """The robot's arm is not SRS (its robot file has ``arm.joints``, not ``arm.srs``), so
    the closed-form IK, the redundancy circle and the feasible arm angles do not apply."""


class SweepError(SafetouchError, ValueError):
    """A validation campaign (``safetouch sweep``) that cannot run: a malformed family
    file (the message names the file and the field), an output folder that holds another
    sweep, a missing optional backend (Ray)."""
