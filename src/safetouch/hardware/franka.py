"""A Franka Emika Panda through libfranka's Python bindings (``pylibfranka``, extra ``franka``).

:class:`FrankaRobot` is a :class:`~safetouch.control.robot_interface.RobotInterface`:
:meth:`~FrankaRobot.read_state` blocks in ``readOnce`` until the robot's next 1 kHz
cycle, :meth:`~FrankaRobot.send` answers it with ``writeOnce`` — libfranka's active
joint-velocity control (``start_joint_velocity_control``), so the controller's own loop
is the 1 kHz loop. The velocity sent is the command's velocity plus a position
correction, q̇_send = q̇_cmd + K_p (q_cmd − q), inside the velocity limits, so the arm
tracks the commanded joint path, not only its slope.

Safety on the robot's side: libfranka's collision reflex thresholds are set at
:meth:`~FrankaRobot.connect` (``set_collision_behavior``); a robot found in reflex mode
is recovered (``automatic_error_recovery``). On ours: the robot's external-torque
estimate ``tau_ext_hat_filtered`` (its start value removed) replaces the whole-arm
collision monitor's momentum residual (:class:`ExternalTorqueObserver`). A lost
connection or a control exception becomes a :class:`~safetouch.errors.RobotConnectionError`
naming the host; :meth:`~FrankaRobot.stop` brakes at half the acceleration limits and
ends the motion (``motion_finished``) — what Ctrl-C and the end of a run call.

Each cycle's wall-clock period, our own share of it (from ``readOnce`` returning to
``writeOnce``: the controller's step; ``drive`` steps the shadow world and decodes its
skin after the write), all our work in a cycle (busy: from ``readOnce`` returning to the
next ``readOnce``) and the robot's own clock are kept
(:class:`~safetouch.hardware.timing.LoopClock`): :meth:`timing` gives their percentiles
and the missed cycles (robot time steps beyond 1 ms). On a real arm the period is the
robot's 1 ms and both shares must stay below it; against a simulator the period is the
simulator's tick (``benchmarks/bench_franka.py`` measures both).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from safetouch.control.collision import MomentumObserver
from safetouch.control.types import JointCommand, JointState
from safetouch.errors import RobotConnectionError
from safetouch.hardware.timing import PERIOD_S, LoopClock, LoopTiming
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

__all__ = [
    "FORCE_REFLEX",
    "PERIOD_S",
    "POSITION_GAIN",
    "STOP_CYCLES_MAX",
    "TORQUE_REFLEX_NM",
    "ExternalTorqueObserver",
    "FrankaRobot",
    "LoopTiming",
    "install_external_torque",
]

TORQUE_REFLEX_NM = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
"""Joint-torque collision reflex thresholds set on the robot (N·m), libfranka's examples'."""
FORCE_REFLEX = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
"""Cartesian collision reflex thresholds set on the robot (N, N·m)."""
POSITION_GAIN = 10.0
"""K_p of the position correction added to the commanded velocity (1/s)."""
STOP_CYCLES_MAX = 3000
"""At most this many cycles (3 s) of braking in :meth:`FrankaRobot.stop`."""


def _pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError as e:  # pragma: no cover - the extra is in the dev lock
        raise RobotConnectionError(
            "the Franka backend needs pylibfranka: pip install 'safetouch[franka]'"
        ) from e
    return pylibfranka


class FrankaRobot:
    """A Panda (or FR3) at ``host``, driven by joint velocities at 1 kHz.

    Args:
        robot: the robot model (``load_robot("panda")``): limits and joint count.
        host: the robot's IP address or host name (the Control unit's, for a real arm).
        realtime: require a real-time kernel (libfranka's ``kEnforce``); False for a
            simulator on an ordinary machine (``kIgnore``).
        torque_reflex, force_reflex: the robot's collision reflex thresholds.

    Use as a context manager, or :meth:`connect` / :meth:`start` / :meth:`stop` /
    :meth:`close` in turn.
    """

    def __init__(
        self,
        robot: Robot,
        host: str,
        *,
        realtime: bool = True,
        torque_reflex: tuple[float, ...] = TORQUE_REFLEX_NM,
        force_reflex: tuple[float, ...] = FORCE_REFLEX,
    ) -> None:
        self.robot = robot
        self.host = host
        self.realtime = realtime
        self.torque_reflex = tuple(float(x) for x in torque_reflex)
        self.force_reflex = tuple(float(x) for x in force_reflex)
        self._pf: Any = None
        self._robot: Any = None
        self._ctrl: Any = None
        self._state: JointState | None = None
        self._fresh = False  # the last read has not been answered by a write yet
        self._qd_sent = np.zeros(robot.dof)
        self._qd_next = np.zeros(robot.dof)  # send()'s buffer
        self._qd_high = np.array(robot.velocity_limit, dtype=float)
        self._qd_low = -self._qd_high
        self.tau_ext = np.zeros(robot.dof)
        """(n,) the robot's last ``tau_ext_hat_filtered`` (N·m)."""
        self._clock = LoopClock(PERIOD_S)

    # --- connection ---------------------------------------------------------------

    def _fail(self, what: str, e: BaseException) -> RobotConnectionError:
        return RobotConnectionError(f"Franka at {self.host!r}: {what}: {e}")

    def connect(self) -> None:
        """Connect, recover from a reflex if needed, and set the collision thresholds.

        Raises:
            RobotConnectionError: the robot cannot be reached or refuses the connection.
        """
        pf = self._pf = _pylibfranka()
        rt = pf.RealtimeConfig.kEnforce if self.realtime else pf.RealtimeConfig.kIgnore
        try:
            self._robot = pf.Robot(self.host, rt)
            state = self._robot.read_once()
            if state.robot_mode == pf.RobotMode.Reflex:
                self._robot.automatic_error_recovery()
            self._robot.set_collision_behavior(
                list(self.torque_reflex),
                list(self.torque_reflex),
                list(self.force_reflex),
                list(self.force_reflex),
            )
        except (pf.FrankaException, RuntimeError) as e:
            self._robot = None
            raise self._fail("cannot connect", e) from e

    def start(self) -> JointState:
        """Start joint-velocity control; returns the first measured state.

        Raises:
            RobotConnectionError: not connected, or the robot refuses to move.
        """
        if self._robot is None:
            self.connect()
        pf = self._pf
        try:
            self._ctrl = self._robot.start_joint_velocity_control(pf.ControllerMode.JointImpedance)
        except (pf.FrankaException, RuntimeError) as e:
            raise self._fail("cannot start joint velocity control", e) from e
        return self.read_state()

    # --- the RobotInterface -------------------------------------------------------

    def read_state(self) -> JointState:
        """Wait for the robot's next cycle and return its state (``tau`` = τ_J, the
        measured joint torques; :attr:`tau_ext` = its external-torque estimate). A second
        call before :meth:`send` returns the same state (one read per cycle).

        Raises:
            RobotConnectionError: the connection is lost or the robot stopped on an error.
        """
        if self._fresh and self._state is not None:
            return self._state
        if self._ctrl is None:
            raise RobotConnectionError(f"Franka at {self.host!r}: control is not started")
        pf, clock = self._pf, self._clock
        clock.waiting()
        try:
            s, _ = self._ctrl.readOnce()
        except (pf.FrankaException, RuntimeError) as e:
            self._ctrl = None
            self._recover()
            raise self._fail("connection lost or motion aborted", e) from e
        clock.read(float(s.time.to_sec()))
        self.tau_ext = np.array(s.tau_ext_hat_filtered, dtype=float)
        self._state = JointState(
            clock.robot_time,
            np.array(s.q, dtype=float),
            np.array(s.dq, dtype=float),
            np.array(s.tau_J, dtype=float),
        )
        self._fresh = True
        return self._state

    def send(self, command: JointCommand) -> None:
        """Answer this cycle with the command's velocity plus the position correction."""
        state, qd = self._state, self._qd_next
        np.subtract(command.q, command.q if state is None else state.q, out=qd)
        qd *= POSITION_GAIN
        qd += command.qd
        np.clip(qd, self._qd_low, self._qd_high, out=qd)
        self._write(qd)

    def _write(self, qd: FloatArray, finished: bool = False) -> None:
        pf = self._pf
        if self._ctrl is None:
            raise RobotConnectionError(f"Franka at {self.host!r}: control is not running")
        cmd = pf.JointVelocities(qd.tolist())
        if finished:
            cmd.motion_finished = True
        self._clock.write()
        try:
            self._ctrl.writeOnce(cmd)
        except (pf.FrankaException, RuntimeError) as e:
            self._ctrl = None
            self._recover()
            raise self._fail("command rejected", e) from e
        self._qd_sent[:] = qd
        self._fresh = False

    def _recover(self) -> None:
        """After an aborted motion: let the robot recover if it still answers."""
        pf = self._pf
        try:
            if self._robot is not None:
                self._robot.automatic_error_recovery()
        except (pf.FrankaException, RuntimeError):
            pass  # unreachable: the error that brought us here is the one to report

    # --- stopping -----------------------------------------------------------------

    def stop(self) -> None:
        """Brake to standstill at half the acceleration limits and end the motion.

        Safe to call at any time (nothing to do when control is not running). The
        braking cycles are left out of :meth:`timing`: it speaks of the controller's."""
        if self._ctrl is None:
            return
        kept = self._clock.mark()
        step = 0.5 * self.robot.acceleration_limit * PERIOD_S
        qd = self._qd_sent.copy()
        try:
            for _ in range(STOP_CYCLES_MAX):
                if not np.any(qd):
                    break
                self.read_state()
                qd = np.sign(qd) * np.maximum(np.abs(qd) - step, 0.0)
                self._write(qd)
            self.read_state()
            self._write(np.zeros(self.robot.dof), finished=True)
        finally:
            self._clock.rewind(kept)
        self._ctrl = None

    def close(self) -> None:
        """Stop (if moving) and drop the connection."""
        try:
            self.stop()
        finally:
            self._ctrl = None
            self._robot = None

    def __enter__(self) -> FrankaRobot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.close()
        else:  # an error in the run: do not mask it with one from stopping
            try:
                self.close()
            except RobotConnectionError:
                pass

    # --- timing -------------------------------------------------------------------

    def restart_timing(self) -> None:
        """Start the timing figures afresh (``drive`` calls it once the arm is at the
        scenario's start, so :meth:`timing` speaks of the scenario's cycles)."""
        self._clock.restart()

    def timing(self) -> LoopTiming:
        """The loop's period, compute and busy percentiles and missed cycles so far
        (:class:`~safetouch.hardware.timing.LoopClock`)."""
        return self._clock.timing()


class ExternalTorqueObserver(MomentumObserver):
    """The whole-arm collision monitor's residual taken from the robot's own estimate.

    A Franka estimates the external joint torques itself (``tau_ext_hat_filtered``,
    from its identified model and joint-torque sensors). This stands in for the
    :class:`~safetouch.control.collision.MomentumObserver` of the controller's
    collision monitor: r = τ̂_ext − τ̂_ext(reset), the value at the start removed (a
    payload or model offset), so the monitor's thresholds, isolation and force estimate
    work on it unchanged.

    Args:
        base: the monitor's observer (its dynamics serve the force estimate).
        estimate: returns the robot's current τ̂_ext (n,) N·m.
    """

    integrates = False  # the robot did the work: the monitor takes r from update()

    def __init__(self, base: MomentumObserver, estimate: Callable[[], FloatArray]) -> None:
        vars(self).update(vars(base))
        self._estimate = estimate
        self._bias = np.zeros(base.dynamics.dof)

    def reset(self, q: ArrayLike, qd: ArrayLike) -> None:
        """Take the robot's estimate now as the zero."""
        self._bias = np.array(self._estimate(), dtype=float)
        self.state.residual[:] = 0.0

    def update(self, q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        """r = τ̂_ext − bias (``q``, ``qd``, ``tau`` unused: the robot did the work)."""
        self.state.residual[:] = self._estimate() - self._bias
        return self.state.residual


def install_external_torque(controller: Any, franka: FrankaRobot) -> None:
    """Feed ``franka``'s ``tau_ext_hat_filtered`` to ``controller``'s collision monitor."""
    monitor = controller.collision
    monitor.observer = ExternalTorqueObserver(monitor.observer, lambda: franka.tau_ext)
