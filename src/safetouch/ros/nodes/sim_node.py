"""The sim node: the MuJoCo world, the scripted person and the skin board, in real time.

It owns the clock. Once the graph is complete (a subscription on ``/joint_states`` and
one on ``/skin/board``), every control period ``dt``:

1. publish the board's bytes of the last period on ``/skin/board``, then the measured
   state on ``/joint_states`` (stamped with simulated time);
2. wait up to ``state_timeout_periods`` periods (wall clock) for the command of this
   state (``/joint_command``, or the velocities on the ros2_control topic), then take
   the newest command there is — on a loaded machine the session slows down rather
   than running on old commands;
3. step the physics ``dt / physics_dt`` times (person, servo, ``mj_step``, board sample);
4. publish the period's ground truth (``/sim/contact_force/<body>``, ``/sim/human/hand``;
   :mod:`~safetouch.ros.nodes.wire`);
5. sleep to the next period of the wall clock.

**Its own watchdog.** A command older than ``state_timeout_periods`` periods of
simulated time (the
controller died, froze or the router went down) is never extrapolated: the robot holds
where it is (a protective stop on the robot's side) and stays held until a resume is
asked on ``/safetouch/resume`` (the same request that releases the controller's stop) —
so a node coming back never restarts the motion by itself.
"""

from __future__ import annotations

import threading
import time

import mujoco
import numpy as np

from safetouch.control.types import JointCommand, JointState
from safetouch.model.robot import load_robot
from safetouch.ros import rmw_zenoh
from safetouch.ros.bag import urdf_tree
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import LiveNode, Mailbox, NodeOptions, Trace
from safetouch.sim.contact_scan import ContactScan, press_window
from safetouch.sim.human import HumanScript
from safetouch.sim.robot import MujocoRobot
from safetouch.sim.scenario import load_scenario
from safetouch.sim.skin_bridge import SkinBridge
from safetouch.sim.world import build_world

#: How long the sim node waits for the rest of the graph to come up (s).
GRAPH_TIMEOUT = 120.0
#: How long it waits for each of the controller's first commands (its first cycles load
#: kernels and are slow) (s), and for how many cycles.
FIRST_COMMAND_TIMEOUT = 10.0
WARM_CYCLES = 25


#: The events of the node's :class:`~safetouch.ros.nodes.base.Trace` (``SAFETOUCH_TRACE``).
TRACE_EVENTS = ("board put", "command")


class _Commands(Mailbox):
    """The newest command, written by Zenoh's thread, read by the loop."""

    def __init__(self) -> None:
        super().__init__()
        self.latest: JointCommand | None = None

    def wait_for(self, t: float, timeout: float) -> JointCommand | None:
        """The newest command, after waiting up to ``timeout`` (s) for one at ≥ t."""
        self.wait(lambda: self.latest is not None and self.latest.t >= t - 1e-9, timeout)
        return self.latest


def _wait_for_graph(node: LiveNode, *pubs: rmw_zenoh.Publisher) -> bool:
    """Wait for the subscriptions of the controller and the skin node in the graph and
    for ``pubs`` to match them (True once both hold)."""
    deadline = time.monotonic() + GRAPH_TIMEOUT
    while not node.stop.is_set() and time.monotonic() < deadline:
        tokens = rmw_zenoh.graph(node.session, node.options.domain)
        if (
            rmw_zenoh.entities_on(tokens, rmw_zenoh.SUBSCRIPTION, wire.JOINT_STATES_TOPIC)
            and rmw_zenoh.entities_on(tokens, rmw_zenoh.SUBSCRIPTION, wire.BOARD_TOPIC)
            and all(p.matched for p in pubs)
        ):
            return True
        node.stop.wait(0.1)
    return False


