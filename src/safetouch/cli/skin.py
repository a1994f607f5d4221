"""``safetouch skin``: simulate a sensor board, monitor a board, fit a calibration.

::

    safetouch skin simulate --port /tmp/skin0            # a board on a pty, linked at PATH
    safetouch skin monitor  --port /tmp/skin0            # live table of pads and counters
    safetouch skin calibrate --simulate --out cal.json   # reference procedure on the sim
    safetouch skin calibrate --samples ref.csv --out cal.json
    safetouch skin simulate --readout paper --port /tmp/skin0   # the paper's read-out (§2.1)

``--readout four_wire|paper`` picks the board model (``safetouch.skin.paper_readout``,
docs/skin.md "The two read-outs"); the default is the 4-wire scheme. ``monitor`` and
``calibrate`` take it too: the nominal calibration, and the electrical values a fitted
calibration declares, are those of that read-out.

Also runnable as ``python -m safetouch.cli skin ...``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from safetouch.cli.command import Arg, Command, arg, seed
from safetouch.errors import SkinError
from safetouch.skin.calibration import (
    SkinCalibration,
    fit_calibration,
    read_samples_csv,
    simulate_reference_samples,
    write_samples_csv,
)
from safetouch.skin.cuff import SkinLayout
from safetouch.skin.pad_model import PadFault
from safetouch.skin.paper_readout import (
    DEFAULT_READOUT,
    READOUTS,
    calibration_electrical,
    make_skin,
    nominal_calibration,
)
from safetouch.skin.serial_link import SimulatedBoard, demo_script


def _layout(robot: str) -> SkinLayout:
    from safetouch.model import load_robot

    return SkinLayout.from_cuffs(load_robot(robot).description.cuffs)


def _parse_fault(text: str) -> tuple[float, int, PadFault]:
    """``T:PAD:KIND:TARGET`` → (t, pad, fault), e.g. ``3.5:4:open:x``."""
    parts = text.split(":")
    if len(parts) != 4:
        raise SkinError(f"--fault {text!r}: expected T:PAD:KIND:TARGET, e.g. 3.5:4:open:x")
    try:
        t, pad = float(parts[0]), int(parts[1])
    except ValueError as e:
        raise SkinError(f"--fault {text!r}: time and pad must be numbers") from e
    return t, pad, PadFault.parse(f"{parts[2]}:{parts[3]}")


# -- simulate ------------------------------------------------------------------------------
def cmd_simulate(args: argparse.Namespace) -> int:
    """Run a simulated board with a scripted touch pattern on a pty linked at --port."""
    layout = _layout(args.robot)
    p = layout.pad_count
    skin = make_skin(args.readout, p, rate_hz=args.rate, seed=args.seed)
    script = None if args.idle_only else demo_script(p, args.period, args.idle, args.peak)
    board = SimulatedBoard(skin, script, link=args.port)
    for text in args.fault or []:
        t, pad, fault = _parse_fault(text)
        board.schedule_fault(t, pad, fault)
    path = board.open()
    print(
        f"simulated board: {p} pads ({', '.join(c.name for c in layout.cuffs)}) at "
        f"{args.rate:g} Hz, {args.readout} read-out, on {board.port_name}, linked at {path}",
        flush=True,
    )
    board.start()
    try:
        end = time.monotonic() + args.seconds if args.seconds else None
        while end is None or time.monotonic() < end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        board.stop()
    print(f"frames written {board.frames_written}, dropped {board.frames_dropped}", flush=True)
    return 0


# -- monitor -------------------------------------------------------------------------------
def cmd_monitor(args: argparse.Namespace) -> int:
    """Show a live table of a board's pads and the link's counters."""
    from safetouch.report.skin_monitor import monitor

    layout = _layout(args.robot)
    p = layout.pad_count
    if args.calibration:
        cal = SkinCalibration.load(args.calibration)
    else:
        cal = nominal_calibration(p, args.readout, args.rate)
    if cal.pad_count != p:
        raise SkinError(f"calibration has {cal.pad_count} pads, robot {args.robot!r} has {p}")
    monitor(layout, cal, args.port, args.baud, args.rate, args.seconds, args.refresh)
    return 0


# -- calibrate -----------------------------------------------------------------------------
def cmd_calibrate(args: argparse.Namespace) -> int:
    """Fit a calibration from reference samples (CSV) or from the simulated board."""
    if bool(args.samples) == bool(args.simulate):
        raise SkinError("calibrate: give exactly one of --samples CSV or --simulate")
    if args.simulate:
        p = _layout(args.robot).pad_count
        skin = make_skin(args.readout, p, rate_hz=args.rate, seed=args.seed)
        samples = simulate_reference_samples(skin)
        if args.write_samples:
            write_samples_csv(samples, args.write_samples)
    else:
        samples = read_samples_csv(args.samples)
    cal = fit_calibration(samples, calibration_electrical(args.readout))
    cal.save(args.out)
    top = [float(pc.force_map.y[-1]) for pc in cal.pads]
    print(
        f"{args.readout} calibration of {cal.pad_count} pads from {len(samples)} reference "
        f"samples → {args.out}; foam hysteresis h = {cal.hysteresis:.3f}; force maps up to "
        f"{np.min(top):.1f}…{np.max(top):.1f} N"
    )
    return 0


# -- registration --------------------------------------------------------------------------
_BOARD = (
    arg("--robot", default="cora", help="robot whose cuffs the board covers"),
    arg("--rate", type=float, default=1000.0, help="frame rate (Hz)"),
    arg(
        "--readout",
        choices=READOUTS,
        default=DEFAULT_READOUT,
        help=f"the board's read-out scheme (default {DEFAULT_READOUT}; docs/skin.md)",
    ),
)


def _board_at(port: str) -> tuple[Arg, ...]:
    """The options of a board on a serial port: ``--port`` (required; ``port`` says what
    it names for the command) and :data:`_BOARD`'s."""
    return (arg("--port", required=True, help=port), *_BOARD)


