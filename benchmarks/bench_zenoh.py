"""Live-node benchmark: skin frame in → joint command out across processes over Zenoh,
against the same chain as a plain in-process call.

    python benchmarks/bench_zenoh.py [--quick] [--seconds S] [--rate HZ] [--mode peer]

This process plays the robot and its skin board at ``--rate`` (500 Hz): each period it
publishes the board's bytes (two 1 kHz frames of the simulated board) on ``/skin/board``
and the joint state on ``/joint_states``, in rmw_zenoh's wire format, to a skin node and
a controller node (``python -m safetouch.ros.nodes``, real child processes) through a
Zenoh router in this process (``--mode peer``: the sessions are peers the router
introduces, and the samples go directly between them). The latency of a period is the
time from publishing its board bytes to receiving the ``/joint_command`` stamped with
its state; a period whose command never arrives is lost. The baseline does the same
work as one in-process call per period: frame decoding, touch decoding, contacts,
``HapticController.step``.

Targets (issue 12): median ≤ 1 ms, p99 ≤ 5 ms at 500 Hz, 0 lost in 60 s (``--quick``:
5 s). On a shared 2-core machine the figures depend on the load: the table prints it.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from safetouch.control import HapticController
from safetouch.control.types import JointCommand, JointState, SkinInput
from safetouch.model.robot import load_robot
from safetouch.ros import cdr, rmw_zenoh
from safetouch.ros.live_session import start_node, stop_nodes
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import NodeOptions
from safetouch.ros.nodes.skin_node import SkinHost
from safetouch.sim.runner import controller_config
from safetouch.sim.scenario import load_scenario
from safetouch.skin import SimulatedSkin, SkinLayout, encode_frame

SCENARIO = "fig6"
MEDIAN_MS, P99_MS = 1.0, 5.0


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


def _live(
    seconds: float, rate: float, mode: str = "client"
) -> tuple[np.ndarray, int, list[float], list[str]]:
    """Latencies (s) of the received periods, the periods sent, the stamps (s) of those
    lost, and the nodes' lines."""
    sc = load_scenario(SCENARIO)
    robot = load_robot(sc.robot)
    endpoint = _free_endpoint()
    router = rmw_zenoh.start_router(endpoint)
    opts = NodeOptions(SCENARIO, connect=(endpoint,), rate=rate, mode=mode)
    procs = {
        k: start_node(k, opts, stdout=subprocess.PIPE, env=dict(os.environ))
        for k in ("skin", "controller")
    }
    lines: list[str] = []
    for p in procs.values():
        threading.Thread(target=lambda p=p: lines.extend(p.stdout), daemon=True).start()
    session = rmw_zenoh.open_session([endpoint], mode)
    node = rmw_zenoh.Node(session, "bench_robot")
    arrived: dict[float, float] = {}
    latest: list[JointCommand | None] = [None]

    def on_cmd(cdr: bytes, _att: object) -> None:
        now = time.perf_counter()
        cmd = wire.command_of(cdr)
        arrived.setdefault(round(cmd.t, 6), now)
        latest[0] = cmd

    skin_at: dict[float, float] = {}  # the skin node's contacts, by board stamp

    def on_skin(data: bytes, _att: object) -> None:
        now = time.perf_counter()
        skin_at.setdefault(round(cdr.read_float64_multi_array(data)[2][0], 6), now)

    hj = wire.type_hash(wire.JOINT_STATE)
    node.subscription(wire.COMMAND_TOPIC, wire.JOINT_STATE, hj, on_cmd)
    hf = wire.type_hash(wire.FLOAT64_ARRAY)
    node.subscription(wire.CONTACTS_TOPIC, wire.FLOAT64_ARRAY, hf, on_skin)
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
    steps = max(1, round(1.0 / rate / sc.physics_dt))
    board = _Board(SkinLayout.from_cuffs(robot.description.cuffs).pad_count, steps, sc.physics_dt)
    names = list(robot.joint_names)
    q = np.asarray(sc.start, float)
    qd = np.zeros(robot.dof)
    dt = steps * sc.physics_dt
    periods = round(seconds / dt)
    # the board's bytes do not depend on the arm: made before the clock starts, so that
    # this process's own work in a period is only the joint state and two puts
    boards = [wire.board_cdr(board.period(k * dt)) for k in range(periods)]
    sent: dict[float, float] = {}
    wall0 = time.perf_counter()
    for k in range(periods):
        t = k * dt
        js = wire.joint_state_cdr(t, names, q, qd)
        sent[round(t, 6)] = time.perf_counter()
        board_pub.put(boards[k])
        state_pub.put(js)
        cmd = latest[0]
        if cmd is not None:
            q, qd = cmd.q, cmd.qd
        lag = wall0 + (k + 1) * dt - time.perf_counter()
        if lag > 0:
            time.sleep(lag)
    time.sleep(0.2)
    lat = np.array([arrived[t] - s for t, s in sent.items() if t in arrived])
    skin = [skin_at[t] - s for t, s in sent.items() if t in skin_at]
    if skin:
        print(
            f"of which board → the skin node's contacts here: median {np.median(skin) * 1e3:.3f} ms"
        )
    lost = [t for t in sent if t not in arrived]
    node.close()
    session.close()
    stop_nodes(procs)
    router.close()
    return lat, periods, lost, lines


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
    a = ap.parse_args()
    seconds = a.seconds or (5.0 if a.quick else 60.0)
    load = os.getloadavg()[0]
    base = _baseline(min(2000, round(seconds * a.rate)), a.rate) * 1e3
    lat, periods, lost_at, lines = _live(seconds, a.rate, a.mode)
    lost = len(lost_at)
    lat_ms = lat * 1e3
    print(
        f"skin frame in → joint command out, {a.rate:g} Hz, {seconds:g} s, {a.mode} sessions, "
        f"load {load:.1f} (at the end {os.getloadavg()[0]:.1f})"
    )
    print(f"{'path':34s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s} {'lost':>8s}")
    print(
        f"{'in-process call (baseline)':34s} {np.median(base):10.3f} "
        f"{np.percentile(base, 99):8.3f} {base.max():8.3f} {'-':>8s}"
    )
    if lat_ms.size:
        med, p99 = float(np.median(lat_ms)), float(np.percentile(lat_ms, 99))
        print(
            f"{'Zenoh: skin node + controller node':34s} {med:10.3f} {p99:8.3f} "
            f"{lat_ms.max():8.3f} {lost:>4d}/{periods}"
        )
        print(f"ratio live / in-process (median): {med / float(np.median(base)):.1f}×")
    else:
        med = p99 = float("inf")
        print("no command arrived")
    stops = [ln.strip() for ln in lines if " stop at " in ln]
    if stops:
        print(f"controller stops during the run: {len(stops)} (first: {stops[0]})")
        t_stop = float(stops[0].split("t=")[1].split(":")[0])
        after = sum(1 for t in lost_at if t >= t_stop)
        print(f"lost before the first stop: {lost - after}, after it: {after}")
    ok = med <= MEDIAN_MS and p99 <= P99_MS and lost == 0
    print(
        f"targets median ≤ {MEDIAN_MS} ms, p99 ≤ {P99_MS} ms, 0 lost: {'met' if ok else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
