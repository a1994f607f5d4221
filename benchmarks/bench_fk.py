"""Forward kinematics: safetouch vs pinocchio vs roboticstoolbox-python (issue 2).

All three load the same URDF, exported by safetouch. Prints time per call for one
configuration and per configuration for a batch of 10⁴, with ratios and the issue's
targets: batched throughput ≥ 5× pinocchio called in a Python loop, and a single call
at most 10× pinocchio's time.

    .venv/bin/python benchmarks/bench_fk.py [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
from rich.console import Console
from rich.table import Table

import safetouch


def per_call(f: Callable[[], object], min_time: float) -> float:
    """Seconds per call of f: the best of 7 rounds of about min_time/7 each.

    The minimum is the least noisy estimate on a shared machine (other processes only
    ever add time); every library is measured the same way in the same run.
    """
    f()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        dt = time.perf_counter() - t0
        if dt > min_time / 7:
            break
        n *= 2
    rounds = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        rounds.append((time.perf_counter() - t0) / n)
    return min(rounds)


def bench_robot(name: str, batch: int, min_time: float) -> list[tuple[str, str, float]]:
    robot = safetouch.load_robot(name)
    rng = np.random.default_rng(0)
    q = robot.random_configuration(rng)
    Q = robot.random_configuration(rng, batch)
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / f"{name}.urdf"
        urdf.write_text(robot.urdf())
        model = pin.buildModelFromUrdf(str(urdf))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb

            rtb_robot = rtb.Robot.URDF(str(urdf))
    data = model.createData()
    tool = model.getFrameId(robot.description.tool_name)
    ets = rtb_robot.ets()

    def pin_fk(x: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, x)
        pin.updateFramePlacements(model, data)
        return data.oMf[tool].homogeneous

    # Same answer from all three before timing anything.
    assert np.abs(pin_fk(q) - robot.fk(q)).max() < 1e-12
    assert np.abs(ets.fkine(q).A - robot.fk(q)).max() < 1e-12

    def pin_loop() -> None:
        for x in Q:
            pin_fk(x)

    def pin_frames_loop() -> None:
        for x in Q:
            pin.forwardKinematics(model, data, x)

    rows = [
        ("single FK (tool)", "safetouch", per_call(lambda: robot.fk(q), min_time)),
        ("single FK (tool)", "pinocchio", per_call(lambda: pin_fk(q), min_time)),
        ("single FK (tool)", "rtb ets.fkine", per_call(lambda: ets.fkine(q), min_time)),
        ("single joint frames", "safetouch", per_call(lambda: robot.joint_frames(q), min_time)),
        ("single Jacobian", "safetouch", per_call(lambda: robot.jacobian(q), min_time)),
        (
            "single Jacobian",
            "pinocchio",
            per_call(lambda: pin.computeFrameJacobian(model, data, q, tool), min_time),
        ),
        (f"batch {batch} FK, per q", "safetouch", per_call(lambda: robot.fk(Q), min_time) / batch),
        (f"batch {batch} FK, per q", "pinocchio loop", per_call(pin_loop, min_time) / batch),
        (
            f"batch {batch} FK, per q",
            "rtb ets.fkine",
            per_call(lambda: ets.fkine(Q), min_time) / batch,
        ),
        (
            f"batch {batch} frames, per q",
            "safetouch",
            per_call(lambda: robot.joint_frames(Q), min_time) / batch,
        ),
        (
            f"batch {batch} frames, per q",
            "pinocchio loop",
            per_call(pin_frames_loop, min_time) / batch,
        ),
    ]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shorter timing rounds")
    args = ap.parse_args()
    min_time = 0.3 if args.quick else 1.5
    console = Console(width=120)
    for name in ("cora", "iiwa14"):
        rows = bench_robot(name, 10_000, min_time)
        t = Table(title=f"forward kinematics, {name} (same URDF)", title_justify="left")
        for col in ("what", "library", "time", "vs pinocchio", "target"):
            t.add_column(col, justify="left" if col in ("what", "library") else "right")
        ref = {what: dt for what, lib, dt in rows if lib.startswith("pinocchio")}
        for what, lib, dt in rows:
            ratio = ""
            target = ""
            if what in ref and not lib.startswith("pinocchio"):
                r = ref[what] / dt
                ratio = f"{r:.2f}× faster" if r >= 1 else f"{1 / r:.2f}× slower"
                if lib == "safetouch" and what.startswith("single FK"):
                    target = "PASS (≤10× slower)" if 1 / r <= 10 else "FAIL (≤10× slower)"
                if lib == "safetouch" and "FK, per q" in what:
                    target = "PASS (≥5× faster)" if r >= 5 else "FAIL (≥5× faster)"
            t.add_row(what, lib, f"{dt * 1e6:.3f} µs", ratio, target)
        console.print(t)


if __name__ == "__main__":
    main()
