"""``safetouch drive``: run a scenario on a hardware robot and write its report."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from safetouch.cli.command import NO_BAG, Command, arg, out, seed
from safetouch.errors import ScenarioError


def _robot_spec(text: str) -> str:
    """``franka:HOST`` → HOST (argparse reports anything else as a usage error)."""
    kind, _, host = text.partition(":")
    if kind != "franka" or not host:
        raise argparse.ArgumentTypeError(
            f"expected franka:HOST (e.g. franka:172.16.0.2), got {text!r}"
        )
    return host


def _thresholds(text: str) -> list[float]:
    """``T1,…,T7`` → seven positive floats (N·m)."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 7 or not all(v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected 7 positive numbers T1,…,T7 (N·m), got {text!r}")
    return values


def _drive(args: argparse.Namespace) -> int:
    from safetouch.cli.run import _console
    from safetouch.hardware.franka import FrankaRobot, install_external_torque
    from safetouch.model.robot import load_robot
    from safetouch.report.files import write_report
    from safetouch.report.table import print_summary
    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.metrics import measure
    from safetouch.sim.runner import reference_run
    from safetouch.sim.scenario import load_scenario

    console = _console()
    host = args.robot
    scenario = load_scenario(args.scenario)
    robot = load_robot(scenario.robot)
    if robot.dof != 7:
        raise ScenarioError(
            scenario.source, "robot", f"{robot.name!r} has {robot.dof} joints; a Franka has 7"
        )
    reference = reference_run(scenario, args.seed, robot)  # simulated, as `safetouch run`
    franka = FrankaRobot(robot, host, realtime=not args.no_realtime)
    console.print(f"connecting to the Franka at [bold]{host}[/bold] …")
    franka.connect()
    try:
        rec = drive_scenario(
            scenario,
            franka,
            seed=args.seed,
            robot=robot,
            skin_port=args.skin,
            on_ready=lambda ctl: install_external_torque(ctl, franka),
            collision_thresholds=args.collision_thresholds,
        )
    except KeyboardInterrupt:
        console.print(
            "[yellow]stopped by Ctrl-C: the controller stopped, the robot braked[/yellow]"
        )
        return 130
    finally:
        franka.close()
    rec, metrics = measure(rec, scenario, reference)
    folder = Path(args.out) / scenario.name
    rec.save(folder)
    write_report(
        rec, metrics, folder, render=False, console=console, robot=robot, bag=not args.no_bag
    )
    timing = franka.timing()
    (folder / "loop.json").write_text(json.dumps(timing.as_dict(), indent=2) + "\n")
    print_summary(metrics, console)
    p, c = timing.period_ms, timing.compute_ms
    failed = ", ".join(k for k, ok in metrics.checks.items() if not ok)
    console.print(
        f"loop: {timing.cycles} cycles, period p50 {p['p50']:.2f} / p99 {p['p99']:.2f} / "
        f"max {p['max']:.2f} ms, ours p50 {c['p50']:.2f} / p99 {c['p99']:.2f} ms, "
        f"{timing.missed_cycles} missed; wrote [bold]{folder}[/bold]"
        + (f"; [red]checks failed:[/red] {failed}" if failed else "")
    )
    return 0


_HELP = "run a scenario on a robot (Franka through libfranka) and write its report"
_DESCRIPTION = (
    "The controller drives the robot at HOST; the scenario's person presses a shadow of it "
    "through the simulated skin chain (or --skin reads a real board). Writes the same report "
    "and bag as `safetouch run` into OUT/SCENARIO, plus loop.json (the 1 kHz loop's period "
    "percentiles, our compute share of each cycle, and missed cycles)."
)


COMMANDS = (
    Command(
        "drive",
        help=_HELP,
        description=_DESCRIPTION,
        arguments=(
            arg(
                "--robot",
                required=True,
                type=_robot_spec,
                metavar="franka:HOST",
                help="the robot, e.g. franka:172.16.0.2",
            ),
            arg("--scenario", required=True, metavar="NAME", help="scenario name or TOML file"),
            out(),
            arg("--skin", metavar="PORT", help="a real skin board's serial port"),
            seed("the simulated skin board"),
            arg(
                "--no-realtime",
                action="store_true",
                help="do not require a real-time kernel (a simulator such as franky-sim)",
            ),
            arg(
                "--collision-thresholds",
                type=_thresholds,
                metavar="T1,…,T7",
                help="per-joint thresholds (N·m) on the robot's external-torque estimate "
                "(tau_ext_hat_filtered) for the whole-arm collision stop; default: none "
                "(calibrate them on your arm, docs/hardware.md)",
            ),
            NO_BAG,
        ),
        run=_drive,
    ),
)
