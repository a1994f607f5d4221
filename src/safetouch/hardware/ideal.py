"""An ideal robot behind the hardware protocol, answering at 1 kHz by the wall clock.

:class:`PacedRobot` is what ``safetouch drive`` needs of a robot (``start``, ``stop``,
``restart_timing``, ``read_state``, ``send``, ``timing``) with no robot and no simulator
behind it: each command is applied exactly (a
:class:`~safetouch.control.robot_interface.KinematicRobot`, which also checks it against
the limits), and :meth:`~PacedRobot.read_state` waits for the next tick of a 1 ms wall
clock, as a robot's ``readOnce`` does. So :func:`~safetouch.sim.drive.drive_scenario` runs
its very loop against it, and the loop's own share of each cycle
(:class:`~safetouch.hardware.timing.LoopClock`) is measured without a simulator's jitter
(``benchmarks/bench_franka.py``, ``tests/hardware/test_ideal.py``). Ticks that pass while
the loop is busy are missed cycles, as on a robot.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import ArrayLike

from safetouch.control.robot_interface import KinematicRobot
from safetouch.control.types import JointCommand, JointState
from safetouch.hardware.timing import PERIOD_S, LoopClock, LoopTiming
from safetouch.model.robot import Robot


class PacedRobot:
    """An ideal arm at ``q0`` whose cycles are ticks of a wall clock.

    Args:
        robot: the robot model (limits, joint count).
        q0: (n,) the joints at the start (rad).
        period: the tick (s); None: no waiting at all (as fast as the loop runs, one tick
            per cycle — for tests).
    """

    def __init__(self, robot: Robot, q0: ArrayLike, period: float | None = PERIOD_S) -> None:
        self.robot = robot
        self.period = period
        self._arm = KinematicRobot(robot, q0)
        self._clock = LoopClock(period or PERIOD_S)
        self._tick = 0  # robot cycles since start()
        self._next = 0.0  # wall time (s) of the next tick
        self._state: JointState | None = None
        self._fresh = False
        self._zero = np.zeros(robot.dof)

    def start(self) -> JointState:
        """Start the clock; the first state."""
        self._next = time.perf_counter()
        return self.read_state()

    def stop(self) -> None:
        """Nothing to brake: the ideal arm stops where its last command put it."""

    def restart_timing(self) -> None:
        """Start the timing figures afresh (at the scenario's start)."""
        self._clock.restart()

    def timing(self) -> LoopTiming:
        """The loop's period, compute and busy percentiles and missed ticks so far."""
        return self._clock.timing()

    def read_state(self) -> JointState:
        """The arm at the next tick (waits for it; a second call before :meth:`send`
        returns the same state). ``tau`` is zero."""
        if self._fresh and self._state is not None:
            return self._state
        self._clock.waiting()
        if self.period is None:
            self._tick += 1
        else:
            now = time.perf_counter()
            if now < self._next:  # the next tick is ahead: wait for it
                late = 0
                time.sleep(self._next - now)
            else:  # it has passed (and ``late`` more since): the newest one, at once
                late = math.floor((now - self._next) / self.period)
            self._tick += 1 + late
            self._next += (1 + late) * self.period
        t = self._tick * (self.period or PERIOD_S)
        self._clock.read(t)
        s = self._arm.read_state()
        self._state = JointState(t, s.q, s.qd, self._zero)
        self._fresh = True
        return self._state

    def send(self, command: JointCommand) -> None:
        """Apply ``command`` exactly (checked against the limits).

        Raises:
            CommandRejectedError: NaN/inf, or outside position or velocity limits.
        """
        self._clock.write()
        self._arm.send(command)
        self._fresh = False
