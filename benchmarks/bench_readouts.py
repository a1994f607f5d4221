"""The two skin read-outs compared: 4-wire (TSC2046 scheme) and the paper's swept lower
layer (§2.1), on position and force accuracy over a grid of touches with noise, and on
what each costs (conversions per pad and frame, simulation time per frame).

    python benchmarks/bench_readouts.py [--quick] [--seed 1]

Each board (25 pads, part-to-part spread, 3 LSB noise per conversion, drift) is measured
twice: decoded with the nominal calibration (no per-pad fit) and with its own calibration
from the reference procedure (``simulate_reference_samples`` on the same board, as a lab
would do). Every pad is pressed at its own spot of a 5 × 5 grid of (u, v) ∈ [0.1, 0.9]²,
at each force in turn (ramp 20 frames, hold 60, the decoder's output averaged over the
last 20, release 80). Errors are in pad widths (u, v) and per cent of the force. Finishes
in about 20 s (``--quick``: fewer forces, about 10 s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.fitting import fit_calibration, simulate_reference_samples
from safetouch.skin.pad_model import N_CHANNELS
from safetouch.skin.paper_readout import (
    READOUTS,
    PaperSkin,
    calibration_electrical,
    make_skin,
    nominal_calibration,
)
from safetouch.skin.simulated_skin import SimulatedSkin
from safetouch.skin.touch import TouchDecoder

GRID = 5
PADS = GRID * GRID
FORCES = (0.5, 1.0, 3.0, 10.0, 30.0)
QUICK_FORCES = (0.5, 3.0, 30.0)


def measure(
    skin: SimulatedSkin, cal: SkinCalibration, forces: tuple[float, ...]
) -> dict[float, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per force: detected (P,), u, v, force (P,) as decoded (means over the hold's end)."""
    g = (np.arange(GRID) + 0.5) / GRID * 0.8 + 0.1
    u = np.repeat(g, GRID)
    v = np.tile(g, GRID)
    dec = TouchDecoder(cal)
    for _ in range(600):
        dec.update_arrays(skin.step(0.5, 0.5, 0.0))
    out = {}
    for f in forces:
        for k in range(20):
            dec.update_arrays(skin.step(u, v, f * (k + 1) / 20))
        acc = np.zeros((4, PADS))
        for k in range(60):
            r = dec.update_arrays(skin.step(u, v, f))
            if k >= 40:
                acc += np.stack([r.touched, r.u, r.v, r.force])
        for _ in range(80):
            dec.update_arrays(skin.step(u, v, 0.0))
        a = acc / 20
        out[f] = (a[0] > 0.99, a[1] - u, a[2] - v, a[3] / f - 1.0)
    return out


def per_frame_us(skin: SimulatedSkin, frames: int = 300) -> float:
    u = np.full(skin.pad_count, 0.4)
    t0 = time.perf_counter()
    for _ in range(frames):
        skin.step(u, u, 5.0)
    return (time.perf_counter() - t0) / frames * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    forces = QUICK_FORCES if args.quick else FORCES
    rows = []
    costs = {}
    for readout in READOUTS:
        for calibrated in (False, True):
            skin = make_skin(readout, PADS, seed=args.seed)
            if calibrated:
                cal = fit_calibration(
                    simulate_reference_samples(skin, positions=5, repeats=1),
                    calibration_electrical(readout),
                )
            else:
                cal = nominal_calibration(PADS, readout)
            res = measure(skin, cal, forces)
            for f, (det, du, dv, df) in res.items():
                rows.append(
                    (
                        readout,
                        "own" if calibrated else "nominal",
                        f,
                        det.mean(),
                        np.sqrt(np.mean(du[det] ** 2)) if det.any() else np.nan,
                        np.sqrt(np.mean(dv[det] ** 2)) if det.any() else np.nan,
                        np.median(np.abs(df[det])) * 100 if det.any() else np.nan,
                        np.max(np.abs(df[det])) * 100 if det.any() else np.nan,
                    )
                )
        costs[readout] = per_frame_us(make_skin(readout, 32, seed=0))
    print(f"{PADS} pads, grid {GRID}×{GRID} in [0.1, 0.9]², 3 LSB noise, seed {args.seed}\n")
    print(
        "| read-out | calibration | force (N) | detected | u RMSE | v RMSE "
        "| |ΔF|/F median | |ΔF|/F max |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for ro, cal_name, f, det, eu, ev, fmed, fmax in rows:
        print(
            f"| {ro} | {cal_name} | {f:g} | {det:.0%} | {eu:.4f} | {ev:.4f} "
            f"| {fmed:.1f} % | {fmax:.1f} % |"
        )
    sweep = PaperSkin(1).sweep
    print("\n| read-out | ADC conversions per pad and frame | simulated frame, 32 pads (µs) |")
    print("|---|---:|---:|")
    print(f"| four_wire | {N_CHANNELS} | {costs['four_wire']:.0f} |")
    print(f"| paper | {sweep.reads} (K = {sweep.levels}) | {costs['paper']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
