"""Live-node benchmark: skin frame in → joint command out across processes over Zenoh,
against the same chain as a plain in-process call.

    python benchmarks/bench_zenoh.py [--quick] [--seconds S] [--rate HZ] [--mode peer]
                                     [--realtime [PRIORITY]] [--up [--bag]] [--trace DIR]
                                     [--probe]

**The driver (default).** This process plays the robot and its skin board at ``--rate``
(500 Hz), a light stand-in for the sim node that runs no physics (so the physics does not
take the cores the chain runs on): each period it publishes the board's bytes (two 1 kHz
frames of the simulated board, made before the clock starts) on ``/skin/board`` and the
joint state on ``/joint_states``, in rmw_zenoh's wire format, to a skin node and a
controller node (``python -m safetouch.ros.nodes``, real child processes) through a Zenoh
router in this process (``--mode peer``: the sessions are peers the router introduces,
and the samples go directly between them). The latency of a period is the time from
publishing its board bytes to receiving the ``/joint_command`` stamped with its state; a
period whose command has not arrived 0.2 s after the last period is lost.

**``--up``.** The whole live session instead, ``safetouch up fig6 --no-bag`` (sim node
with physics, person and board; skin node; controller node; the router; ``--bag``: and
the recorder node): the same two instants, taken by the sim node.

Every node traces its hops (``SAFETOUCH_TRACE``; :class:`~safetouch.ros.nodes.base.Trace`)
and the table below the row gives each hop's median and p99. ``--realtime`` runs the
nodes, the router and the driver under ``SCHED_FIFO`` (``safetouch up --realtime``).
The baseline does the same work as one in-process call per period: frame decoding, touch
decoding, contacts, ``HapticController.step``.

Beside the end-to-end "lost" (a period whose command never came back), each node and the
driver print per input topic the messages that came, those missing from their
publishers' sequence numbers (the attachment's: lost in transport) and those the node
had but passed over for a newer one (superseded: the skin node decodes a backlog as one
chunk and publishes the newest frame's contacts; the controller drops stale states).

``--probe``: the machine's own stalls beside the run — a process of its own at
``SCHED_FIFO`` 99, above every node, that sleeps to each 2 ms deadline and records how
late it woke (a cyclictest): what holds back every thread of the machine (the
hypervisor, the kernel, other work's I/O), not the chain. The benchmark prints its
figures and, for each burst of lost periods, the longest stall of the probe within
three periods of it.

Targets (issue 12): median ≤ 1 ms, p99 ≤ 5 ms at 500 Hz, 0 lost in 60 s (``--quick``:
5 s). On a shared 2-core machine the figures depend on the load: the table prints it.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from safetouch.control import HapticController
from safetouch.control.types import JointCommand, JointState, SkinInput
from safetouch.model.robot import load_robot
from safetouch.ros import rmw_zenoh
from safetouch.ros.live_session import start_node, stop_nodes
from safetouch.ros.nodes import controller_node as ctl_node
from safetouch.ros.nodes import sim_node, skin_node, wire
from safetouch.ros.nodes.base import (
    REALTIME_OPTION,
    REALTIME_PRIORITY,
    TRACE_ENV,
    NodeOptions,
    Trace,
    freeze_heap,
    set_realtime,
)
from safetouch.ros.nodes.skin_node import SkinHost
from safetouch.sim.runner import controller_config
from safetouch.sim.scenario import load_scenario
from safetouch.skin import SimulatedSkin, SkinLayout, encode_frame

SCENARIO = "fig6"
MEDIAN_MS, P99_MS = 1.0, 5.0
#: Wall-clock seconds after the last period in which a command still counts.
GRACE = 0.2
#: The machine probe (``--probe``): its ``SCHED_FIFO`` priority (above the nodes'), its
#: period (s) and the lateness (s) of a wake-up that counts as a stall.
PROBE_PRIORITY, PROBE_PERIOD, STALL = 99, 0.002, 0.001


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


class _Board:
    """The simulated board, sampled at 1 kHz: the bytes of one control period."""

    def __init__(self, pads: int, per_period: int, physics_dt: float) -> None:
        self.skin = SimulatedSkin(pads, seed=0)
        self.centre = np.full(pads, 0.5)
        self.zero = np.zeros(pads)
        self.per_period, self.physics_dt = per_period, physics_dt
        self.seq = 0

    def period(self, t: float) -> bytes:
        out = bytearray()
        for i in range(self.per_period):
            stamp = t - (self.per_period - 1 - i) * self.physics_dt
            ch = self.skin.step(self.centre, self.centre, self.zero)
            out += encode_frame(self.seq, round(stamp * 1e6), ch)
            self.seq += 1
        return bytes(out)


def _baseline(periods: int, rate: float) -> np.ndarray:
    """Per-period cost (s) of the chain as one in-process call."""
    sc = load_scenario(SCENARIO)
    robot = load_robot(sc.robot)
    cfg = controller_config(sc).with_changes(cycle={"rate_hz": rate})
    ctl = HapticController(robot, cfg)
    q = np.asarray(sc.start, float)
    ctl.reset(JointState(0.0, q, np.zeros(robot.dof)))
    layout = SkinLayout.from_cuffs(robot.description.cuffs)
    host = SkinHost(layout, 0)
    steps = max(1, round(1.0 / rate / sc.physics_dt))
    board = _Board(layout.pad_count, steps, sc.physics_dt)
    dt = 1.0 / rate
    qd = np.zeros(robot.dof)
    out = np.empty(periods)
    for k in range(periods):
        t = k * dt
        raw = board.period(t)
        t0 = time.perf_counter()
        frame = host.feed(raw)
        skin = SkinInput(t) if frame is None else SkinInput(frame.stamp, frame.contacts)
        cmd = ctl.step(JointState(t, q, qd), skin, t)
        out[k] = time.perf_counter() - t0
        q, qd = cmd.q, cmd.qd
    return out


#: The hops of one period, in order: (process, event) as the nodes' traces name them
#: ("driver": this process, or the sim node with ``--up``).
HOPS = (
    ("driver", "board put"),
    ("skin", "received"),
    ("skin", "decoded"),
    ("skin", "sent"),
    ("controller", "skin"),
    ("controller", "skin ready"),
    ("controller", "stepped"),
    ("controller", "sent"),
    ("driver", "command"),
)
#: Hops off the chain's critical path (the joint state's), also printed.
SIDE_HOPS = (
    (("driver", "board put"), ("controller", "state")),
    (("controller", "state"), ("controller", "taken")),
)


Marks = dict[tuple[str, str], dict[float, float]]


def _marks(folder: str, driver: dict[str, dict[float, float]]) -> Marks:
    """Every trace mark of the run: (process, event) → {period stamp: perf_counter s}."""
    at = {("driver", ev): marks for ev, marks in driver.items()}
    for proc, events in (("skin", skin_node.TRACE_EVENTS), ("controller", ctl_node.TRACE_EVENTS)):
        for ev, marks in Trace.read(folder, proc, events).items():
            at[(proc, ev)] = marks
    return at


def _span_ms(at: Marks, a: tuple[str, str], b: tuple[str, str]) -> np.ndarray:
    """The times (ms) from mark ``a`` to mark ``b`` of each period that has both."""
    return np.array([at[b][t] - w for t, w in at[a].items() if t in at[b]]) * 1e3


def _hops(at: Marks) -> None:
    """Print the median and p99 of each hop of the chain from the nodes' traces."""
    print(f"{'hop':44s} {'median ms':>10s} {'p99 ms':>8s}")
    for a, b in [*itertools.pairwise(HOPS), *SIDE_HOPS]:
        v = _span_ms(at, a, b)
        if v.size:
            name = f"{a[0]} {a[1]} → {b[0]} {b[1]}"
            print(f"{name:44s} {np.median(v):10.3f} {np.percentile(v, 99):8.3f}")


