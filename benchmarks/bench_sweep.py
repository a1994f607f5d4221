"""The sweep's per-task overhead against the work it carries (issue 14: < 5 %).

On the process pool (one spawned worker): the worker's start-up (time to the first
result of an empty task: an interpreter importing safetouch), the round trip of an empty
task (submit, pickle, run, return: the per-task overhead), and the time of a real case
(the ``touches`` set-up, shortened to 1 s with no reach). The overhead share is the
round trip over the work of a task, ``B`` cases; the start-up, paid once per worker,
is shown over a 1000-case sweep's share of one worker.

    .venv/bin/python benchmarks/bench_sweep.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from safetouch.sweep.backends import ProcessBackend, batches, run_batch
from safetouch.sweep.campaign import SweepOptions, write_cases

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
    ap.add_argument("--quick", action="store_true", help="3 cases and 10 empty tasks")
    quick = ap.parse_args().quick
    n_cases, n_empty = (3, 10) if quick else (8, 40)
    with tempfile.TemporaryDirectory() as tmp:
        family = Path(tmp) / "bench.toml"
        family.write_text(FAMILY)
        paths = [str(p) for p in write_cases(SweepOptions(str(family), n_cases + 1, Path(tmp)))]
        pool = ProcessBackend(1)._pool(1)
        try:
            t0 = time.perf_counter()
            pool.submit(run_batch, [], None).result()
            startup = time.perf_counter() - t0
            pool.submit(run_batch, paths[:1], None).result()  # the worker's first case
            trips = []
            for _ in range(n_empty):
                t0 = time.perf_counter()
                pool.submit(run_batch, [], None).result()
                trips.append(time.perf_counter() - t0)
            cases = []
            for p in paths[1:]:
                t0 = time.perf_counter()
                pool.submit(run_batch, [p], None).result()
                cases.append(time.perf_counter() - t0)
        finally:
            pool.shutdown()
    trip, case = statistics.median(trips), statistics.median(cases)
    console = Console()
    console.print(
        f"worker start-up {startup:.2f} s; empty task round trip {trip * 1e3:.2f} ms "
        f"(median of {n_empty}); a 1 s case {case:.2f} s (median of {n_cases})"
    )
    table = Table(title="per-task overhead / work of the task (target < 5 %)")
    for col in ("cases per task", "overhead", "start-up over 1000 cases / worker"):
        table.add_column(col, justify="right")
    auto = {w: len(batches(["x"] * 1000, w)[0]) for w in (1, 2)}
    for size, label in ((1, "1"), (auto[1], f"{auto[1]} (auto, 1000 cases)")):
        share = trip / (size * case)
        mark = "[green]" if share < OVERHEAD_TARGET else "[red]"
        table.add_row(label, f"{mark}{share:.2%}", f"{startup / (1000 * case):.2%}")
    console.print(table)


if __name__ == "__main__":
    main()
