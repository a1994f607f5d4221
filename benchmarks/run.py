"""Run every benchmark script in this folder (``make bench``).

Each ``bench_*.py`` is a standalone script that prints its own table comparing
safetouch with the library a user would pick instead, in one run, with ratios.
Extra arguments (e.g. ``--quick``) are passed on to every script.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    here = Path(__file__).parent
    scripts = sorted(here.glob("bench_*.py"))
    failed = []
    for script in scripts:
        print(f"\n=== {script.name} ===", flush=True)
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, str(script), *sys.argv[1:]])
        print(f"--- {script.name}: {time.perf_counter() - t0:.1f} s, exit {r.returncode}")
        if r.returncode:
            failed.append(script.name)
    if failed:
        print(f"\nbenchmarks that failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