def _runs(ts: list[float], dt: float) -> list[list[float]]:
    """Sorted period stamps (s) as runs of consecutive periods."""
    runs: list[list[float]] = []
    for t in ts:
        if runs and t - runs[-1][-1] < 1.5 * dt:
            runs[-1].append(t)
        else:
            runs.append([t])
    return runs


def _bursts(ts: list[float], dt: float) -> str:
    """Sorted stamps as runs of consecutive periods: ``0.002–0.034 s (17)``."""
    return ", ".join(f"{r[0]:.3f}–{r[-1]:.3f} s ({len(r)})" for r in _runs(ts, dt)[:8])


def _probe(out: str, cpu: int) -> None:
    """A machine probe's process (``--probe``): pinned to ``cpu`` at
    :data:`PROBE_PRIORITY`, sleep to each :data:`PROBE_PERIOD` deadline until SIGINT (at
    most an hour), then save (deadline, lateness) of every wake-up (s, ``perf_counter``:
    the machine's monotonic clock, as in the nodes' traces) as an (n, 2) array in
    ``out``. Nothing of the chain can hold it back (it preempts every node), so a late
    wake-up is that CPU taken from the machine: the hypervisor, the kernel."""
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    os.sched_setaffinity(0, {cpu})
    print(f"machine probe on CPU {cpu}: {set_realtime(PROBE_PRIORITY)}", flush=True)
    gc.disable()
    rows = np.empty((round(3600 / PROBE_PERIOD), 2))
    t0 = time.perf_counter()
    k = 0
    while k < len(rows) and not stop.is_set():
        due = t0 + (k + 1) * PROBE_PERIOD
        if (lag := due - time.perf_counter()) > 0:
            time.sleep(lag)
        rows[k] = due, time.perf_counter() - due
        k += 1
    np.save(out, rows[:k])


