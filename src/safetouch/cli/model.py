"""``safetouch model`` and ``safetouch demo``: describe a robot, export it, draw it."""

from __future__ import annotations

import argparse
from pathlib import Path

from safetouch.cli.command import Command, arg, out


def _model(args: argparse.Namespace) -> int:
    from safetouch.model.robot import load_robot
    from safetouch.report.model_report import model_console, run_model

    run_model(load_robot(args.robot), model_console(), args.urdf, args.mjcf, args.png)
    return 0


def _demo(args: argparse.Namespace) -> int:
    from safetouch.model.robot import load_robot
    from safetouch.report.model_report import model_console, run_model

    out = Path(args.out)
    run_model(
        load_robot("cora"), model_console(), out / "cora.urdf", out / "cora.xml", out / "cora.png"
    )
    return 0


def _model_description() -> str:
    from safetouch.model.robot import available_robots

    return f"Shipped robots: {', '.join(available_robots())}; or a path to a TOML file."


COMMANDS = (
    Command(
        "model",
        help="print a robot's joints and segments; export URDF/MJCF; draw it",
        description=_model_description,
        arguments=(
            arg("robot", metavar="NAME", help="robot name or path to a robot TOML file"),
            arg("--urdf", type=Path, help="write the URDF here"),
            arg("--mjcf", type=Path, help="write the MJCF here"),
            arg("--png", type=Path, help="save a picture (reference and bent pose) here"),
        ),
        run=_model,
    ),
    Command(
        "demo",
        help="the main job: CORA's model, exports and picture in OUT",
        arguments=(out(what="output directory"),),
        run=_demo,
    ),
)
