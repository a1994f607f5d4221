"""A scenario on a hardware robot: the controller drives the real arm, the scenario's
person presses a shadow of it (``safetouch drive``).

The shadow is the scenario's own MuJoCo world with the robot's joints set to the
measured ones before every physics step (:class:`HardwareArm`): the scripted person's
hand presses the shadow's cuffs, and those contact forces go through the whole skin
chain — pad model → board frames → decoder → ``SkinContact`` — into the controller, as
in ``safetouch run``. With a real skin board (``--skin PORT``) the contacts come from its
serial port instead (:class:`SerialSkin`). The run is recorded exactly like a
simulation (:func:`~safetouch.sim.runner.run_scenario`), so the report and bag are the
same.

Order, so that nothing slow happens while the robot waits for commands: the world and
the controller are built first (and frozen for the garbage collector), then control
starts, :func:`move_to` brings the arm to the scenario's start on a smooth joint path,
and the scenario runs; at its end, on an error or on Ctrl-C the controller is stopped and
the robot brakes. Within a cycle, between the robot's state coming in and the command
going out, only the controller's step runs: the record of the last cycle follows the
write (``Simulation.after_send``), the shadow steps after it, and its skin chain is
decoded before the wait for the next state (:class:`SkinAhead`).
"""

from __future__ import annotations

import dataclasses
import gc
import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import mujoco
import numpy as np

from safetouch.control.controller import HapticController
from safetouch.control.robot_interface import RobotInterface
from safetouch.control.types import JointCommand, JointState
from safetouch.errors import RobotConnectionError, SafetouchError
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.sim.recording import Recording
from safetouch.sim.robot import _as_index
from safetouch.sim.runner import Simulation, run_scenario
from safetouch.sim.scenario import Scenario
from safetouch.sim.skin_bridge import SkinBridge
from safetouch.sim.world import World
from safetouch.skin.cuff import SkinContact
from safetouch.skin.pad_model import PadFault

MOVE_SPEED = 0.8
"""Peak joint speed of :func:`move_to` as a share of the speed limits."""
MOVE_ACCEL = 0.5
"""Peak joint acceleration of :func:`move_to` as a share of the acceleration limits."""
START_TOLERANCE = 1e-3
"""How close (rad) the arm must be to the scenario's start to skip the move."""


class Hardware(RobotInterface, Protocol):
    """A hardware robot: a :class:`RobotInterface` that can be started and stopped."""

    def start(self) -> JointState:
        """Start motion control; the first measured state."""
        ...

    def stop(self) -> None:
        """Brake to standstill and end motion control."""
        ...

    def restart_timing(self) -> None:
        """Start the loop's timing figures afresh (called at the scenario's start)."""
        ...


@dataclasses.dataclass(eq=False)
class HardwareArm:
    """The shadow world's robot follows a hardware robot (the ``MujocoRobot`` protocol of
    :class:`~safetouch.sim.runner.Simulation`: ``read_state``, ``send``, ``apply``).

    Attributes:
        world: the shadow world.
        data: its ``MjData``.
        hardware: the robot.
        state: its last measured state.
        before_wait: called in :meth:`read_state` before it blocks for the robot's next
            cycle — the work that is ready by then and would otherwise sit between that
            cycle's read and its write (``SkinAhead.decode``).
    """

    world: World
    data: mujoco.MjData
    hardware: RobotInterface
    state: JointState
    before_wait: Callable[[], None] | None = None

    def __post_init__(self) -> None:
        w = self.world
        self._qpos = _as_index(w.robot_qpos)
        self._dof = _as_index(w.robot_dof)
        self._act = _as_index(w.robot_act)

    def read_state(self) -> JointState:
        """The robot's next measured state (blocks until its next cycle)."""
        if self.before_wait is not None:
            self.before_wait()
        self.state = self.hardware.read_state()
        return self.state

    def send(self, command: JointCommand) -> None:
        """Send the controller's command to the robot."""
        self.hardware.send(command)

    def apply(self) -> None:
        """Put the shadow's joints where the robot's are (call before ``mj_step``)."""
        d = self.data
        d.qpos[self._qpos] = self.state.q
        d.qvel[self._dof] = self.state.qd
        d.ctrl[self._act] = 0.0