def _start_probes(folder: str) -> dict[int, subprocess.Popen[str]]:
    """Start one machine probe (:func:`_probe`) per CPU; their rows go to ``folder``."""
    cmd = [sys.executable, __file__, "--probe-child"]
    return {
        cpu: subprocess.Popen([*cmd, os.path.join(folder, f"probe{cpu}.npy"), str(cpu)], text=True)
        for cpu in sorted(os.sched_getaffinity(0))
    }


def _stop_probes(
    procs: dict[int, subprocess.Popen[str]], folder: str, a: float, b: float
) -> dict[int, np.ndarray]:
    """Stop the probes; each CPU's rows with a deadline from ``a`` to ``b`` (s)."""
    for proc in procs.values():
        proc.send_signal(signal.SIGINT)
    out = {}
    for cpu, proc in procs.items():
        proc.wait(30.0)
        rows = np.load(os.path.join(folder, f"probe{cpu}.npy"))
        out[cpu] = rows[(rows[:, 0] >= a) & (rows[:, 0] <= b)]
    return out


def _stalls(rows: np.ndarray) -> np.ndarray:
    """A probe's stalls, (m, 2): start and length (s) — a wake-up more than
    :data:`STALL` later than what the one before it leaves over (a 13 ms stall makes the
    next wake-ups late by 11, 9, … ms too: one stall)."""
    due, late = rows[:, 0], rows[:, 1]
    carried = np.maximum(np.r_[0.0, late[:-1]] - PROBE_PERIOD, 0.0)
    new = late > carried + STALL
    return np.stack([due[new], late[new]], 1)


def _probe_report(
    probes: dict[int, np.ndarray], sent: dict[float, float], lost: list[float], dt: float
) -> str:
    """The probes' figures and, per burst of lost periods, the longest stall of a CPU
    within three periods of it (``sent``: period stamp → when its board bytes went out)."""
    lines, every = [], []
    for cpu, rows in probes.items():
        late_ms, st = rows[:, 1] * 1e3, _stalls(rows)
        every.append(st)
        lines.append(
            f"  CPU {cpu}: {len(rows)} wake-ups, late median {np.median(late_ms):.3f} ms, p99 "
            f"{np.percentile(late_ms, 99):.3f}, max {late_ms.max():.3f} ms; stalls > "
            f"{STALL * 1e3:g} ms: {len(st)}, > 3 periods ({3 * dt * 1e3:g} ms): "
            f"{int(np.sum(st[:, 1] > 3 * dt))}"
        )
    st = np.concatenate(every)
    parts = []
    for r in _runs(lost, dt):
        a, b = sent[r[0]] - 3 * dt, sent[r[-1]] + 3 * dt
        near = st[(st[:, 0] <= b) & (st[:, 0] + st[:, 1] >= a), 1]
        what = f"stall {near.max() * 1e3:.1f} ms" if near.size else "no stall"
        parts.append(f"{r[0]:.3f} s ({len(r)}): {what}")
    head = f"machine probes (SCHED_FIFO {PROBE_PRIORITY}, {PROBE_PERIOD * 1e3:g} ms sleeps)"
    text = "\n".join([head, *lines])
    if parts:
        hit = sum(not p.endswith("no stall") for p in parts)
        text += f"\n  lost bursts beside a machine stall: {hit} of {len(parts)}: "
        text += ", ".join(parts[:12])
    return text


