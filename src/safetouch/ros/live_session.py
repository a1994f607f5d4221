"""A live session: the router, then one process per node, until done or Ctrl-C.

:func:`run_live` joins the Zenoh router at the endpoint (``tcp/127.0.0.1:7447`` by
default, where ``rmw_zenohd`` listens) if one answers there, else starts one in this
process; with ``connect`` it joins that router (another machine's) and starts none.
Then it starts the recorder (with ``options.out``), skin, controller and sim nodes
(``python -m safetouch.ros.nodes``) and waits for the sim node, which ends the session
after the scenario's duration; the recorder stops last and writes the bag.
Ctrl-C (or SIGTERM) sends SIGINT to every node; they stop cleanly (the controller sends
a zero-velocity command first); a node that does not leave within ``grace`` seconds is
killed. A node that dies ends the session too — the others stop on their watchdogs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from types import FrameType

import zenoh

from safetouch.ros import rmw_zenoh
from safetouch.ros.nodes.base import NodeOptions, set_realtime

#: Start order: the consumers first, the sim (the clock) last.
NODE_KINDS = ("recorder", "skin", "controller", "sim")
#: Seconds the recorder has to write its bag once the others have stopped.
RECORDER_GRACE = 60.0


def node_command(kind: str, options: NodeOptions) -> list[str]:
    """The command line that runs one node."""
    return [sys.executable, "-m", "safetouch.ros.nodes", kind, *options.argv()]


def start_node(kind: str, options: NodeOptions, **popen: object) -> subprocess.Popen[str]:
    """Start one node as a child process (its output lines on its stdout)."""
    return subprocess.Popen(node_command(kind, options), text=True, **popen)  # type: ignore[call-overload]


def stop_nodes(procs: dict[str, subprocess.Popen[str]], grace: float = 5.0) -> None:
    """SIGINT every node still running; kill those that outlive ``grace`` seconds."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for p in procs.values():
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def find_router(
    listen: str | None = None, connect: str | None = None, log: Callable[[str], None] = print
) -> tuple[str, zenoh.Session | None]:
    """The router endpoint of a session, and the router this process started (or None).

    ``connect``: that router, none started. Else ``listen`` (default
    ``tcp/127.0.0.1:7447``): join the router there if one answers, else start one.

    Raises:
        RosLinkError: a malformed endpoint, or a router that cannot be started.
    """
    if connect is not None:
        rmw_zenoh.router_listening(connect)  # validates the endpoint
        return connect, None
    endpoint = listen or rmw_zenoh.DEFAULT_ROUTER
    if rmw_zenoh.router_listening(endpoint):
        log(f"joining the Zenoh router at {endpoint}")
        return endpoint, None
    router = rmw_zenoh.start_router(endpoint)
    log(f"started a Zenoh router at {endpoint}")
    return endpoint, router


def run_live(
    options: NodeOptions,
    listen: str | None = None,
    connect: str | None = None,
    log: Callable[[str], None] = print,
    grace: float = 5.0,
) -> int:
    """Run one live session; returns the sim node's exit code (1 if a node failed).

    Args:
        options: the nodes' options (their ``connect`` is set here).
        listen: where to find or start the router (default ``tcp/127.0.0.1:7447``).
        connect: join this router and start none (``listen`` is then ignored).
        log: where the session's own lines go.
        grace: seconds a node has to stop after SIGINT.

    Raises:
        RosLinkError: a malformed endpoint, or a router that cannot be started.
    """
    endpoint, router = find_router(listen, connect, log)
    opts = replace(options, connect=(endpoint,))
    procs: dict[str, subprocess.Popen[str]] = {}
    stopping = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stopping.append(signum)

    old = signal.signal(signal.SIGTERM, on_signal)
    code = 0
    try:
        for kind in NODE_KINDS:
            if kind != "recorder" or opts.out is not None:
                procs[kind] = start_node(kind, opts, env=dict(os.environ))
        if router is not None and opts.realtime:  # the router's threads (nodes started)
            log(f"router: {set_realtime(opts.realtime)}")
        while not stopping:
            done = {k: p.returncode for k, p in procs.items() if p.poll() is not None}
            if "sim" in done:
                code = done["sim"]
                break
            if done:
                log(f"node {', '.join(done)} ended (exit {list(done.values())}): stopping")
                code = 1
                break
            time.sleep(0.05)
    except KeyboardInterrupt:
        log("Ctrl-C: stopping every node")
    finally:
        recorder = {k: p for k, p in procs.items() if k == "recorder"}
        stop_nodes({k: p for k, p in procs.items() if k != "recorder"}, grace)
        stop_nodes(recorder, RECORDER_GRACE)  # after the others: it writes the bag
        signal.signal(signal.SIGTERM, old)
        if router is not None:
            router.close()
    return code


__all__ = ["NODE_KINDS", "find_router", "node_command", "run_live", "start_node", "stop_nodes"]
