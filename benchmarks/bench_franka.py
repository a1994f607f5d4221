"""The Franka's 1 kHz loop against franky-sim: safetouch's `drive` vs a bare libfranka loop.

franky-sim (``make franky``) speaks libfranka's protocol and ticks its MuJoCo Panda on
its own clock: each tick it reads the client's command, steps 1 ms of simulated time,
sends the next state and sleeps out the rest of 1 ms of wall time, if any is left. So
against it the wall-clock period is the simulator's tick; what the client controls is its
own share of each cycle, from ``readOnce`` returning to ``writeOnce``. This script
measures, in one run on the same simulator process:

1. **a bare pylibfranka loop** (what a user would write by hand: read, send zero joint
   velocities, nothing else) — the simulator's floor;
2. **`safetouch drive` of a scenario** (default ``panda-elbow``; the controller, the shadow
   world, the scripted person and the whole skin chain every cycle) — through
   :func:`~safetouch.sim.drive.drive_scenario`, timed by ``FrankaRobot.timing``;
3. **the same `drive` on an in-process ideal robot** ticking at 1 kHz
   (:class:`~safetouch.hardware.ideal.PacedRobot`): the very loop without a simulator
   sharing the cores, so our share is measured without its jitter.

It prints the period percentiles, the ratio of the two periods, and safetouch's own
share of a cycle — from the read to the write (the target: p99 ≤ 1 ms, a Panda's control
period; libfranka aborts the motion after missed deadlines) and all its work in a cycle
(read → the next wait: busy, which must stay below 1 ms too). ``--skin-in-cycle``
decodes the shadow's skin between read and write, as before ``SkinAhead``, for an A/B.

    .venv/bin/python benchmarks/bench_franka.py [--quick] [--scenario NAME] [--skin-in-cycle]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import safetouch
from safetouch.hardware.franka import FrankaRobot, install_external_torque
from safetouch.hardware.ideal import PacedRobot
from safetouch.hardware.timing import percentiles

ROOT = Path(__file__).resolve().parents[1]
FRANKY = ROOT / ".venv-franky" / "bin" / "franky-sim"
HOST = "127.61.62.63"  # franky-sim binds libfranka's fixed port 1337 on this address


def start_franky() -> subprocess.Popen[bytes]:
    """franky-sim on ``HOST``, once it listens (exits with a message if it cannot)."""
    exe = Path(os.environ.get("SAFETOUCH_FRANKY_SIM", FRANKY))
    if not exe.is_file():
        sys.exit(f"bench_franka: {exe} not found (make franky, or SAFETOUCH_FRANKY_SIM=PATH)")
    proc = subprocess.Popen(
        [str(exe), "-s", "mujoco", "--hostname", HOST],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    for _ in range(600):
        if proc.poll() is not None:
            sys.exit(f"bench_franka: franky-sim exited with {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex((HOST, 1337)) == 0:
                return proc
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    sys.exit("bench_franka: franky-sim did not listen within 60 s")


def bare_loop(cycles: int) -> dict[str, float]:
    """Period percentiles (ms) of a bare read/zero-velocity-write loop."""
    import pylibfranka as pf

    robot = pf.Robot(HOST, pf.RealtimeConfig.kIgnore)
    ctrl = robot.start_joint_velocity_control(pf.ControllerMode.JointImpedance)
    zero = pf.JointVelocities([0.0] * 7)
    walls = np.empty(cycles)
    for i in range(cycles):
        ctrl.readOnce()
        walls[i] = time.perf_counter()
        ctrl.writeOnce(zero)
    ctrl.readOnce()
    done = pf.JointVelocities([0.0] * 7)
    done.motion_finished = True
    ctrl.writeOnce(done)
    del ctrl, robot  # franky-sim serves one connection at a time
    return percentiles(np.diff(walls) * 1e3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="1000 bare cycles instead of 5000")
    ap.add_argument("--scenario", default="panda-elbow")
    ap.add_argument(
        "--skin-in-cycle", action="store_true", help="decode the skin between read and write"
    )
    args = ap.parse_args()
    ahead = not args.skin_in_cycle
    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    panda = safetouch.load_robot(scenario.robot)
    proc = start_franky()
    try:
        bare = bare_loop(1000 if args.quick else 5000)
        with FrankaRobot(panda, HOST, realtime=False) as franka:
            drive_scenario(
                scenario,
                franka,
                robot=panda,
                on_ready=lambda c: install_external_torque(c, franka),
                skin_ahead=ahead,
            )
            timing = franka.timing()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)
    ideal = PacedRobot(panda, scenario.start)
    drive_scenario(scenario, ideal, robot=panda, skin_ahead=ahead)
    alone = ideal.timing()

    table = Table(title=f"1 kHz loop against franky-sim ({args.scenario}), ms")
    for col in ("loop", "p50", "p90", "p99", "max", "target"):
        table.add_column(col, justify="left" if col in ("loop", "target") else "right")

    def row(name: str, p: dict[str, float], target: str = "") -> None:
        table.add_row(name, *(f"{p[k]:.2f}" for k in ("p50", "p90", "p99", "max")), target)

    row("bare libfranka loop: period", bare, "the simulator's tick")
    row("drive: period", timing.period_ms)
    ratio = {k: timing.period_ms[k] / bare[k] for k in bare}
    table.add_row("period, drive / bare", *(f"{ratio[k]:.2f}×" for k in bare), "")
    ok = timing.compute_ms["p99"] <= 1.0
    row(
        "drive: our share (read → write)",
        timing.compute_ms,
        ("met" if ok else "FAIL") + " (p99 ≤ 1 ms)",
    )
    row("drive: busy (read → next wait)", timing.busy_ms, "below 1 ms to keep up")
    table.add_row("drive: missed robot cycles", "", "", "", str(timing.missed_cycles), "")
    row("ideal robot at 1 kHz: our share", alone.compute_ms, "in-process, no simulator")
    row("ideal robot at 1 kHz: busy", alone.busy_ms)
    table.add_row("ideal robot: missed ticks", "", "", "", str(alone.missed_cycles), "")
    if hasattr(os, "getloadavg"):
        table.caption = (
            f"{timing.cycles} drive cycles; skin {'ahead' if ahead else 'in the cycle'}; "
            f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
        )
    Console().print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