class SkinAhead:
    """The shadow's skin chain, decoded before the robot's next cycle is awaited.

    In a :class:`~safetouch.sim.runner.Simulation` cycle the controller reads the contacts
    the board sensed during the previous cycle's physics steps
    (:meth:`~safetouch.sim.skin_bridge.SkinBridge.read`: the pad model and frames of the
    pending samples, the frame decoder, the touch decoder, the cuffs). On a hardware robot
    that cycle starts when the robot's state comes in, and everything until the command is
    written is time the robot waits. The samples are all taken once the shadow has
    stepped, so :meth:`decode` (the :class:`HardwareArm`'s ``before_wait``) runs that
    whole chain then, while the robot's next cycle is still ahead, and :meth:`read` hands
    its result over. The contacts, faults and bytes are the same: a fault injected in
    between (:meth:`inject_fault`, at the start of the next cycle) finds no sample
    pending either way (the bridge computes the pending samples before injecting one).

    Args:
        bridge: the shadow's simulated board and host (``sim.skin``).
    """

    def __init__(self, bridge: SkinBridge) -> None:
        self.bridge = bridge
        self._ahead: tuple[list[SkinContact], tuple[str, ...]] | None = None

    def sense(self, data: mujoco.MjData) -> None:
        """One board sample (after each physics step)."""
        self.bridge.sense(data)

    def inject_fault(self, pad: int, fault: PadFault) -> None:
        """Start a fault on the board's ``pad`` from the next sample on."""
        self.bridge.inject_fault(pad, fault)

    def decode(self) -> None:
        """Decode every sample taken so far (the contacts :meth:`read` returns next)."""
        self._ahead = self.bridge.read()

    def read(self) -> tuple[list[SkinContact], tuple[str, ...]]:
        """The contacts and faults :meth:`decode` found (or, without one, decoded now)."""
        out, self._ahead = self._ahead, None
        return self.bridge.read() if out is None else out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bridge, name)  # layout, pad_count, ... of the bridge


class SerialSkin:
    """A real skin board on a serial port in place of the shadow's simulated one (the
    ``SkinBridge`` protocol of :class:`~safetouch.sim.runner.Simulation`).

    Args:
        robot: the robot (its cuffs give the board's pad layout).
        port: the serial port (``/dev/ttyUSB0``, a pty, ``loop://``).
        baud: its baud rate.
    """

    def __init__(self, robot: Robot, port: str, baud: int = 2_000_000) -> None:
        from safetouch.skin import SerialReader, SkinLayout, TouchDecoder
        from safetouch.skin.calibration import SkinCalibration

        self.layout = SkinLayout.from_cuffs(robot.description.cuffs)
        self.decoder = TouchDecoder(SkinCalibration.nominal(self.layout.pad_count))
        self.reader = SerialReader(port, pad_count=self.layout.pad_count, baudrate=baud)
        self.reader.__enter__()

    def sense(self, data: mujoco.MjData) -> None:
        """Nothing to simulate: the board measures the real cuffs."""

    def read(self) -> tuple[list[SkinContact], tuple[str, ...]]:
        """The newest contacts of the frames the board sent since the last call, and its
        pads' faults (texts, as the simulated board's host reports them: a fault stops
        the arm)."""
        items = self.reader.get_all()
        if not items:
            return [], ()
        batch = self.decoder.update_frames([i.frame for i in items])
        row = batch.row(-1)
        contacts = self.layout.contacts(row, items[-1].frame.stamp_us * 1e-6)
        return (contacts if row.ready else []), row.fault_texts()

    def close(self) -> None:
        """Close the port."""
        self.reader.__exit__(None, None, None)


def move_to(
    hardware: RobotInterface, robot: Robot, goal: Sequence[float] | FloatArray
) -> JointState:
    """Bring the arm from where it is to ``goal`` (rad) on a straight joint path with a
    cosine speed profile: peak speed ≤ ``MOVE_SPEED`` and peak acceleration ≤
    ``MOVE_ACCEL`` of every joint's limits, one command per robot cycle.

    Returns:
        The robot's last state, read and not answered yet (the caller's next command is
        this cycle's).

    Raises:
        RobotConnectionError: the robot stopped answering.
    """
    q_goal = np.asarray(goal, dtype=float)
    state = hardware.read_state()
    q0 = np.array(state.q, dtype=float)
    dq = q_goal - q0
    if np.abs(dq).max() < START_TOLERANCE:
        return state
    # s(τ) = (1 − cos πτ)/2: peak speed π/2·|Δq|/T, peak acceleration π²/2·|Δq|/T².
    T = max(
        float(np.max(math.pi / 2 * np.abs(dq) / (MOVE_SPEED * robot.velocity_limit))),
        float(
            np.max(np.sqrt(math.pi**2 / 2 * np.abs(dq) / (MOVE_ACCEL * robot.acceleration_limit)))
        ),
        0.1,
    )
    dt = 1e-3
    steps = math.ceil(T / dt)
    for k in range(1, steps + 1):
        tau = min(k * dt / T, 1.0)
        s = 0.5 * (1.0 - math.cos(math.pi * tau))
        sd = 0.5 * math.pi / T * math.sin(math.pi * tau)
        hardware.send(JointCommand(state.t + dt, q0 + s * dq, sd * dq))
        state = hardware.read_state()
    return state


