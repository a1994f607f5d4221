"""What every live node shares: its options, its session and node, its stop signal and
its log lines.

A node is one process (``python -m safetouch.ros.nodes KIND …``). SIGINT and SIGTERM set
its stop event; it then leaves its loop, undeclares its entities (their liveliness tokens
go, so ROS 2 sees it leave) and closes its session. Each node prints one line per event
to stdout, ``[node] text`` — what ``safetouch up`` shows and the fault tests read.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from types import FrameType
from typing import Any

from safetouch.errors import RosLinkError
from safetouch.ros import rmw_zenoh
from safetouch.ros.nodes import wire


@dataclass(frozen=True)
class NodeOptions:
    """The settings every node of one live session shares.

    Attributes:
        scenario: scenario name or TOML file.
        connect: router endpoint(s) to join (``tcp/HOST:PORT``).
        domain: ROS domain id.
        seed: the skin board's seed.
        rate: control rate (Hz); None: the scenario's.
        duration: simulated time to run (s); None: the scenario's.
        robot: ``"sim"`` (``/joint_command`` JointState) or ``"ros2_control"``
            (Float64MultiArray velocities on ``velocity_topic``).
        velocity_topic: the ros2_control forward command controller's topic.
        state_timeout_periods: wall-clock control periods without a joint state (or
            command) after which the controller (or robot) stops.
        out: output folder: the recorder writes ``out/NAME/bag/``; None: no recorder.
        mode: the nodes' Zenoh session mode: ``"client"`` (every sample through the
            router: taking it down cuts every link) or ``"peer"`` (rmw_zenoh's own: the
            router introduces the nodes, which then talk directly — one hop less a
            message, but a router that goes down no longer cuts them apart).
        realtime: the nodes' real-time priority (Linux ``SCHED_FIFO``, 1–99, as
            ros2_control's controller manager runs; :func:`set_realtime`) once they
            have warmed up; 0: the normal scheduler.
    """

    scenario: str
    connect: tuple[str, ...] = (rmw_zenoh.DEFAULT_ROUTER,)
    domain: int = 0
    seed: int = 0
    rate: float | None = None
    duration: float | None = None
    robot: str = "sim"
    velocity_topic: str = wire.VELOCITY_TOPIC
    state_timeout_periods: float = 3.0
    out: str | None = None
    mode: str = "client"
    realtime: int = 0

    def __post_init__(self) -> None:
        if self.realtime and not 1 <= self.realtime <= 99:
            raise RosLinkError(f"realtime priority {self.realtime}: expected 1-99 (SCHED_FIFO)")

    @classmethod
    def from_args(cls, args: argparse.Namespace, **fields: Any) -> NodeOptions:
        """The options of a command line with :func:`add_session_arguments` (and
        ``scenario``); ``fields`` set the others."""
        a = args
        opts = cls(a.scenario, domain=a.domain, seed=a.seed, rate=a.rate, duration=a.duration)
        return replace(
            opts,
            robot=a.robot,
            velocity_topic=a.velocity_topic,
            mode=a.mode,
            realtime=a.realtime,
            **fields,
        )

    def argv(self) -> list[str]:
        """These options as command-line arguments of ``python -m safetouch.ros.nodes``."""
        out = ["--scenario", self.scenario, "--domain", str(self.domain), "--seed", str(self.seed)]
        for e in self.connect:
            out += ["--connect", e]
        if self.rate is not None:
            out += ["--rate", repr(self.rate)]
        if self.duration is not None:
            out += ["--duration", repr(self.duration)]
        out += ["--robot", self.robot, "--velocity-topic", self.velocity_topic]
        out += ["--state-timeout-periods", repr(self.state_timeout_periods), "--mode", self.mode]
        if self.out is not None:
            out += ["--out", self.out]
        if self.realtime:
            out += ["--realtime", str(self.realtime)]
        return out


#: The ``SCHED_FIFO`` priority of ``--realtime`` (ros2_control's controller manager: 50).
REALTIME_PRIORITY = 50
#: The argparse options of ``--realtime [PRIORITY]`` (off unless given; bare: the default).
REALTIME_OPTION: dict[str, Any] = {
    "type": int,
    "nargs": "?",
    "const": REALTIME_PRIORITY,
    "default": 0,
    "metavar": "PRIORITY",
}


def set_realtime(priority: int) -> str:
    """Put every thread of this process under Linux's ``SCHED_FIFO`` at ``priority``
    (1–99); the threads and processes they start later inherit it (so a process starts
    its children first). A node that blocks between messages then runs the
    moment its message arrives instead of waiting for a time slice behind the machine's
    other work; the kernel still leaves the others 5 % of the CPU
    (``sched_rt_runtime_us``). Returns what was done, for the log (a process without the
    right, or on another OS, keeps the normal scheduler: the words say why)."""
    try:
        for tid in os.listdir("/proc/self/task"):
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # a thread that has ended since
                continue
    except (OSError, AttributeError) as err:
        return f"real-time priority refused ({err}): the normal scheduler"
    return f"real-time priority: SCHED_FIFO {priority}"


def add_session_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options every node of a session shares (``safetouch up`` and
    ``python -m safetouch.ros.nodes``): ``--domain --seed --rate --duration --robot
    --velocity-topic --mode --realtime``."""
    p.add_argument("--domain", type=int, default=0, help="ROS domain id (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the skin board's noise")
    p.add_argument("--rate", type=float, help="control rate in Hz (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument(
        "--robot",
        choices=("sim", "ros2_control"),
        default="sim",
        help="sim: /joint_command JointState; ros2_control: Float64MultiArray velocities",
    )
    p.add_argument(
        "--velocity-topic",
        default=wire.VELOCITY_TOPIC,
        help=f"the ros2_control command topic (default {wire.VELOCITY_TOPIC})",
    )
    p.add_argument(
        "--mode",
        choices=rmw_zenoh.SESSION_MODES,
        default="client",
        help="client: every sample through the router (default); peer: rmw_zenoh's mode, "
        "the nodes talk directly once the router has introduced them (faster; a router "
        "that goes down no longer cuts them apart)",
    )
    p.add_argument(
        "--realtime",
        **REALTIME_OPTION,
        help="run the nodes (and the router this process starts) at real-time priority "
        f"(SCHED_FIFO, default {REALTIME_PRIORITY}) once warm: on a loaded machine the "
        "scheduler then wakes them at once (needs root or CAP_SYS_NICE; else a warning)",
    )


