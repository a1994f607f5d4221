"""Control-cycle time of the haptic controller (issue 4).

Runs the 1 kHz cycle of ``HapticController`` against the ideal ``KinematicRobot`` with
both cuffs touched (a 6 N push on the upper arm, 8 N on the forearm) and a target,
for 10⁵ cycles (10⁴ with --quick), and prints median, p99 and max cycle time (wall
clock; and the thread's CPU time, which other processes on a loaded machine do not
inflate as much). The target
is p99 ≤ 500 µs on one core, the collision monitor's momentum observer included (issue
11): the kinematic robot's torque sensor reads what the nominal model needs for the
commanded motion under the skin's forces, τ = M q̈ + C q̇ + g − Σ J_cᵀ f (outside the
timed cycle; the controller's own model is off by ``collision.model_error`` as in the
simulation), so the observer runs every cycle. It also reports where the tail comes
from: the CPU median per touch phase and how many of the slowest 1 % of cycles had both
cuffs touched (guiding, the elbow drive and the skin's torque all run) or a garbage
collection. For comparison, the same cycle's two
closed-form parts that a user would otherwise run through a numerical solver: one rtb
``ik_LM`` call per cycle.

    .venv/bin/python benchmarks/bench_control.py [--quick] [--realtime [PRIORITY]]
    .venv/bin/python benchmarks/bench_control.py [--quick] --against OTHER/src

``--realtime`` times the cycle the way ``safetouch drive`` and the live nodes run it
once everything is built: the start-up heap frozen out of the cyclic collector's reach
(``freeze_heap``) and the process under ``SCHED_FIFO`` (so the tail is the cycle's own,
not the time slices other processes on the machine take; without the right to it the
normal scheduler, which the table says).

``--against OTHER/src`` compares this checkout's cycle with another's (e.g. a worktree of
the code before a change): two worker processes run the same scripted cycles in
alternating blocks of 100, the order swapped every block, and the table gives each
one's CPU median per touch phase and the ratio of the block pairs' medians (median and
quartiles). On the shared machine, whose speed drifts by ±50 % over minutes, runs one
after the other differ by more than most changes do; the block pairs see the same
machine, and their ratio resolves ~1 % (the same code against itself: 1.00 ± 0.02).
"""

from __future__ import annotations

import argparse
import gc
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import safetouch
from safetouch.control import HapticController, JointState, KinematicRobot
from safetouch.model.dynamics import RigidBodyDynamics
from safetouch.skin.cuff import SkinContact

Q0 = np.array([0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0])


def touch(robot: safetouch.Robot, q: np.ndarray, cuff_name: str, force: float) -> SkinContact:
    cuff = next(c for c in robot.description.cuffs if c.name == cuff_name)
    inward = -cuff.zero
    point = cuff.origin + 0.5 * cuff.length * cuff.axis + cuff.radius * cuff.zero
    return SkinContact(cuff.name, cuff.link, point, inward, force, 0, 0.0)


class TorqueSensing:
    """Joint torques for the kinematic robot: τ = M q̈ + C q̇ + g − Σ J_cᵀ f (N·m) with
    the nominal model, q̈ the commanded velocity's change per cycle, f the skin forces."""

    def __init__(self, robot: safetouch.Robot, kin: KinematicRobot, dt: float) -> None:
        self.robot, self.kin, self.dt = robot, kin, dt
        self.dyn = RigidBodyDynamics(robot)
        self.qd_prev = np.zeros(robot.dof)

    def read(self, contacts: list[SkinContact]) -> JointState:
        s = self.kin.read_state()
        qdd = (s.qd - self.qd_prev) / self.dt
        self.qd_prev = s.qd.copy()
        tau = self.dyn.mass_matrix(s.q) @ qdd + self.dyn.bias(s.q, s.qd)
        frames = self.robot.joint_frames(s.q)
        names = self.robot.link_names
        for c in contacts:
            i = names.index(c.link)
            tau -= self.dyn.point_jacobian(s.q, i, c.point).T @ c.in_base(frames[i]).force_vector
        return JointState(s.t, s.q, s.qd, tau)


