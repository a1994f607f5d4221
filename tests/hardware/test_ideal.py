"""``drive``'s loop on an in-process ideal robot (no simulator): its timing figures, and
the shadow's skin chain decoded before the robot's next cycle is awaited giving the very
contacts, faults and run of the chain decoded inside the cycle."""

from __future__ import annotations

import dataclasses
import gc
import math
import time

import numpy as np
import pytest

import safetouch
from safetouch.hardware.ideal import PacedRobot
from safetouch.hardware.timing import LoopClock


def test_the_loop_clock_counts_compute_busy_and_missed_cycles() -> None:
    clock = LoopClock(0.001)
    now = [0.0]
    clock.clock = lambda: now[0]
    for k, robot_t in enumerate((0.0, 0.001, 0.002, 0.005)):  # 0.005: two ticks missed
        if k:
            now[0] += 0.0003  # after the write: the shadow world, the skin chain
            clock.waiting()
            now[0] += 0.0004  # blocked in the read
        clock.read(robot_t)
        now[0] += 0.0002 * (k + 1)  # read → write
        clock.write()
    t = clock.timing()
    assert t.cycles == 4 and t.missed_cycles == 2 and t.robot_time_s == pytest.approx(0.005)
    assert t.compute_ms["max"] == pytest.approx(0.8) and t.compute_ms["p50"] == pytest.approx(0.5)
    # busy = compute + the work after the write, one per cycle that waited again
    assert t.busy_ms["p50"] == pytest.approx(0.7) and t.busy_ms["max"] == pytest.approx(0.9)
    mark = clock.mark()
    clock.read(0.010)  # braking cycles: forgotten again
    clock.write()
    clock.rewind(mark)
    assert clock.timing() == t
    clock.restart()
    assert clock.timing().cycles == 1 and math.isnan(clock.timing().compute_ms["p50"])


def test_the_paced_robot_ticks_at_its_period_and_counts_late_cycles() -> None:
    panda = safetouch.load_robot("panda")
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    period = 0.005
    arm = PacedRobot(panda, q0, period=period)
    s = arm.start()
    for k in range(6):
        if k == 3:
            time.sleep(4.5 * period)  # a slow cycle: three ticks go by unanswered
        arm.send(safetouch.control.JointCommand(s.t + period, s.q, np.zeros(7)))
        s = arm.read_state()
    t = arm.timing()
    # (≥: a loaded machine may oversleep a wait by a tick more; the count stays exact)
    assert t.missed_cycles >= 3 and s.t == pytest.approx(period * (7 + t.missed_cycles))
    assert t.period_ms["p50"] >= 0.95 * period * 1e3  # the ticks were waited for
    np.testing.assert_array_equal(s.q, q0)


def test_drive_decodes_the_shadows_skin_ahead_with_the_same_contacts() -> None:
    """panda-elbow with a pad fault injected mid-press, driven on an ideal robot as fast
    as the loop runs: the skin decoded before each wait (the default) and inside each
    cycle give the same recording; the scenario's checks pass; the loop's figures are
    filled in and the garbage collector is thawed again."""
    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.metrics import compute_metrics
    from safetouch.sim.scenario import load_scenario

    base = load_scenario("panda-elbow")
    panda = safetouch.load_robot("panda")
    rec = drive_scenario(base, PacedRobot(panda, base.start, None), robot=panda)
    m = compute_metrics(rec, base)
    assert m.elbow_travel_m is not None and m.elbow_travel_m >= 0.03 and not m.safety_stop
    hand_drift = float(np.linalg.norm(rec.hand - rec.hand[0], axis=1).max())
    assert hand_drift <= 0.001  # the hand holds (the reference path is the start here)

    fault = dataclasses.replace(base.skin, faults=((0.8, 0, "open:x"),))
    faulty = dataclasses.replace(base, skin=fault)
    runs = []
    for ahead in (True, False):
        arm = PacedRobot(panda, base.start, period=None)
        runs.append((drive_scenario(faulty, arm, robot=panda, skin_ahead=ahead), arm.timing()))
    (a, timing), (b, _) = runs
    assert a.skin_contacts.shape[0] > 100  # the person pressed
    for field in ("skin_contacts", "skin_force", "q", "q_cmd", "mode"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.events == b.events and any("pad 0" in e["reason"] for e in a.events), a.events
    # the reads: the last hold cycle's (the first period's start), the run's first state
    # and one more after each recorded cycle
    assert timing.cycles == len(a.t) + 2 and timing.missed_cycles == 0
    assert timing.compute_ms["p50"] <= timing.busy_ms["p50"]
    assert gc.get_freeze_count() == 0


_NOTHING_LOADS_IN_THE_LOOP = """
import sys
import safetouch
from safetouch import jit
from safetouch.hardware.ideal import PacedRobot
from safetouch.sim.drive import drive_scenario
from safetouch.sim.scenario import load_scenario


def loaded():
    signatures = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("safetouch.") and name.endswith("_kernels"):
            for attr, v in vars(mod).items():
                if isinstance(getattr(v, "overloads", None), dict):
                    signatures[f"{name}.{attr}"] = len(v.overloads)
    return sorted(jit._WARMED), signatures


marks = {}
restart = PacedRobot.restart_timing


def mark(self):
    marks["loop"] = loaded()
    restart(self)


PacedRobot.restart_timing = mark
scenario = load_scenario("panda-elbow")
panda = safetouch.load_robot("panda")
drive_scenario(scenario, PacedRobot(panda, scenario.start, None), robot=panda)
(warmed, before), (warmed_after, after) = marks["loop"], loaded()
print("new kernel modules:", sorted(set(warmed_after) - set(warmed)))
print("new signatures:", {k: v for k, v in after.items() if v != before.get(k, 0)})
"""


def test_no_kernel_loads_or_compiles_once_the_robots_loop_runs() -> None:
    """Every kernel a drive needs is loaded before its first robot cycle: from the timing
    restart at the scenario's start to the end of the run (the press, the recorder, the
    shadow's physics and person) no kernel module is warmed and no kernel gains a
    signature — a cache load there was a ~15 ms stall and a dozen missed robot cycles. In
    a fresh process, so that no earlier test has loaded them already."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _NOTHING_LOADS_IN_THE_LOOP],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    ).stdout
    assert "new kernel modules: []" in out and "new signatures: {}" in out, out