_SECONDS = arg("--seconds", type=float, default=0.0, help="run time (0: until Ctrl-C)")

COMMANDS = (
    Command(
        "skin",
        help="artificial skin: simulate, monitor, calibrate",
        children=(
            Command(
                "simulate",
                help="a simulated board with a scripted touch pattern",
                arguments=(
                    *_board_at("path of the symlink to the board's pty"),
                    seed("the pads' variation and noise"),
                    _SECONDS,
                    arg("--period", type=float, default=2.0, help="seconds per pad in the pattern"),
                    arg("--idle", type=float, default=1.0, help="untouched seconds at the start"),
                    arg("--peak", type=float, default=12.0, help="peak force of the pattern (N)"),
                    arg("--idle-only", action="store_true", help="never touch (no pattern)"),
                    arg(
                        "--fault",
                        action="append",
                        metavar="T:PAD:KIND:TARGET",
                        help="inject e.g. 3:4:open:x",
                    ),
                ),
                run=cmd_simulate,
            ),
            Command(
                "monitor",
                help="live table of pads, touches, faults and counters",
                arguments=(
                    *_board_at("pyserial URL or device (e.g. /dev/ttyUSB0)"),
                    arg("--baud", type=int, default=2_000_000, help="baud rate of a real port"),
                    arg("--calibration", help="calibration file (default: nominal)"),
                    _SECONDS,
                    arg("--refresh", type=float, default=10.0, help="table refreshes per second"),
                ),
                run=cmd_monitor,
            ),
            Command(
                "calibrate",
                help="fit a calibration file from reference loads",
                arguments=(
                    arg("--out", required=True, help="calibration file to write (JSON)"),
                    arg("--samples", help="reference samples CSV (pad,u,v,force_n,branch,x,…,iy)"),
                    arg(
                        "--simulate",
                        action="store_true",
                        help="run the reference procedure on the sim",
                    ),
                    *_BOARD,
                    seed("the simulated board"),
                    arg("--write-samples", help="also write the simulated reference samples (CSV)"),
                ),
                run=cmd_calibrate,
            ),
        ),
    ),
)