def run(options: NodeOptions) -> int:
    """Run the sim node: the scenario in real time; returns the exit code."""
    scenario = load_scenario(options.scenario)
    robot = load_robot(scenario.robot)
    world = build_world(robot, scenario)
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[world.robot_qpos] = np.asarray(scenario.start, float)
    mujoco.mj_forward(m, d)
    arm = MujocoRobot(world, d)
    board = SkinBridge(robot, world, seed=options.seed, host=False)  # the skin node decodes
    human = HumanScript(scenario.human, robot, world, scenario.source) if scenario.human else None
    rate = options.rate or scenario.control_rate
    steps = max(1, round(1.0 / rate / scenario.physics_dt))
    dt = steps * scenario.physics_dt
    duration = options.duration if options.duration is not None else scenario.duration
    names = list(robot.joint_names)
    ros2_control = options.robot == "ros2_control"
    timeout = options.state_timeout_periods * dt

    node = LiveNode("safetouch_sim", options)
    node.install_signals()
    commands = _Commands()
    last_state: list[JointState] = [arm.read_state()]

    resume = threading.Event()
    trace = Trace("sim", TRACE_EVENTS)

    def on_command(cdr: bytes, _att: object) -> None:
        cmd = wire.command_of(cdr)
        commands.put(latest=cmd)
        trace.mark("command", cmd.t)

    def on_velocity(cdr: bytes, _att: object) -> None:
        # a velocity interface: track the velocity from the position measured now
        s = last_state[0]
        qd = wire.floats_of(cdr)
        if qd.shape == s.q.shape and np.isfinite(qd).all():
            commands.put(latest=JointCommand(s.t, s.q.copy(), qd))

    board_pub = node.publisher(wire.BOARD_TOPIC, wire.UINT8_ARRAY)
    state_pub = node.publisher(wire.JOINT_STATES_TOPIC, wire.JOINT_STATE)
    scan = ContactScan(world, press_window(scenario))
    force_pubs = [node.publisher(wire.sim_force_topic(b), wire.FLOAT64) for b in world.partners]
    hand_pub = node.publisher(wire.SIM_HAND_TOPIC, wire.POINT_STAMPED) if human else None
    root = urdf_tree(robot.urdf())[0]
    if ros2_control:
        node.subscription(options.velocity_topic, wire.FLOAT64_ARRAY, on_velocity)
    else:
        node.subscription(wire.COMMAND_TOPIC, wire.JOINT_STATE, on_command)
    node.subscription(wire.RESUME_TOPIC, wire.EMPTY, lambda cdr, _a: resume.set())
    try:
        node.log("waiting for the controller and the skin node")
        if not _wait_for_graph(node, board_pub, state_pub):
            node.log("no controller or skin node appeared: exit")
            return 1 if not node.stop.is_set() else 0
        node.log(f"started: {scenario.name} at {1.0 / dt:g} Hz for {duration:g} s")
        start = arm.read_state()
        arm.send(JointCommand(start.t, start.q.copy(), np.zeros_like(start.q)))  # hold
        held: JointCommand | None = None
        wall0 = time.perf_counter()
        k = 0
        while not node.stop.is_set() and d.time < duration - 1e-9:
            state = arm.read_state()
            last_state[0] = state
            raw = wire.board_cdr(board.take_bytes())
            trace.mark("board put", state.t)
            board_pub.put(raw)
            state_pub.put(wire.joint_state_cdr(state.t, names, state.q, state.qd, state.tau))
            wait = (
                FIRST_COMMAND_TIMEOUT if k < WARM_CYCLES else timeout if held is None else 0.5 * dt
            )
            cmd = commands.wait_for(state.t, wait)
            late = state.t - (cmd.t if cmd is not None else -np.inf)
            if held is None and late > timeout:
                held = JointCommand(state.t, state.q.copy(), np.zeros_like(state.q))
                resume.clear()
                node.log(f"hold at t={state.t:.3f}: no joint command for {late * 1e3:.0f} ms")
            elif held is not None and resume.is_set() and late <= timeout:
                held = None
                node.log(f"resume at t={state.t:.3f}: following the commands again")
            if held is not None:
                arm.send(JointCommand(state.t, held.q, held.qd))
            elif cmd is not None:
                arm.send(cmd)
            scan.begin()
            for _ in range(steps):
                if human is not None:
                    human.apply(d)
                arm.apply()
                mujoco.mj_step(m, d)
                board.sense(d)
                scan.step(d)
            for pub, force in zip(force_pubs, scan.body_peak, strict=True):
                pub.put(wire.float64_cdr(force))
            if hand_pub is not None and human is not None:
                hand = human.position(d)
                if np.isfinite(hand).all():
                    hand_pub.put(wire.point_cdr(float(d.time), root, hand))
            k += 1
            lag = wall0 + k * dt - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
        node.log(f"done at t={d.time:.3f} s, wall {time.perf_counter() - wall0:.3f} s")
    finally:
        node.close()
        trace.save()
    return 0
