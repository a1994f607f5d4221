"""The robot seen by a controller: read the joint state, send a command.

:class:`KinematicRobot` applies commands ideally (no dynamics), so control can be tested
without physics; the MuJoCo robot and hardware drivers implement the same protocol.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from safetouch.control.types import JointCommand, JointState
from safetouch.errors import CommandRejectedError
from safetouch.model.kinematics import check_q
from safetouch.model.robot import Robot


class RobotInterface(Protocol):
    """What a controller needs of a robot."""

    def read_state(self) -> JointState:
        """The measured joint state now."""
        ...

    def send(self, command: JointCommand) -> None:
        """Apply a joint command for the next period."""
        ...


class KinematicRobot:
    """An ideal robot: the next measured state is exactly the last command.

    It still checks every command against the limits (a controller bug must not pass
    silently) and records the commands for inspection.

    Args:
        robot: the robot model (limits).
        q0: (n,) initial joint positions (rad).
        t0: initial time (s).
        record: keep every command in :attr:`history`.
    """

    def __init__(self, robot: Robot, q0: ArrayLike, t0: float = 0.0, record: bool = False):
        self.robot = robot
        q = check_q(q0, robot.dof, "q0").copy()
        if not robot.within_limits(q):
            raise CommandRejectedError(f"q0 is outside the joint limits: {q}")
        self._state = JointState(t0, q, np.zeros(robot.dof))
        self.history: list[JointCommand] = []
        self._record = record
        tol = 1e-9
        # The limits with the tolerance, each cycle's one check (``send``) compares against
        self._lo, self._hi = robot.lower - tol, robot.upper + tol
        self._v = robot.velocity_limit + tol
        # finite limits (a robot file's always are) already refuse ±inf; others need the check
        self._unbounded = not np.isfinite(np.concatenate([self._lo, self._hi, self._v])).all()

    def read_state(self) -> JointState:
        """The state the last command produced."""
        return self._state

    def send(self, command: JointCommand) -> None:
        """Apply ``command`` ideally after checking it.

        A NaN fails every comparison and ±inf fails a finite limit, so the one test
        ``lower − tol ≤ q ≤ upper + tol and |qd| ≤ v_max + tol`` (tol = 1e-9) passes only
        finite commands inside the limits (for a robot with an infinite limit, built in
        code, finiteness is checked as well); the cause is looked up when it fails.

        Raises:
            CommandRejectedError: NaN/inf, or outside position or velocity limits.
        """
        q, qd = np.asarray(command.q, float), np.asarray(command.qd, float)
        if q.shape != (self.robot.dof,) or qd.shape != (self.robot.dof,):
            raise CommandRejectedError(f"command shapes {q.shape}, {qd.shape}")
        inside = ((q >= self._lo) & (q <= self._hi) & (np.abs(qd) <= self._v)).all()
        if self._unbounded:
            inside = inside and np.isfinite(q).all() and np.isfinite(qd).all()
        if not inside:
            if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                raise CommandRejectedError("command contains NaN or inf")
            if np.any(q < self._lo) or np.any(q > self._hi):
                raise CommandRejectedError(f"position outside limits: {q}")
            raise CommandRejectedError(f"velocity outside limits: {qd}")
        self._state = JointState(command.t, q.copy(), qd.copy())
        if self._record:
            self.history.append(command)