class ScriptedRun:
    """The benchmark's scripted loop, a cycle at a time: CORA with a known sphere, the
    ideal kinematic robot with its torque sensor (so the observer runs), 200 untouched
    warm-up cycles, then touches that ramp on and off in phases (as a hand would), so
    guiding, self-motion and goal motion all run: 0.5 s both cuffs, 0.5 s upper arm
    only, 1 s none; each press ramps up and down over 0.1 s (a hand does not vanish in
    one cycle, and the observer's residual lags a step release by 1/K_O); the target
    switches every 3 s."""

    def __init__(self) -> None:
        robot = self.robot = safetouch.load_robot("cora")
        self.kin = KinematicRobot(robot, Q0)
        ctl = self.ctl = HapticController(
            robot, obstacles=[safetouch.Sphere([0.3, 0.3, 0.3], 0.05)]
        )
        ctl.reset(self.kin.read_state())
        T0 = robot.fk(Q0)
        self.goals = [T0[:3, 3] + d for d in ([0.08, -0.08, 0.04], [-0.05, 0.06, -0.03])]
        self.contacts = [
            touch(robot, Q0, "upper_arm_cuff", 6.0), touch(robot, Q0, "forearm_cuff", 8.0)
        ]  # fmt: skip
        self.sensor = TorqueSensing(robot, self.kin, ctl.dt)
        # Warm-up: JIT compilation of the IK kernels and caches.
        for k in range(200):
            self.kin.send(ctl.step(self.sensor.read([]), [], k * ctl.dt))
        self.k = 0
        self.t = 200 * ctl.dt

    def cycle(self) -> tuple[int, float, int]:
        """One scripted cycle: the controller's step's thread CPU time (ns) and wall
        time (s), and the touch phase (0 both cuffs, 1 upper arm, 2–3 none)."""
        ctl, k, t = self.ctl, self.k, self.t
        if k % 3000 == 0:
            ctl.set_target(self.goals[(k // 3000) % 2])
        phase = (k // 500) % 4
        ramp = min(1.0, (k % 500) / 100.0, (500 - k % 500) / 100.0)
        skin = [
            SkinContact(c.cuff, c.link, c.point, c.normal, c.force * ramp, c.pad, t)
            for c in (self.contacts if phase == 0 else self.contacts[:1] if phase == 1 else [])
        ]
        s = self.sensor.read(skin)
        c0 = time.thread_time_ns()
        t0 = time.perf_counter()
        cmd = ctl.step(s, skin, t)
        wall = time.perf_counter() - t0
        cpu = time.thread_time_ns() - c0
        self.kin.send(cmd)
        self.k += 1
        self.t += ctl.dt
        return cpu, wall, phase


def worker() -> None:
    """``--worker``: the scripted run in blocks, for ``--against`` (reads a block size
    per line on stdin, writes each block's CPU times (ns) and phases, then the safety
    events so far)."""
    run = ScriptedRun()
    print("ready", flush=True)
    for line in sys.stdin:
        out = [run.cycle() for _ in range(int(line))]
        cpu = " ".join(str(c) for c, _, _ in out)
        phase = " ".join(str(p) for _, _, p in out)
        print(f"{cpu};{phase};{len(run.ctl.events)}", flush=True)


def paired(other: str, n: int, block: int = 100) -> None:
    """``--against OTHER_SRC``: this checkout's cycle and another's (its ``src``), in two
    worker processes that run the same scripted cycles in alternating blocks (the order
    swapped every block), so both see the same machine: on the shared, drifting machine
    the ratio of each block pair is far steadier than runs one after the other."""
    here = str(Path(safetouch.__file__).resolve().parents[1])
    trees = {"this": here, "other": str(Path(other).resolve())}
    procs = {}
    for name, src in trees.items():
        env = dict(os.environ, PYTHONPATH=src)
        procs[name] = subprocess.Popen(
            [sys.executable, __file__, "--worker"], env=env, text=True,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        )  # fmt: skip
    for p in procs.values():
        assert p.stdin is not None and p.stdout is not None
        if p.stdout.readline().strip() != "ready":
            raise SystemExit("a worker failed to start")
    cpu: dict[str, list[np.ndarray]] = {"this": [], "other": []}
    phases: list[np.ndarray] = []
    events = {"this": "0", "other": "0"}
    for b in range(n // block):
        for name in ("other", "this") if b % 2 == 0 else ("this", "other"):
            p = procs[name]
            assert p.stdin is not None and p.stdout is not None
            p.stdin.write(f"{block}\n")
            p.stdin.flush()
            c, ph, events[name] = p.stdout.readline().split(";")
            cpu[name].append(np.array(c.split(), dtype=float) * 1e-3)
            if name == "this":
                phases.append(np.array(ph.split(), dtype=int))
    for p in procs.values():
        assert p.stdin is not None
        p.stdin.close()
        p.wait()
    a, b_ = np.concatenate(cpu["other"]), np.concatenate(cpu["this"])
    ph = np.concatenate(phases)
    ratio = np.median(np.array(cpu["this"]), axis=1) / np.median(np.array(cpu["other"]), axis=1)
    table = Table(
        title=f"control cycle CPU, {n} cycles in blocks of {block}, this vs {other}",
        title_justify="left",
    )
    for col in ("quantity", "other", "this", "this / other"):
        table.add_column(col)
    for label, m in (
        ("CPU median, all cycles", np.ones(len(ph), dtype=bool)),
        ("CPU median, both cuffs", ph == 0),
        ("CPU median, upper arm", ph == 1),
        ("CPU median, untouched", ph >= 2),
    ):
        x, y = float(np.median(a[m])), float(np.median(b_[m]))
        table.add_row(label, f"{x:.1f} µs", f"{y:.1f} µs", f"{y / x:.3f}")
    q1, q2, q3 = np.percentile(ratio, [25, 50, 75])
    table.add_row("block medians: ratio of each pair", "", "", f"{q2:.3f} ({q1:.3f}–{q3:.3f})")
    table.add_row("safety events", events["other"].strip(), events["this"].strip(), "")
    Console(width=120).print(table)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--against", metavar="OTHER_SRC", help="paired A/B with another checkout's src")
    ap.add_argument(
        "--realtime",
        nargs="?",
        type=int,
        const=50,
        metavar="PRIORITY",
        help="time the cycle as `safetouch drive` and the live nodes run it: the start-up "
        "heap frozen out of the collector's reach and SCHED_FIFO at PRIORITY (default 50)",
    )
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    n = 10_000 if args.quick else 100_000
    if args.worker:
        return worker()
    if args.against:
        return paired(args.against, n)
    run = ScriptedRun()
    ctl, robot = run.ctl, run.robot
    scheduling = "normal scheduler, collector as Python starts it"
    if args.realtime is not None:  # what the deployments do once everything is built
        from safetouch.ros.nodes.base import freeze_heap, set_realtime

        freeze_heap()
        scheduling = f"heap frozen; {set_realtime(args.realtime)}"
    times = np.empty(n)
    cpu = np.empty(n)
    phases = np.empty(n, dtype=int)
    collected = np.zeros(n, dtype=bool)
    gcs: list[int] = []  # garbage collections so far (where the tail may come from)
    gc.callbacks.append(lambda phase, info: gcs.append(1) if phase == "start" else None)
    for k in range(n):
        g0 = len(gcs)
        cpu[k], times[k], phases[k] = run.cycle()
        collected[k] = len(gcs) > g0
    us = times * 1e6
    # What a numerical IK per cycle would cost instead of the closed form.
    import tempfile

    ets = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            import roboticstoolbox as rtb
        except ImportError:  # the comparison is optional; the cycle time is the figure
            rtb = None
        if rtb is not None:
            with tempfile.TemporaryDirectory() as tmp:
                urdf = Path(tmp) / "cora.urdf"
                urdf.write_text(robot.urdf())
                ets = rtb.Robot.URDF(str(urdf)).ets()
    # One cycle's IK: the next pose 1 mm and 1 mrad of arm angle from the current one,
    # warm-started from the current configuration (the best case for ik_LM).
    rng = np.random.default_rng(0)
    lm, ik = [], []
    for q_now in robot.random_configuration(rng, 300) * 0.6:
        T = robot.fk(q_now)
        T[:3, 3] += 1e-3 * rng.normal(size=3) / np.sqrt(3)
        a = float(robot.arm_angle(q_now)) + 1e-3
        t0 = time.perf_counter()
        try:
            robot.ik(T, a, prefix=q_now[:1], near=q_now)
        except safetouch.SafetouchError:
            continue
        ik.append(time.perf_counter() - t0)
        if ets is not None:
            t0 = time.perf_counter()
            ets.ik_LM(T, q0=q_now)
            lm.append(time.perf_counter() - t0)
    table = Table(
        title=f"control cycle, cora, {n} cycles, both cuffs touched", title_justify="left"
    )
    for col in ("quantity", "value", "target"):
        table.add_column(col)
    p99 = float(np.percentile(us, 99))
    table.add_row("median cycle", f"{np.median(us):.1f} µs", "")
    table.add_row(
        "p99 cycle", f"{p99:.1f} µs", "PASS (≤ 500 µs)" if p99 <= 500 else "FAIL (≤ 500 µs)"
    )
    table.add_row("max cycle", f"{us.max():.1f} µs", "")
    cpu_us = cpu * 1e-3
    table.add_row(
        "CPU time per cycle: median, p99",
        f"{np.median(cpu_us):.1f} µs, {np.percentile(cpu_us, 99):.1f} µs",
        f"load {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "",
    )
    # Where the tail comes from: the touch phases and the garbage collector.
    by_phase = [np.median(cpu_us[m]) for m in (phases == 0, phases == 1, phases >= 2)]
    table.add_row(
        "CPU median: both cuffs, upper arm, untouched",
        ", ".join(f"{v:.0f} µs" for v in by_phase),
        "",
    )
    top = cpu_us >= np.percentile(cpu_us, 99)
    table.add_row(
        "slowest 1 % (CPU): both cuffs touched, with a GC",
        f"{int((top & (phases == 0)).sum())} of {int(top.sum())}, {int((top & collected).sum())}",
        f"GC in {int(collected.sum())} cycles in all",
    )
    table.add_row("cycles over 1 ms", f"{int((us > 1000).sum())}", "")
    table.add_row("scheduling", scheduling, "")
    table.add_row("safety events", f"{len(ctl.events)}", "")
    observing = ctl.collision.residual is not None
    table.add_row("momentum observer in the cycle", "yes" if observing else "no", "")
    table.add_row(
        "IK of one cycle, closed form (near=), median", f"{np.median(ik) * 1e6:.1f} µs", ""
    )
    if lm:
        table.add_row(
            "the same with rtb ik_LM, warm-started, median",
            f"{np.median(lm) * 1e6:.1f} µs",
            f"{np.median(lm) / np.median(ik):.1f}× the closed form",
        )
    else:
        table.add_row("the same with rtb ik_LM", "roboticstoolbox not installed", "")
    console = Console(width=120)
    console.print(table)
    for e in ctl.events:
        console.print(f"  event at {e.t:.3f} s: {e.kind}: {e.reason}")


if __name__ == "__main__":
    main()
