"""The sweep's per-task overhead against the work it carries (issue 14: < 5 %).

Runs the same short cases (the ``touches`` family, shortened to 1 s with no reach) on
the process pool with one worker, once one case per task and once batched, and compares
the sweep's wall time with the time the cases themselves took (each row's ``wall_s``).
The overhead (wall − Σ case time) / Σ case time includes the one worker's start-up
(a spawned interpreter importing safetouch and loading the kernels), which a long sweep
pays once per worker.

    .venv/bin/python benchmarks/bench_sweep.py [--quick] [--cases N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from safetouch.sweep.campaign import SweepOptions, run_sweep

OVERHEAD_TARGET = 0.05
"""Issue 14: the per-task overhead stays under 5 % of the work."""

FAMILY = """
name = "bench"
kind = "press"
duration = 1.0
[[setups]]
robot = "cora"
start = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]
start_spread = 0.1
[target]
share = 0.0
[person]
approach = [0.1, 0.2]
delay = [0.0, 0.1]
ramp = [0.05, 0.1]
hold = [0.2, 0.4]
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="4 cases instead of 16")
    ap.add_argument("--cases", type=int, default=None)
    args = ap.parse_args()
    n = args.cases or (4 if args.quick else 16)
    table = Table(title=f"sweep overhead, {n} cases of 1 s, 1 worker (target < 5 %)")
    for col in ("cases per task", "wall (s)", "Σ case time (s)", "overhead"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        family = Path(tmp) / "bench.toml"
        family.write_text(FAMILY)
        for size in (1, n):
            opts = SweepOptions(str(family), n, Path(tmp) / f"b{size}", batch_size=size)
            t0 = time.perf_counter()
            rows = run_sweep(opts)
            wall = time.perf_counter() - t0
            work = sum(r["wall_s"] for r in rows)
            share = (wall - work) / work
            mark = "[green]" if share < OVERHEAD_TARGET else "[red]"
            table.add_row(str(size), f"{wall:.2f}", f"{work:.2f}", f"{mark}{share:.1%}")
    Console().print(table)


if __name__ == "__main__":
    main()
