"""The live nodes: their messages, the session's router choice, and — as real processes
over Zenoh — one session with every fault in turn.

A router (its own process, on a free port), the skin, controller and sim nodes; this test
watches ``/safetouch/status`` and ``/joint_command`` like any ROS 2 tool would. In turn:
freeze the skin node (SIGSTOP) → protective stop; thaw it → still stopped; resume →
moving; kill it → stop; a new skin node → still stopped; resume → moving; take the
router down → the controller stops (joint states missing) and the robot holds.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from safetouch.cli import main
from safetouch.control.types import JointState, SkinInput
from safetouch.errors import SafetouchError
from safetouch.model.robot import load_robot
from safetouch.ros import messages, rmw_zenoh
from safetouch.ros.live_session import find_router, start_node, stop_nodes
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import NodeOptions
from safetouch.ros.nodes.controller_node import STATE_QUEUE, StateInputs
from safetouch.sim.scenario import load_scenario
from safetouch.skin import FAULT_REASONS, SkinContact

SCENARIO = "fig6-no-human"
#: Generous wall-clock input timeouts (periods, 150 ms): the suite runs on a loaded
#: machine — with 25 periods (50 ms) a CI run's sim node paused 51 ms behind the browser
#: test and the controller stopped before the first fault. The skin watchdog itself stays
#: at 3 periods of simulated time. The sim's hold needs the command this many periods
#: late in simulated time, each period waiting this long on the wall clock: about
#: TIMEOUT_PERIODS² · dt = 11 s after the router goes down (:data:`HOLD_WAIT`).
TIMEOUT_PERIODS = 75.0
HOLD_WAIT = 40.0


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


class _Lines:
    """The stdout lines of a child process, collected on a thread."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        assert proc.stdout is not None
        out = proc.stdout
        threading.Thread(target=lambda: self.lines.extend(out), daemon=True).start()

    def has(self, text: str) -> bool:
        return any(text in ln for ln in list(self.lines))