def _where_lost(at: Marks, lost: list[float]) -> str:
    """How far the lost periods got: no contacts published for them by the skin node, no
    cycle in the controller, or a command sent that did not come back."""
    skin, cycle, sent = (
        at[k] for k in (("skin", "received"), ("controller", "taken"), ("controller", "sent"))
    )
    n = (
        sum(t not in skin for t in lost),
        sum(t in skin and t not in cycle for t in lost),
        sum(t in sent for t in lost),
    )
    return (
        f"no contacts of their own {n[0]} (the skin node decoded them in a chunk with later"
        f" ones, or never had them), no cycle {n[1]}, command sent but not back {n[2]}"
    )


class _Run:
    """One live run: per period stamp (s, rounded to 1 µs), when its board bytes went out
    and when its command came back (``perf_counter`` s), and the nodes' lines."""

    def __init__(self) -> None:
        self.sent: dict[float, float] = {}
        self.arrived: dict[float, float] = {}
        self.lines: list[str] = []
        #: how late (s) the driver put each period's bytes after its due time (the
        #: harness's own delays; empty with ``--up``)
        self.late: list[float] = []

    def collect(self, proc: subprocess.Popen[str]) -> None:
        """Gather ``proc``'s output lines on a thread."""
        out = proc.stdout
        assert out is not None
        threading.Thread(target=lambda: self.lines.extend(out), daemon=True).start()


def _drive(seconds: float, rate: float, opts: NodeOptions, env: dict[str, str]) -> _Run:
    """The driver run: this process plays the robot and the board (module docstring)."""
    sc = load_scenario(SCENARIO)
    robot = load_robot(sc.robot)
    steps = max(1, round(1.0 / rate / sc.physics_dt))
    board = _Board(SkinLayout.from_cuffs(robot.description.cuffs).pad_count, steps, sc.physics_dt)
    dt = steps * sc.physics_dt
    periods = round(seconds / dt)
    # the board's bytes do not depend on the arm: made before the clock starts, so that
    # this process's own work in a period is only the joint state and two puts — and
    # before this process goes real-time: seconds of work under SCHED_FIFO use up the
    # kernel's real-time budget (95 % of each second, sched_rt_runtime_us) and every
    # real-time thread, the nodes' too, is then throttled for the rest of that second
    # (the ~40 ms stalls and skin-watchdog stops in the first 0.1 s of the 10–60 s runs)
    boards = [wire.board_cdr(board.period(k * dt)) for k in range(periods)]
    endpoint = opts.connect[0]
    router = rmw_zenoh.start_router(endpoint)
    run = _Run()
    procs = {}
    for kind in ("skin", "controller"):
        procs[kind] = start_node(kind, opts, stdout=subprocess.PIPE, env=env)
        run.collect(procs[kind])
    if opts.realtime:  # the router's threads and this one (the nodes are started)
        print(f"driver and router: {set_realtime(opts.realtime)}")
    session = rmw_zenoh.open_session([endpoint], opts.mode)
    node = rmw_zenoh.Node(session, "bench_robot")
    latest: list[JointCommand | None] = [None]

    def on_cmd(data: bytes, _att: object) -> None:
        now = time.perf_counter()
        cmd = wire.command_of(data)
        run.arrived.setdefault(round(cmd.t, 6), now)
        latest[0] = cmd

    hj = wire.type_hash(wire.JOINT_STATE)
    commands = node.subscription(wire.COMMAND_TOPIC, wire.JOINT_STATE, hj, on_cmd)
    h8 = wire.type_hash(wire.UINT8_ARRAY)
    board_pub = node.publisher(wire.BOARD_TOPIC, wire.UINT8_ARRAY, h8)
    state_pub = node.publisher(wire.JOINT_STATES_TOPIC, wire.JOINT_STATE, hj)
    deadline = time.monotonic() + 180.0
    while time.monotonic() < deadline:  # both nodes warm, declared and matched
        tokens = rmw_zenoh.graph(session)
        if (
            rmw_zenoh.entities_on(tokens, "MS", wire.JOINT_STATES_TOPIC)
            and rmw_zenoh.entities_on(tokens, "MS", wire.BOARD_TOPIC)
            and rmw_zenoh.entities_on(tokens, "MP", wire.COMMAND_TOPIC)
            and board_pub.matched
            and state_pub.matched
        ):
            break
        time.sleep(0.2)
    time.sleep(0.2)  # the command publisher's route to us (declared with its token)
    names = list(robot.joint_names)
    q = np.asarray(sc.start, float)
    qd = np.zeros(robot.dof)
    # the driver is the harness, not the chain: no collector pass over its growing
    # dicts in the timed loop (the nodes freeze their start-up heap likewise)
    freeze_heap()
    gc.disable()
    wall0 = time.perf_counter()
    for k in range(periods):
        t = k * dt
        js = wire.joint_state_cdr(t, names, q, qd)
        run.sent[round(t, 6)] = now = time.perf_counter()
        run.late.append(now - (wall0 + k * dt))
        board_pub.put(boards[k])
        state_pub.put(js)
        cmd = latest[0]
        if cmd is not None:
            q, qd = cmd.q, cmd.qd
        lag = wall0 + (k + 1) * dt - time.perf_counter()
        if lag > 0:
            time.sleep(lag)
    time.sleep(GRACE)
    gc.enable()
    run.arrived = dict(run.arrived)  # a copy: later arrivals do not count
    run.lines.append(f"[driver] input {wire.COMMAND_TOPIC}: {commands.gaps}")
    node.close()
    session.close()
    stop_nodes(procs)
    router.close()
    return run