class Mailbox:
    """The newest inputs of a node: written by Zenoh's threads, waited for by its loop.

    Subclasses hold the values as attributes; :meth:`put` sets them and wakes the loop,
    :meth:`wait` waits (under the lock) until a condition on them holds.
    """

    def __init__(self) -> None:
        self.cond = threading.Condition()

    def put(self, **values: object) -> None:
        """Set the attributes ``values`` and wake the waiting loop."""
        with self.cond:
            for k, v in values.items():
                setattr(self, k, v)
            self.cond.notify_all()

    def wait(self, ready: Callable[[], bool], timeout: float) -> bool:
        """Wait up to ``timeout`` (s) until ``ready()``; whether it holds."""
        with self.cond:
            return self.cond.wait_for(ready, timeout)


def freeze_heap() -> None:
    """Collect the garbage of the start-up and move every object left (modules, numba's
    kernels, the warm-up's caches: ~150 000 objects) out of the cyclic collector's
    reach (:func:`gc.freeze`). Otherwise each of the collector's full passes (Python
    starts one once enough new objects have survived) scans them all: 330 ms for the
    controller node's heap at load 10, a pause in which the node answers nothing."""
    gc.collect()
    gc.freeze()


#: Environment variable naming a folder: every node then records :class:`Trace` marks
#: and writes them there as ``<node>.npy`` when it stops (off by default).
TRACE_ENV = "SAFETOUCH_TRACE"


