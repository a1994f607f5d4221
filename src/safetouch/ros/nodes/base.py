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
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from types import FrameType
from typing import Any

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

    @classmethod
    def from_args(cls, args: argparse.Namespace, **fields: Any) -> NodeOptions:
        """The options of a command line with :func:`add_session_arguments` (and
        ``scenario``); ``fields`` set the others."""
        a = args
        opts = cls(a.scenario, domain=a.domain, seed=a.seed, rate=a.rate, duration=a.duration)
        return replace(opts, robot=a.robot, velocity_topic=a.velocity_topic, mode=a.mode, **fields)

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
        return out


def add_session_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options every node of a session shares (``safetouch up`` and
    ``python -m safetouch.ros.nodes``): ``--domain --seed --rate --duration --robot
    --velocity-topic --mode``."""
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
        self.session = rmw_zenoh.open_session(options.connect, options.mode)
        self.node = rmw_zenoh.Node(self.session, name, options.domain)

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
        return self.node.subscription(topic, ros_type, wire.type_hash(ros_type), callback)

    def close(self) -> None:
        """Undeclare the node's entities and close the session."""
        try:
            self.node.close()
        finally:
            self.session.close()