def _until(pred: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


class _Watcher:
    """A ROS-2-like observer: the controller's status and the commands."""

    def __init__(self, endpoint: str) -> None:
        self.session = rmw_zenoh.open_session([endpoint])
        self.node = rmw_zenoh.Node(self.session, "watcher")
        self.status: dict[str, str] = {}
        self.qd: list[np.ndarray] = []
        self.node.subscription(
            wire.STATUS_TOPIC,
            wire.DIAGNOSTICS,
            wire.type_hash(wire.DIAGNOSTICS),
            lambda cdr, _a: self.status.update(wire.status_of(cdr)),
        )
        self.node.subscription(
            wire.COMMAND_TOPIC,
            wire.JOINT_STATE,
            wire.type_hash(wire.JOINT_STATE),
            lambda cdr, _a: self.qd.append(wire.command_of(cdr).qd),
        )
        self.resume_pub = self.node.publisher(
            wire.RESUME_TOPIC, wire.EMPTY, wire.type_hash(wire.EMPTY)
        )
        # the sim's ground truth: the table's force on the robot (the base rests on it: 0)
        self.table_force: list[float] = []
        self.node.subscription(
            wire.sim_force_topic("table"),
            wire.FLOAT64,
            wire.type_hash(wire.FLOAT64),
            lambda cdr, _a: self.table_force.append(
                float(messages.deserialize(cdr, wire.FLOAT64).data)
            ),
        )

    def mode(self) -> str:
        return self.status.get("mode", "")

    def resume(self) -> None:
        self.resume_pub.put(wire.empty_cdr())

    def close(self) -> None:
        self.node.close()
        self.session.close()


@pytest.fixture
def live() -> Iterator[tuple[NodeOptions, dict[str, subprocess.Popen[str]], str]]:
    endpoint = _free_endpoint()
    router = subprocess.Popen(
        [sys.executable, "-c", _ROUTER, endpoint], stdout=subprocess.PIPE, text=True
    )
    assert router.stdout is not None and "ready" in router.stdout.readline()
    opts = NodeOptions(
        SCENARIO, connect=(endpoint,), duration=120.0, state_timeout_periods=TIMEOUT_PERIODS
    )
    procs: dict[str, subprocess.Popen[str]] = {"router": router}
    try:
        yield opts, procs, endpoint
    finally:
        stop_nodes(procs, grace=3.0)


_ROUTER = (
    "import signal, sys, time; from safetouch.ros import rmw_zenoh; "
    "signal.signal(signal.SIGINT, lambda *a: sys.exit(0)); "
    "r = rmw_zenoh.start_router(sys.argv[1]); print('ready', flush=True); time.sleep(600)"
)


def _start(kind: str, opts: NodeOptions, procs: dict[str, subprocess.Popen[str]]) -> _Lines:
    procs[kind] = start_node(kind, opts, stdout=subprocess.PIPE, env=dict(os.environ))
    return _Lines(procs[kind])


def test_every_fault_ends_in_a_protective_stop_and_nothing_restarts_by_itself(
    live: tuple[NodeOptions, dict[str, subprocess.Popen[str]], str],
) -> None:
    opts, procs, endpoint = live
    skin = _start("skin", opts, procs)
    ctl = _start("controller", opts, procs)
    sim = _start("sim", opts, procs)
    watch = _Watcher(endpoint)
    try:
        _until(lambda: sim.has("started"), 90.0, "the sim node to start")
        _until(lambda: watch.mode() == "task", 20.0, "the arm to move to its target")
        assert not ctl.has("stop at")
        _until(lambda: len(watch.table_force) > 10, 10.0, "the sim's /sim/contact_force")
        assert watch.table_force[-1] == 0.0  # the base bolted to the table is no contact

        # freeze the skin node: the skin watchdog stops the arm
        os.kill(procs["skin"].pid, signal.SIGSTOP)
        _until(lambda: watch.mode() in ("stopping", "stopped"), 10.0, "a protective stop")
        assert "skin frames missing" in watch.status["event"]
        os.kill(procs["skin"].pid, signal.SIGCONT)
        _until(lambda: watch.mode() == "stopped", 10.0, "standstill")
        time.sleep(0.5)  # skin frames flow again: still stopped, no motion
        assert watch.mode() == "stopped" and not np.any(watch.qd[-1])
        watch.resume()
        _until(lambda: watch.mode() == "task", 10.0, "the resume")

        # kill it: stop; a new skin node does not restart the motion
        procs["skin"].kill()
        procs["skin"].wait()
        _until(lambda: watch.mode() in ("stopping", "stopped"), 10.0, "a protective stop")
        skin = _start("skin", opts, procs)
        _until(lambda: skin.has("ready"), 60.0, "the new skin node")
        time.sleep(0.5)
        assert watch.mode() == "stopped" and not np.any(watch.qd[-1])
        watch.resume()
        _until(lambda: watch.mode() == "task", 10.0, "the resume")

        # take the router down: every link is cut; both sides stop on their own
        procs["router"].kill()
        _until(lambda: ctl.has("joint states missing"), 10.0, "the controller's stop")
        _until(lambda: sim.has("hold at"), HOLD_WAIT, "the robot to hold")
    finally:
        watch.close()
        for name, lines in (("skin", skin), ("controller", ctl), ("sim", sim)):
            print(name, "".join(lines.lines[-15:]), sep="\n")
        print("status", watch.status)


def test_a_skin_stream_that_never_starts_stops_the_arm(
    live: tuple[NodeOptions, dict[str, subprocess.Popen[str]], str],
) -> None:
    """The controller alone, joint states from this test, no skin node: it holds (the
    watchdog arms on the first skin message) and then stops — never runs blind."""
    opts, procs, endpoint = live
    # This test process plays the joint-state stream; a joint-state timeout of 1 s keeps
    # its own scheduling delays on a loaded machine from stopping the arm first.
    opts = dataclasses.replace(opts, state_timeout_periods=500.0)
    ctl = _start("controller", opts, procs)
    watch = _Watcher(endpoint)
    robot = load_robot(load_scenario(SCENARIO).robot)
    q = np.asarray(load_scenario(SCENARIO).start, float)
    pub = watch.node.publisher(
        wire.JOINT_STATES_TOPIC, wire.JOINT_STATE, wire.type_hash(wire.JOINT_STATE)
    )
    try:
        _until(lambda: ctl.has("ready") and pub.matched, 90.0, "the controller")
        time.sleep(0.5)  # its command publisher's route to the watcher
        deadline, k = time.monotonic() + 30.0, 0
        while not ctl.has("skin frames missing") and time.monotonic() < deadline:
            pub.put(wire.joint_state_cdr(k * 0.002, robot.joint_names, q, 0 * q))
            k += 1
            time.sleep(0.002)
        assert ctl.has("skin frames missing"), ctl.lines
        assert watch.qd and not np.any(watch.qd[0]), (len(watch.qd), ctl.lines)  # held first
        _until(lambda: watch.mode() in ("stopping", "stopped"), 5.0, "the stop's status")
    finally:
        watch.close()


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_joint_state_gap_is_the_streams_not_a_late_loops() -> None:
    """The bench_zenoh false start-up stop: the controller's first cycles ran late, it
    dropped the stale states and took the stamp gap to the next one it ran for the
    stream's ("joint states missing for 8 ms" at t = 0.008). The gap comes from when
    the states arrived: states that came on time are no gap however late they are run,
    nor is a sender that waits for the answer (the sim node) while this node waits for
    skin; a pause after an answer, a freeze (a burst after silence) and a stamp jump are."""
    clock, dt = _Clock(), 0.002
    inputs = StateInputs(warm=3, clock=clock)
    q = np.zeros(2)
    k = 0

    def arrive(n: int = 1, wall: float = dt, stamps: int = 1) -> None:
        nonlocal k
        for _ in range(n):
            clock.now += wall
            k += stamps
            inputs.add_state(JointState(k * dt, q, q))

    def run(busy: float = 0.0, stale: float = 1.0) -> list[tuple[float, float]]:
        """Take and answer every queued state, ``busy`` s a cycle: (stamp, gap) each."""
        out = []
        while (got := inputs.next_state(0.0, stale)) is not None:
            clock.now += busy
            inputs.answered()
            out.append((got[0].t, got[1]))
        return out

    arrive(15)  # the loop was busy for 30 ms: 15 states arrived on time meanwhile
    ((t, gap), *rest) = run(stale=3 * dt)
    assert t == pytest.approx(12 * dt)  # the stale ones dropped, never run on …
    assert gap == pytest.approx(dt) and all(g == pytest.approx(dt) for _t, g in rest)  # no gap
    arrive(wall=10 * dt)  # a pause after the answer (or a freeze of this process) …
    arrive(4, wall=0.0)  # … and the burst after it
    gaps = [g for _t, g in run()]
    assert gaps[0] == pytest.approx(10 * dt) and max(gaps[1:]) == pytest.approx(dt)
    # the sim node waits 25 periods for each answer while this node waits as long for
    # the skin: each state comes just before the answer to the one before — no gap (the
    # skin watchdog stops the arm)
    arrive()
    assert inputs.next_state(0.0, 1.0) is not None
    gaps = []
    for _ in range(5):
        arrive(wall=25 * dt)
        clock.now += 0.5 * dt
        inputs.answered()
        got = inputs.next_state(0.0, 1.0)
        assert got is not None
        gaps.append(got[1])
    assert gaps == pytest.approx([dt] * 5)
    inputs.answered()
    arrive(stamps=6)  # states lost on the way: a jump in the stamps …
    assert run()[-1][1] == pytest.approx(6 * dt)
    arrive(stamps=10)  # … that a full queue does not hide: it moves on to the next state
    arrive(STATE_QUEUE)
    got = inputs.next_state(0.0, stale=1.0)
    assert got is not None and got[1] == pytest.approx(10 * dt)


def test_inputs_passed_over_for_newer_ones_are_counted_as_superseded() -> None:
    """States dropped as stale or from a full queue, and skin messages replaced before a
    cycle took them, are counted (what the node logs beside the transport's gaps)."""
    inputs, dt = StateInputs(warm=1, clock=lambda: 0.0), 0.002
    q = np.zeros(2)
    for k in range(5):
        inputs.add_state(JointState(k * dt, q, q))
    got = inputs.next_state(0.0, stale=1.5 * dt)  # 0, 1 and 2 are stale next to 4
    assert got is not None and got[0].t == 3 * dt and inputs.states_superseded == 3
    for k in range(5, 5 + STATE_QUEUE + 2):  # 4 is waiting: three go from the full queue
        inputs.add_state(JointState(k * dt, q, q))
    assert inputs.states_superseded == 3 + 3
    assert inputs.take_skin() is None
    for k in range(3):  # none taken: the first two replaced unused
        inputs.put_skin(SkinInput(k * dt))
    taken = inputs.take_skin()
    assert taken is not None and taken.stamp == 2 * dt and inputs.skins_superseded == 2
    inputs.put_skin(SkinInput(3 * dt))  # the one a cycle took is not superseded
    assert inputs.skins_superseded == 2 and inputs.wait_skin(2.5 * dt, 0.0)


def test_skin_contacts_survive_the_wire() -> None:
    cuffs = load_robot("cora").description.cuffs
    index = {c.name: i for i, c in enumerate(cuffs)}
    c = cuffs[-1]
    contact = SkinContact(
        c.name, c.link, np.array([0.01, -0.02, 0.3]), np.array([0, 0, 1.0]), 12.5, 3, 0.25
    )
    cdr = wire.contacts_cdr(wire.SkinFrame(0.25, (contact,), ((7, 2),)), index)
    got = wire.skin_input_of(cdr, cuffs)
    assert got.stamp == 0.25 and got.faults == (f"pad 7: {FAULT_REASONS[2]}",)
    (back,) = got.contacts
    assert (back.cuff, back.link, back.pad, back.force) == (c.name, c.link, 3, 12.5)
    np.testing.assert_array_equal(back.point, contact.point)
    # what a ROS 2 tool sees: a labelled Float64MultiArray
    m = messages.deserialize(cdr, wire.FLOAT64_ARRAY)
    assert m.layout.dim[1].label == ",".join(wire.CONTACT_FIELDS) and m.layout.data_offset == 4


def test_joint_states_commands_and_status_survive_the_wire() -> None:
    q, qd, tau = np.arange(3.0), -np.arange(3.0), np.ones(3)
    s = wire.joint_state_of(wire.joint_state_cdr(1.5, ["a", "b", "c"], q, qd, tau))
    assert s.t == 1.5 and np.array_equal(s.q, q) and np.array_equal(s.qd, qd)
    assert s.tau is not None and np.array_equal(s.tau, tau)
    assert wire.joint_state_of(wire.joint_state_cdr(0.0, ["a"], [1.0], [0.0])).tau is None
    np.testing.assert_array_equal(wire.floats_of(wire.velocity_cdr(qd)), qd)
    st = wire.status_of(wire.status_cdr(2.0, "stopped", 0.5, "stop at 1.000: x", 1))
    assert st["mode"] == "stopped" and st["event"] == "stop at 1.000: x"
    assert wire.board_bytes_of(wire.board_cdr(b"\x00\xffab")) == b"\x00\xffab"


def test_a_session_starts_a_router_where_none_runs_and_joins_one_that_does() -> None:
    endpoint = _free_endpoint()
    lines: list[str] = []
    got, router = find_router(endpoint, log=lines.append)
    assert got == endpoint and router is not None and rmw_zenoh.router_listening(endpoint)
    try:
        again, second = find_router(endpoint, log=lines.append)
        assert again == endpoint and second is None
        assert lines == [
            f"started a Zenoh router at {endpoint}",
            f"joining the Zenoh router at {endpoint}",
        ]
        assert find_router(connect="tcp/10.1.2.3:7447") == ("tcp/10.1.2.3:7447", None)
    finally:
        router.close()


@pytest.mark.parametrize("flag", ["--listen", "--connect"])
def test_up_with_a_malformed_endpoint_is_one_error_line(
    flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["up", "fig6", flag, "udp/nowhere"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("safetouch: error: endpoint 'udp/nowhere'") and "\n" not in err


def test_the_recorder_writes_the_wire_bytes_and_a_run_bags_topics(tmp_path: Path) -> None:
    """A live session's records (no processes) → its bag, read back with mcap."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from safetouch.ros.bag import TF_RATE_HZ, bag_info, topic_name
    from safetouch.ros.nodes.recorder_node import topics, write_live_bag

    robot = load_robot("cora")
    cuffs = robot.description.cuffs
    index = {c.name: i for i, c in enumerate(cuffs)}
    names, n, dt, t0_ns = list(robot.joint_names), 100, 0.002, 10**18
    q = np.linspace(0.0, 0.4, n)[:, None] * np.ones(robot.dof)
    records = [
        (
            wire.JOINT_STATES_TOPIC,
            wire.JOINT_STATE,
            t0_ns + k * 2_000_000,
            wire.joint_state_cdr(k * dt, names, q[k], np.zeros(robot.dof)),
        )
        for k in range(n)
    ]
    c = cuffs[-1]
    touch = SkinContact(
        c.name, c.link, np.array([0.01, 0.0, 0.1]), np.array([0, 1.0, 0]), 4.0, 2, 0.1
    )
    for k in range(n):
        frame = wire.SkinFrame(k * dt, (touch,) if k == 50 else ())
        cdr = wire.contacts_cdr(frame, index)
        records.append((wire.CONTACTS_TOPIC, wire.FLOAT64_ARRAY, t0_ns + k * 2_000_000 + 1, cdr))
    status = wire.status_cdr(0.0, "task", 0.1, "", 0)
    records.append((wire.STATUS_TOPIC, wire.DIAGNOSTICS, t0_ns + 5, status))
    folder = write_live_bag(tmp_path / "fig6" / "bag", robot, records[::-1])  # any order

    got: dict[str, list[tuple[int, object, bytes]]] = {}
    (mcap_file,) = folder.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, ch, msg, dec in reader.iter_decoded_messages():
            got.setdefault(ch.topic, []).append((msg.log_time, dec, msg.data))
    wrenches = {f"/skin/{topic_name(c.name)}/wrench" for c in cuffs}
    assert set(got) == {
        wire.JOINT_STATES_TOPIC,
        wire.CONTACTS_TOPIC,
        wire.STATUS_TOPIC,
        "/robot_description",
        "/tf",
        "/skin/contacts",
        *wrenches,
    }
    # the wire bytes as they came, at their receive times
    assert [(m[0], m[2]) for m in got[wire.JOINT_STATES_TOPIC]] == [
        (r[2], r[3]) for r in records[:n]
    ]
    ((t_urdf, urdf, _),) = got["/robot_description"]
    assert urdf.data == robot.urdf() and t_urdf == t0_ns
    # /tf at TF_RATE_HZ (≥ 50 Hz) of the 500 Hz states, stamped with their sim time
    tf = got["/tf"]
    assert len(tf) == round(n * dt * TF_RATE_HZ) and TF_RATE_HZ >= 50
    last = tf[-1][1]
    k = round(last.transforms[0].header.stamp.nanosec * 1e-9 / dt)
    assert tf[-1][0] == t0_ns + k * 2_000_000
    tool = next(x for x in last.transforms if x.child_frame_id == robot.description.tool_name)
    assert tool.header.frame_id and len(last.transforms) >= robot.dof
    # the touch: its cuff's wrench is force·normal in the link frame, once
    w = got[f"/skin/{topic_name(c.name)}/wrench"]
    assert len(w) == n and all(len(got[t]) == n for t in wrenches)
    forces = np.array([[m[1].wrench.force.x, m[1].wrench.force.y, m[1].wrench.force.z] for m in w])
    np.testing.assert_allclose(forces[50], [0.0, 4.0, 0.0])
    assert not np.any(np.delete(forces, 50, axis=0)) and w[50][1].header.frame_id == c.link
    arrows = [len(m[1].markers) - 1 for m in got["/skin/contacts"]]  # after a DELETEALL
    assert arrows == [int(k == 50) for k in range(n)]
    assert got["/skin/contacts"][50][1].markers[1].header.frame_id == c.link

    info = bag_info(folder)
    assert info.storage == "mcap" and abs(info.duration_s - (n - 1) * 0.002 - 1e-9) < 1e-9
    assert (wire.COMMAND_TOPIC, wire.JOINT_STATE) in topics(NodeOptions("fig6"))
    with pytest.raises(SafetouchError, match="exists already"):
        write_live_bag(folder, robot, records)


def test_the_sims_ground_truth_topics_and_messages() -> None:
    from safetouch.ros.bag import topic_name

    cdr = wire.point_cdr(1.5, "base", np.array([0.1, -0.2, 0.3]))
    p = messages.deserialize(cdr, wire.POINT_STAMPED)
    assert (p.header.frame_id, p.point.x, p.point.z) == ("base", 0.1, 0.3)
    assert wire.sim_topics(["person", "box 1"], person=True) == [
        ("/sim/contact_force/person", wire.FLOAT64),
        (f"/sim/contact_force/{topic_name('box 1')}", wire.FLOAT64),
        (wire.SIM_HAND_TOPIC, wire.POINT_STAMPED),
    ]


def test_realtime_goes_from_the_command_line_to_every_nodes_scheduler() -> None:
    from safetouch.ros.nodes.__main__ import parse
    from safetouch.ros.nodes.base import REALTIME_PRIORITY

    _kind, opts = parse(["controller", "--scenario", "fig6", "--realtime"])
    assert opts.realtime == REALTIME_PRIORITY and parse(["sim", *opts.argv()])[1] == opts
    assert parse(["sim", "--scenario", "fig6"])[1].realtime == 0  # off unless asked
    with pytest.raises(SafetouchError, match="realtime priority 100: expected 1-99"):
        NodeOptions("fig6", realtime=100)
    # in a child process (this one keeps its scheduler): SCHED_FIFO, or why not
    code = (
        "import os; from safetouch.ros.nodes.base import set_realtime; "
        "print(set_realtime(3)); "
        "print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)"
    )
    said, policy = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    if said == "real-time priority: SCHED_FIFO 3":
        assert policy == f"{os.SCHED_FIFO} 3"
    else:
        assert said.startswith("real-time priority refused") and policy == f"{os.SCHED_OTHER} 0"


def test_a_trace_is_off_unless_asked_and_reads_back_by_stamp(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from safetouch.ros.nodes.base import TRACE_ENV, Trace

    monkeypatch.delenv(TRACE_ENV, raising=False)
    off = Trace("off", ("a",))
    off.mark("a", 1.0)
    off.save()
    assert not off.on and not list(tmp_path.iterdir())
    monkeypatch.setenv(TRACE_ENV, str(tmp_path))
    trace = Trace("node", ("sent", "got"))
    trace.mark("sent", 0.0020000001, at=5.0)
    trace.mark("got", 0.002, at=6.0)
    trace.mark("got", 0.002, at=7.0)  # a second mark of a stamp: the first counts
    trace.save()
    assert Trace.read(str(tmp_path), "node", trace.events) == {
        "sent": {0.002: 5.0},
        "got": {0.002: 6.0},
    }