class Trace:
    """Timestamps of a node's hot path, for the benchmark's per-hop breakdown.

    Each :meth:`mark` keeps (event, message stamp (s), ``time.perf_counter()`` (s)) —
    the monotonic clock, the same in every process of the machine — in memory;
    :meth:`save` writes them as an (n, 3) float array ``<folder>/<name>.npy``. Off (every
    mark a no-op) unless ``SAFETOUCH_TRACE`` names a folder.

    Args:
        name: the file's name (the node's).
        events: the event names (saved as their index here).
    """

    def __init__(self, name: str, events: tuple[str, ...]) -> None:
        self.name, self.events = name, events
        self.folder = os.environ.get(TRACE_ENV) or None
        self.on = self.folder is not None
        self._index = {ev: i for i, ev in enumerate(events)}
        self._rows: list[tuple[int, float, float]] = []

    def mark(self, event: str, stamp: float, at: float | None = None) -> None:
        """Record ``event`` (one of ``events``) of the message stamped ``stamp`` (s), now
        or ``at`` (a ``perf_counter`` time)."""
        if self.on:
            now = time.perf_counter() if at is None else at
            self._rows.append((self._index[event], stamp, now))

    def save(self) -> None:
        """Write the marks (when on)."""
        if self.folder is not None:
            import numpy as np

            np.save(os.path.join(self.folder, f"{self.name}.npy"), np.array(self._rows, float))

    @staticmethod
    def read(folder: str, name: str, events: tuple[str, ...]) -> dict[str, dict[float, float]]:
        """The marks a node saved: event → {stamp rounded to 1 µs: its first time (s)}."""
        import numpy as np

        rows = np.load(os.path.join(folder, f"{name}.npy")).reshape(-1, 3)
        out: dict[str, dict[float, float]] = {ev: {} for ev in events}
        for i, stamp, at in rows.tolist():
            out[events[int(i)]].setdefault(round(stamp, 6), at)
        return out


class LiveNode:
    """A node's session, ROS node, stop event and log. Made once the node has warmed up:
    it freezes the heap built so far (:func:`freeze_heap`).

    Args:
        name: the ROS node name.
        options: the session's options.
    """

    def __init__(self, name: str, options: NodeOptions) -> None:
        self.name = name
        self.options = options
        self.stop = threading.Event()
        freeze_heap()
        self._cpu0, self._wall0 = time.process_time(), time.monotonic()
        self.session = rmw_zenoh.open_session(options.connect, options.mode)
        self.node = rmw_zenoh.Node(self.session, name, options.domain)
        self._inputs: list[rmw_zenoh.Subscription | rmw_zenoh.QueuedSubscription] = []
        if options.realtime:  # Zenoh's threads are running now: they go too
            self.log(set_realtime(options.realtime))

    def install_signals(self) -> None:
        """SIGINT / SIGTERM set the stop event (main thread only)."""

        def handler(signum: int, frame: FrameType | None) -> None:
            self.stop.set()

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    def log(self, text: str) -> None:
        """One line ``[name] text`` on stdout."""
        sys.stdout.write(f"[{self.name}] {text}\n")
        sys.stdout.flush()

    def publisher(self, topic: str, ros_type: str) -> rmw_zenoh.Publisher:
        """A publisher of ``ros_type`` on ``topic``."""
        return self.node.publisher(topic, ros_type, wire.type_hash(ros_type))

    def subscription(
        self, topic: str, ros_type: str, callback: rmw_zenoh.Callback
    ) -> rmw_zenoh.Subscription:
        """A subscription of ``ros_type`` on ``topic``."""
        sub = self.node.subscription(topic, ros_type, wire.type_hash(ros_type), callback)
        self._inputs.append(sub)
        return sub

    def load(self) -> str:
        """The CPU time this process used since the node was made, all threads (s), and
        its share of the wall clock: what a real-time node takes from the machine."""
        cpu, wall = time.process_time() - self._cpu0, time.monotonic() - self._wall0
        return f"CPU {cpu:.2f} s in {wall:.1f} s ({100 * cpu / max(wall, 1e-9):.0f} % of a core)"

    def queued_subscription(self, topic: str, ros_type: str) -> rmw_zenoh.QueuedSubscription:
        """A subscription of ``ros_type`` on ``topic`` that the node's thread reads."""
        sub = self.node.queued_subscription(topic, ros_type, wire.type_hash(ros_type))
        self._inputs.append(sub)
        return sub

    def log_inputs(self, superseded: dict[str, int]) -> None:
        """One line per subscription: the messages that came, those missing from their
        publishers' sequence numbers (lost in transport,
        :class:`~safetouch.ros.rmw_zenoh.SequenceGaps`) and, for the topics in
        ``superseded`` (topic → count), those the node had but passed over for a newer
        one — two different losses, apart from a period lost end to end."""
        for sub in self._inputs:
            extra = f", {superseded[sub.topic]} superseded" if sub.topic in superseded else ""
            self.log(f"input {sub.topic}: {sub.gaps}{extra}")

    def close(self) -> None:
        """Undeclare the node's entities and close the session."""
        try:
            self.node.close()
        finally:
            self.session.close()