def _up(
    seconds: float, rate: float, opts: NodeOptions, env: dict[str, str], bag: bool = False
) -> _Run:
    """The ``safetouch up`` run: the whole session (with the recorder node if ``bag``);
    the sim node's trace has the instants."""
    out = ["--out", env[TRACE_ENV]] if bag else ["--no-bag"]
    cmd = [sys.executable, "-m", "safetouch.cli", "up", SCENARIO, *out]
    cmd += ["--listen", opts.connect[0], "--duration", repr(seconds), "--rate", repr(rate)]
    cmd += ["--mode", opts.mode]
    if opts.realtime:
        cmd += ["--realtime", str(opts.realtime)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)
    run = _Run()
    run.collect(proc)
    proc.wait()
    time.sleep(0.2)  # the last lines
    marks = Trace.read(env[TRACE_ENV], "sim", sim_node.TRACE_EVENTS)
    run.sent = marks["board put"]
    last = max(run.sent.values(), default=0.0) + GRACE
    run.arrived = {t: w for t, w in marks["command"].items() if w <= last}
    return run


def _row(name: str, ms: np.ndarray, lost: str) -> str:
    if not ms.size:
        return f"{name:34s} {'-':>10s} {'-':>8s} {'-':>8s} {lost:>10s}"
    return (
        f"{name:34s} {np.median(ms):10.3f} {np.percentile(ms, 99):8.3f} {ms.max():8.3f} {lost:>10s}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s instead of 60 s")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument(
        "--mode",
        choices=rmw_zenoh.SESSION_MODES,
        default="client",
        help="the sessions' mode: client (through the router, the default) or peer",
    )
    ap.add_argument(
        "--realtime",
        **REALTIME_OPTION,
        help=f"nodes, router and driver under SCHED_FIFO (default {REALTIME_PRIORITY})",
    )
    ap.add_argument("--up", action="store_true", help="the whole `safetouch up` session")
    ap.add_argument("--bag", action="store_true", help="--up with the recorder node")
    ap.add_argument("--trace", metavar="DIR", help="keep the nodes' traces in DIR")
    ap.add_argument("--no-baseline", action="store_true", help="skip the in-process call")
    ap.add_argument(
        "--probe", action="store_true", help="the machine's own stalls beside the run (a probe)"
    )
    ap.add_argument("--probe-child", nargs=2, metavar=("OUT", "CPU"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.probe_child:
        _probe(a.probe_child[0], int(a.probe_child[1]))
        return 0
    seconds = a.seconds or (5.0 if a.quick else 60.0)
    load = os.getloadavg()[0]
    folder = a.trace or tempfile.mkdtemp(prefix="bench_zenoh_")
    os.makedirs(folder, exist_ok=True)
    env = {**os.environ, TRACE_ENV: folder}
    opts = NodeOptions(
        SCENARIO, connect=(_free_endpoint(),), rate=a.rate, mode=a.mode, realtime=a.realtime
    )
    base = None if a.no_baseline else _baseline(min(2000, round(seconds * a.rate)), a.rate) * 1e3
    probes = _start_probes(folder) if a.probe else None
    if a.up:
        run = _up(seconds, a.rate, opts, env, a.bag)
    else:
        run = _drive(seconds, a.rate, opts, env)
    probed = None
    if probes is not None:
        sent = run.sent.values()
        probed = _stop_probes(probes, folder, min(sent), max(sent) + GRACE)
    what = "driver → skin + controller nodes"
    if a.up:
        what = "safetouch up, recorder" if a.bag else "safetouch up --no-bag"
    rt = f", SCHED_FIFO {a.realtime}" if a.realtime else ""
    print(
        f"skin frame in → joint command out, {a.rate:g} Hz, {seconds:g} s, {a.mode} "
        f"sessions{rt}, load {load:.1f} (at the end {os.getloadavg()[0]:.1f})"
    )
    lat_ms = np.array([run.arrived[t] - s for t, s in run.sent.items() if t in run.arrived]) * 1e3
    lost_at = sorted(t for t in run.sent if t not in run.arrived)
    lost = f"{len(lost_at)}/{len(run.sent)}"
    at = _marks(folder, {"board put": run.sent, "command": run.arrived})
    # the driver's own marks beside the nodes' (stamp, board put, command back or NaN)
    rows = [(t, s, run.arrived.get(t, np.nan)) for t, s in run.sent.items()]
    np.save(os.path.join(folder, "driver.npy"), np.array(rows, float).reshape(-1, 3))
    # the chain inside the nodes: the skin node has the frame → the command leaves the
    # controller node (what the driver adds: its two Zenoh hops, board in and command out)
    inner = _span_ms(at, ("skin", "received"), ("controller", "sent"))
    print(f"{'path':34s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s} {'lost':>10s}")
    if base is not None:
        print(_row("in-process call (baseline)", base, "-"))
    print(_row(what, lat_ms, lost))
    print(_row("  in the nodes: skin in → cmd out", inner, "-"))
    if lost_at:
        print(f"lost periods at t = {_bursts(lost_at, 1.0 / a.rate)} …")
        print(f"  where: {_where_lost(at, lost_at)}")
    if probed is not None:
        print(_probe_report(probed, run.sent, lost_at, 1.0 / a.rate))
    if run.late:
        late = np.array(run.late) * 1e3
        print(
            f"driver's puts after their due time: median {np.median(late):.3f} ms, p99 "
            f"{np.percentile(late, 99):.3f}, max {late.max():.3f} ms"
        )
    _hops(at)
    for ln in run.lines:
        if any(w in ln for w in (" done at ", "real-time", "stopped: CPU", "] input /")):
            print(ln.strip())
    end = max(run.sent, default=0.0)
    stops = [ln.strip() for ln in run.lines if " stop at t=" in ln]
    stops = [ln for ln in stops if float(ln.split("t=")[1].split(":")[0]) < end]
    if stops:
        print(f"controller stops during the run: {len(stops)} (first: {stops[0]})")
        t_stop = float(stops[0].split("t=")[1].split(":")[0])
        after = sum(1 for t in lost_at if t >= t_stop)
        print(f"lost before the first stop: {len(lost_at) - after}, after it: {after}")
    med = float(np.median(lat_ms)) if lat_ms.size else float("inf")
    p99 = float(np.percentile(lat_ms, 99)) if lat_ms.size else float("inf")
    ok = med <= MEDIAN_MS and p99 <= P99_MS and not lost_at
    print(
        f"targets median ≤ {MEDIAN_MS} ms, p99 ≤ {P99_MS} ms, 0 lost: {'met' if ok else 'NOT met'}"
    )
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
