"""Real-time factor of the full simulation loop, without rendering (issues 6 and 14).

Physics (MuJoCo, the scenario's ``physics_dt``), the skin board's pad model, frame
encoding and decoding, touch decoding, the controller and the person — sim seconds per
wall second, target ≥ 20 on one core (issue 14). In the same run MuJoCo steps the same
world alone (same model, same number of substeps: the floor any loop on top of it has);
the loop's cost as a multiple of that, MuJoCo alone's factor / the loop's, has the target
≤ 8×. A second table splits the loop's wall time by stage (``Recording.wall_split_s``).
The process pins itself to one CPU core (Linux), as the target says "on one core". On a
loaded machine the wall clock counts other processes' time too: the table also gives
both factors by this process's CPU time, and the load average.

    .venv/bin/python benchmarks/bench_sim.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
from rich.console import Console
from rich.table import Table

import safetouch
from safetouch.sim import load_scenario, run_scenario
from safetouch.sim.world import build_world

RTF_TARGET = 20.0
"""Issue 14: the closed loop of one scenario at ≥ 20× real time on one core."""

RATIO_TARGET = 8.0
"""Issue 14: the loop costs at most 8× MuJoCo stepping the same world alone."""

STAGES = ("physics", "skin_board", "skin_host", "controller", "person_servo", "other")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    quick = ap.parse_args().quick
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    robot = safetouch.load_robot("cora")
    table = Table(title="simulation real-time factor (sim s / wall s)", title_justify="left")
    for col in (
        "scenario",
        "full loop",
        "MuJoCo alone",
        "loop cost / MuJoCo alone",
        "by CPU time: loop, ratio",
        "target",
    ):
        table.add_column(col)
    split = Table(title="where the wall time goes (µs per simulated ms)", title_justify="left")
    split.add_column("scenario")
    for stage in STAGES:
        split.add_column(stage.replace("_", " "))
    run_scenario(load_scenario("fig7"), robot=robot)  # warm-up: JIT, calibration
    for name in ("fig6", "fig8") if not quick else ("fig8",):
        sc = load_scenario(name)
        cpu0 = time.process_time()
        rec = run_scenario(sc, robot=robot)
        cpu_loop = time.process_time() - cpu0
        rtf = rec.duration_s / rec.wall_time_s
        world = build_world(robot, sc)
        d = mujoco.MjData(world.model)
        d.qpos[world.robot_qpos] = sc.start
        steps = round(sc.duration / sc.physics_dt)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        for _ in range(steps):
            mujoco.mj_step(world.model, d)
        rtf_mj = sc.duration / (time.perf_counter() - t0)
        cpu_mj = time.process_time() - cpu0
        ratio = rtf_mj / rtf
        ok = rtf >= RTF_TARGET and ratio <= RATIO_TARGET
        table.add_row(
            name,
            f"{rtf:.2f}×",
            f"{rtf_mj:.1f}×",
            f"{ratio:.1f}×",
            f"{rec.duration_s / cpu_loop:.2f}×, {cpu_loop / cpu_mj:.1f}×",
            f"{'PASS' if ok else 'FAIL'} (≥ {RTF_TARGET:g}×, ≤ {RATIO_TARGET:g}× MuJoCo)",
        )
        per_ms = 1e6 / (rec.duration_s * 1e3)
        split.add_row(name, *(f"{rec.wall_split_s[k] * per_ms:.0f}" for k in STAGES))
    console = Console(width=140)
    if hasattr(os, "getloadavg"):
        table.caption = f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    console.print(table)
    console.print(split)


if __name__ == "__main__":
    main()
