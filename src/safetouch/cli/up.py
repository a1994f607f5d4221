"""``safetouch up``: run a scenario live, as Zenoh nodes that ROS 2 sees (rmw_zenoh)."""

from __future__ import annotations

import argparse

from safetouch.cli.command import Command, arg, out


def _up(args: argparse.Namespace) -> int:
    from safetouch.ros.live_session import run_live
    from safetouch.ros.nodes.base import NodeOptions

    options = NodeOptions.from_args(
        args,
        state_timeout_periods=args.timeout_periods,
        out=None if args.no_bag else args.out,
    )
    return run_live(options, listen=args.listen, connect=args.connect)


def _session_arguments(parser: argparse.ArgumentParser) -> None:
    from safetouch.ros.nodes.base import add_session_arguments

    add_session_arguments(parser)


COMMANDS = (
    Command(
        "up",
        help="run a scenario live as separate processes over Zenoh (ROS 2 via rmw_zenoh)",
        description="Starts the skin, controller and sim nodes as processes that talk over "
        "Zenoh in rmw_zenoh's wire format, in real time. Joins the Zenoh router at "
        "tcp/127.0.0.1:7447 if one runs (rmw_zenohd), else starts one. Ctrl-C stops every "
        "node; the session also ends after the scenario's duration.",
        arguments=(
            arg("scenario", metavar="SCENARIO", help="scenario name or TOML file"),
            arg(
                "--listen",
                metavar="ENDPOINT",
                help="where to find or start the router (tcp/HOST:PORT)",
            ),
            arg(
                "--connect",
                metavar="ENDPOINT",
                help="join this (another machine's) router, start none",
            ),
            out(what="output folder: OUT/SCENARIO/bag"),
            arg("--no-bag", action="store_true", help="no recorder node, no bag"),
            arg(
                "--timeout-periods",
                type=float,
                default=3.0,
                help="control periods of wall clock without a joint state or command before a "
                "protective stop (default 3; widen on a loaded machine)",
            ),
        ),
        configure=_session_arguments,
        run=_up,
    ),
)
