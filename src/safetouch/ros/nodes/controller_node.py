"""The controller node: contacts + joint states in, joint commands out.

The existing :class:`~safetouch.control.HapticController`, one cycle per joint state:
each ``/joint_states`` sample is a cycle at its stamp ``t``, answered in the order they
came (a state that arrives while a cycle runs waits in a keep-last queue of
:data:`STATE_QUEUE`, the depth of the QoS the node announces; one older than the newest
by more than the timeout is dropped, never run on). The cycle waits up to
``state_timeout_periods`` periods (wall clock) for the skin of the same period
(``/safetouch/skin_contacts``) and then steps with the newest skin it has. The command
goes out on ``/joint_command`` (sensor_msgs/JointState: position and velocity) or, with
``robot = "ros2_control"``, as velocities (std_msgs/Float64MultiArray) on the forward
command controller's topic.

**Start-up.** Before the node declares anything it runs :data:`WARM_UP_STEPS` cycles
of a throwaway controller (kernels loaded, first-call caches filled), so that its
subscriptions appear — what the sim node and the benchmark wait for — only once a
cycle costs what every later one does. The watchdogs arm on the first message: the
joint-state gap is measured from the first state (the stamps' gap from the second
state, the wall clock's from the :data:`WARM_CYCLES`-th: the first states of a session
come slowly), the skin's lateness from the first skin message; until that one comes the
node answers each state at once with a hold (its measured position, zero velocity: the
task does not run blind), for at most :data:`FIRST_INPUT_TIMEOUT` after the first state
— then it cycles without skin and the skin watchdog stops the arm: a stream that never
starts is a fault like one that stops. In the first :data:`WARM_CYCLES` cycles a state
is dropped as stale only when :data:`FIRST_INPUT_TIMEOUT` older than the newest.

**Watchdogs across processes.** The skin's: the controller's own (``safety.skin_period``
is the skin stream's period here, one control period, so more than three periods
without skin stops the arm — the skin node died, froze or its link is cut). The joint
states': a gap of more than ``state_timeout_periods`` periods between two states — in
their stamps, or in the wall clock *where they arrive* (:class:`StateInputs`, on Zenoh's
thread, up to the node's answer to the state before), so a cycle that runs late and
drops stale states is not taken for a stream that stopped — or no state at all for as
long triggers the same protective stop and publishes a zero-velocity command (what
keeps a velocity interface from running on); the stop stays until released and
``/safetouch/resume`` —
a node that comes back never restarts the motion by itself. On SIGINT / SIGTERM the
node sends a zero-velocity command before it leaves, and logs per input topic the
messages that came, those lost in transport (gaps in their publishers' sequence numbers)
and those it superseded (states dropped as stale or from the full queue, skin messages
replaced before a cycle took them).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import numpy as np

from safetouch.control import ControllerConfig, HapticController
from safetouch.control.types import JointCommand, JointState, SkinInput
from safetouch.model.robot import Robot, load_robot
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import LiveNode, Mailbox, NodeOptions, Trace
from safetouch.sim.runner import controller_config, known_obstacles
from safetouch.sim.scenario import load_scenario
from safetouch.skin import SkinContact

#: The first cycles are slow (first calls of kernels and physics): the wall-clock gap
#: between joint states is watched from this cycle on (the gap in stamps from the first).
WARM_CYCLES = 25
#: Cycles between two ``/safetouch/status`` messages (also sent on every mode change).
STATUS_EVERY = 50
#: Joint states kept while a cycle runs (the keep-last depth of the announced QoS).
STATE_QUEUE = 10
#: The wall-clock timeout (s) of the start-up: for the first skin message after the
#: first joint state, and between joint states in the first :data:`WARM_CYCLES`.
FIRST_INPUT_TIMEOUT = 2.0
#: Cycles of the throwaway controller run before the node declares itself.
WARM_UP_STEPS = 30


#: The events of the node's :class:`~safetouch.ros.nodes.base.Trace` (``SAFETOUCH_TRACE``).
TRACE_EVENTS = ("state", "skin", "taken", "skin ready", "stepped", "sent")


class StateInputs(Mailbox):
    """The joint states to answer (oldest first), the newest skin, a resume request —
    and the joint-state stream's gaps, from when the states *arrived* (Zenoh's thread),
    not from when the loop takes them: a loop that falls behind and drops stale states
    has not seen the stream stop.

    The gap of a state is the jump in stamps from the state that arrived before it and,
    once warm, the wall clock from the later of that state's arrival and the loop's
    answer to the state it ran before (:meth:`answered`) to this state's arrival — zero
    if it came before that answer. So a sender that waits for the command (the sim
    node) is not late while this node works or waits for the skin, an open-loop sender
    is not late while this node catches up, and a node that was frozen while it waited
    sees the freeze in the first state after it.

    Args:
        warm: arrivals before the wall-clock gap counts (the first states of a session
            come slowly: kernels, physics and routes warm up); the stamp gap counts from
            the second.
        clock: the wall clock (s), ``time.monotonic``.
    """

    def __init__(self, warm: int = WARM_CYCLES, clock: Callable[[], float] = time.monotonic):
        super().__init__()
        self.clock = clock
        self.warm = max(1, warm)
        #: (state, stamp gap (s), arrival (s), the previous arrival (s), wall gap counts)
        self.states: deque[tuple[JointState, float, float, float, bool]] = deque()
        self.skin: SkinInput | None = None
        self.resume = False
        #: states dropped as stale or from a full queue, and skin messages replaced by a
        #: newer one before a cycle took them: the inputs the node passed over
        self.states_superseded = 0
        self.skins_superseded = 0
        self._skin_taken = False
        self.arrivals = 0
        self.last_arrival = -np.inf  # wall clock of the newest state's arrival (s)
        self._answered = -np.inf  # wall clock of the loop's newest answer (s)
        self._last_t = -np.inf
        self._carry = 0.0  # the largest gap of states dropped before the next one taken

    def add_state(self, state: JointState) -> None:
        """A state arrives (Zenoh's thread): queue it; the oldest queued one goes if
        :data:`STATE_QUEUE` are waiting (its gap moves on to the next)."""
        now = self.clock()
        with self.cond:
            stamp_gap = state.t - self._last_t if self.arrivals else 0.0
            item = (state, stamp_gap, now, self.last_arrival, self.arrivals >= self.warm)
            self.arrivals += 1
            self._last_t, self.last_arrival = state.t, now
            if len(self.states) == STATE_QUEUE:
                self._drop()
            self.states.append(item)
            self.cond.notify_all()

    def _gap(self, item: tuple[JointState, float, float, float, bool]) -> float:
        _state, stamp_gap, arrival, before, wall = item
        if not wall:
            return stamp_gap
        return max(stamp_gap, arrival - max(before, self._answered))

    def _drop(self) -> None:
        self._carry = max(self._carry, self._gap(self.states.popleft()))
        self.states_superseded += 1

    def put_skin(self, skin: SkinInput) -> None:
        """The newest skin arrives (Zenoh's thread): it replaces the one held (counted
        as superseded if no cycle took it) and wakes the loop."""
        with self.cond:
            if self.skin is not None and not self._skin_taken:
                self.skins_superseded += 1
            self.skin, self._skin_taken = skin, False
            self.cond.notify_all()

    def take_skin(self) -> SkinInput | None:
        """The newest skin, for a cycle (None before the first)."""
        with self.cond:
            self._skin_taken = True
            return self.skin

    def answered(self) -> None:
        """The loop has sent its command for the state it took (wall clock: now)."""
        with self.cond:
            self._answered = self.clock()

    def silence(self) -> float:
        """Wall-clock time (s) since the newest state's arrival or answer, the later."""
        with self.cond:
            return self.clock() - max(self.last_arrival, self._answered)

    def next_state(self, timeout: float, stale: float) -> tuple[JointState, float] | None:
        """The oldest queued joint state not older than the newest by more than
        ``stale`` (s) and the largest stream gap (s) up to it (those dropped included),
        after waiting up to ``timeout`` (s) for one; None if none came."""
        if not self.wait(lambda: bool(self.states), timeout):
            return None
        with self.cond:
            newest = self.states[-1][0].t
            while self.states[0][0].t < newest - stale:
                self._drop()
            item = self.states.popleft()
            gap, self._carry = max(self._gap(item), self._carry), 0.0
            return item[0], gap

    def wait_skin(self, since: float, timeout: float) -> bool:
        """Wait up to ``timeout`` (s) for skin stamped after ``since``."""
        return self.wait(lambda: self.skin is not None and self.skin.stamp > since, timeout)


def warm_up(robot: Robot, config: ControllerConfig, start: JointState) -> None:
    """Run a throwaway controller from ``start`` for :data:`WARM_UP_STEPS` cycles of
    ``config.cycle.rate_hz`` — untouched, then a light touch on the last cuff — and
    serialise a status once, so that the node's first real cycle costs what every later
    one does."""
    ctl = HapticController(robot, config)
    ctl.reset(start)
    dt = 1.0 / config.cycle.rate_hz
    cuff = robot.description.cuffs[-1]
    for k in range(1, WARM_UP_STEPS + 1):
        t = k * dt
        touch = SkinContact(cuff.name, cuff.link, np.zeros(3), np.array([0, 0, 1.0]), 1.0, 0, t)
        skin = SkinInput(t, (touch,) if k > WARM_UP_STEPS // 2 else ())
        ctl.step(JointState(t, start.q, start.qd), skin, t)
    # rosbags generates a type's (de)serialiser on its first use (tens of ms): the status
    wire.status_of(wire.status_cdr(0.0, ctl.mode, ctl.arm_angle, "", 0))


def run(options: NodeOptions) -> int:
    """Run the controller node until stopped; returns the exit code."""
    scenario = load_scenario(options.scenario)
    robot = load_robot(scenario.robot)
    rate = options.rate or scenario.control_rate
    steps = max(1, round(1.0 / rate / scenario.physics_dt))
    dt = steps * scenario.physics_dt
    cfg = controller_config(scenario)
    cfg = cfg.with_changes(cycle={"rate_hz": 1.0 / dt}, safety={"skin_period": dt})
    start = JointState(0.0, np.asarray(scenario.start, float), np.zeros(robot.dof))
    warm_up(robot, cfg, start)  # before the node appears: its first cycles are not slow
    ctl = HapticController(robot, cfg, obstacles=known_obstacles(scenario))
    ctl.reset(start)
    cuffs = robot.description.cuffs
    target = None if scenario.target is None else np.asarray(scenario.target, float)
    if target is None:
        target_time = np.inf
    else:
        target_time = scenario.target_time
    ros2_control = options.robot == "ros2_control"
    timeout = options.state_timeout_periods * dt

    node = LiveNode("safetouch_controller", options)
    node.install_signals()
    inputs = StateInputs()
    if ros2_control:
        vel_pub = node.publisher(options.velocity_topic, wire.FLOAT64_ARRAY)
    else:
        cmd_pub = node.publisher(wire.COMMAND_TOPIC, wire.JOINT_STATE)
    status_pub = node.publisher(wire.STATUS_TOPIC, wire.DIAGNOSTICS)
    names = list(robot.joint_names)

    def send(cmd: JointCommand) -> None:
        if ros2_control:
            vel_pub.put(wire.velocity_cdr(cmd.qd))
        else:
            cmd_pub.put(wire.joint_state_cdr(cmd.t, names, cmd.q, cmd.qd))

    def status(t: float) -> None:
        ev = ctl.events[-1] if ctl.events else None
        text = f"{ev.kind} at {ev.t:.3f}: {ev.reason}" if ev else ""
        level = 1 if ctl.safety.stopped else 0
        status_pub.put(wire.status_cdr(t, ctl.mode, ctl.arm_angle, text, level))

    trace = Trace("controller", TRACE_EVENTS)

    def on_skin(cdr: bytes, _a: object) -> None:
        skin = wire.skin_input_of(cdr, cuffs)
        inputs.put_skin(skin)
        trace.mark("skin", skin.stamp)

    def on_state(cdr: bytes, _a: object) -> None:
        state = wire.joint_state_of(cdr)
        inputs.add_state(state)
        trace.mark("state", state.t)

    node.subscription(wire.CONTACTS_TOPIC, wire.FLOAT64_ARRAY, on_skin)
    node.subscription(wire.JOINT_STATES_TOPIC, wire.JOINT_STATE, on_state)
    node.subscription(wire.RESUME_TOPIC, wire.EMPTY, lambda cdr, _a: inputs.put(resume=True))

    def log_events(logged: int) -> int:
        """Log the events after the first ``logged``; returns the new count."""
        for ev in ctl.events[logged:]:
            node.log(f"{ev.kind} at t={ev.t:.3f}: {ev.reason}")
        return len(ctl.events)

    logged = 0
    node.log("ready")
    last_t = -np.inf
    last: JointCommand | None = None
    seen = 0
    mode = ""
    first_wall: float | None = None  # when the first joint state came (wall clock)
    try:
        while not node.stop.is_set():
            wait = timeout if seen >= WARM_CYCLES else max(timeout, FIRST_INPUT_TIMEOUT)
            got = inputs.next_state(wait, stale=wait)
            if got is None or got[0].t <= last_t:
                # none, or an old or repeated one (a publisher that restarted): not fresh
                quiet = inputs.silence() >= wait
                if quiet and last is not None and not ctl.safety.stopped:
                    ctl.safety.trigger(last_t, f"joint states missing for > {wait * 1e3:g} ms")
                    send(JointCommand(last.t, last.q, np.zeros_like(last.q)))
                    status(last_t)
                    logged = log_events(logged)
                continue
            state, gap = got
            t = state.t
            trace.mark("taken", t)
            if first_wall is None:
                first_wall = time.monotonic()
            if gap > timeout and not ctl.safety.stopped:
                # the stream stopped (or this process froze): never run on after a gap
                ctl.safety.trigger(t, f"joint states missing for {gap * 1e3:.0f} ms")
            if inputs.resume:
                inputs.resume = False
                ctl.resume()
            if inputs.skin is None and time.monotonic() - first_wall < FIRST_INPUT_TIMEOUT:
                # the skin stream has not started yet: hold at once (waiting here would
                # only queue the states behind), do not run the task blind
                last = JointCommand(t, state.q.copy(), np.zeros_like(state.q))
            else:
                inputs.wait_skin(t - 0.5 * dt, timeout)
                trace.mark("skin ready", t)
                skin = inputs.take_skin() or SkinInput(0.0)  # never started: watchdog stops
                if t >= target_time and target is not None:
                    ctl.set_target(target)
                    target = None
                last = ctl.step(state, skin, t)
            trace.mark("stepped", t)
            send(last)
            trace.mark("sent", t)
            inputs.answered()
            last_t = t
            seen += 1
            logged = log_events(logged)
            if ctl.mode != mode or seen % STATUS_EVERY == 0:
                mode = ctl.mode
                status(t)
    finally:
        if last is not None:
            send(JointCommand(last.t, last.q, np.zeros_like(last.q)))
            time.sleep(0.01)
        node.close()
        trace.save()
    node.log_inputs(
        {
            wire.JOINT_STATES_TOPIC: inputs.states_superseded,
            wire.CONTACTS_TOPIC: inputs.skins_superseded,
        }
    )
    node.log(f"stopped: {node.load()}")
    return 0