def _hold(hardware: RobotInterface, state: JointState) -> None:
    """Answer the cycle of ``state`` with a command to stay where the arm is."""
    hardware.send(JointCommand(state.t + 1e-3, np.array(state.q, float), np.zeros(len(state.q))))


def drive_scenario(
    scenario: Scenario,
    hardware: Hardware,
    *,
    seed: int = 0,
    robot: Robot | None = None,
    skin_port: str | None = None,
    on_ready: Callable[[HapticController], None] | None = None,
    collision_thresholds: Sequence[float] | None = None,
    skin_ahead: bool = True,
) -> Recording:
    """Run ``scenario`` with ``hardware`` as the robot and record it.

    Args:
        scenario: the experiment (its ``robot`` must be the hardware's model).
        hardware: the robot, connected but not started.
        seed: seed of the simulated skin board.
        robot: the robot model (loaded from ``scenario.robot`` if None).
        skin_port: a real skin board's serial port instead of the simulated board.
        on_ready: called with the controller once it is built, before the robot moves
            (e.g. :func:`~safetouch.hardware.franka.install_external_torque`).
        collision_thresholds: per-joint thresholds (N·m) of the whole-arm collision
            monitor for this robot; None: the configuration's (none for the Panda, whose
            thresholds must be calibrated on the arm, ``docs/hardware.md``).
        skin_ahead: decode the simulated board's samples before waiting for the robot's
            next cycle (:class:`SkinAhead`); False: in the cycle, between the robot's
            read and write (the same contacts; a real board, ``skin_port``, is always
            read in the cycle, for its freshest frames).

    Raises:
        RobotConnectionError: the robot cannot be reached, lost the connection or
            aborted the motion; the controller is stopped and the robot braked.
        KeyboardInterrupt: Ctrl-C; the controller is stopped and the robot braked first.
    """
    if collision_thresholds is not None:
        name = robot.name if robot is not None else scenario.robot
        section = {**scenario.config.get("collision", {})}
        section["thresholds"] = {name: [float(x) for x in collision_thresholds]}
        scenario = dataclasses.replace(scenario, config={**scenario.config, "collision": section})
    sim = Simulation(scenario, seed, robot)
    skin = SerialSkin(sim.robot, skin_port) if skin_port is not None else None
    ahead = SkinAhead(sim.skin) if skin is None and skin_ahead else None
    if skin is not None:
        sim.skin = skin  # type: ignore[assignment]
    elif ahead is not None:
        sim.skin = ahead  # type: ignore[assignment]
    if on_ready is not None:
        on_ready(sim.ctl)
    # Everything built is long-lived: frozen, the collector never scans it again, so a
    # collection inside the 1 kHz loop only sees the few objects the cycles leave.
    frozen = gc.get_freeze_count() == 0  # not frozen by someone else already
    if frozen:
        gc.collect()
        gc.freeze()
    try:
        hardware.start()
        state = move_to(hardware, sim.robot, scenario.start)
        # The loop's set-up runs after the answers of two cycles that hold the arm where
        # it is, before their next states: between one cycle's read and its write it
        # took ~1.5 ms (the shadow following the arm, the controller's reset), a missed
        # robot cycle at every start.
        d = sim.data
        _hold(hardware, state)
        arm = HardwareArm(sim.world, d, hardware, state, ahead.decode if ahead else None)
        arm.apply()
        mujoco.mj_forward(sim.model, d)
        sim.arm = arm  # type: ignore[assignment]
        state = arm.read_state()
        _hold(hardware, state)
        sim.ctl.reset(state)
        hardware.restart_timing()  # the loop figures speak of the scenario's cycles
        sim._state = arm.read_state()
        return run_scenario(scenario, simulation=sim)
    except (SafetouchError, KeyboardInterrupt) as e:
        why = "operator: Ctrl-C" if isinstance(e, KeyboardInterrupt) else f"robot: {e}"
        sim.ctl.safety.trigger(float(sim.data.time), why)
        raise
    finally:
        if frozen:
            gc.unfreeze()
        try:
            hardware.stop()
        except RobotConnectionError:
            pass  # the connection is gone: the robot's own reflexes hold it
        if skin is not None:
            skin.close()
