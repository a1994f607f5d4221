"""``safetouch up``: run a scenario live, as Zenoh nodes that ROS 2 sees (rmw_zenoh)."""

from __future__ import annotations

import argparse


def _up(args: argparse.Namespace) -> int:
    from safetouch.ros.live_session import run_live
    from safetouch.ros.nodes.base import NodeOptions

    options = NodeOptions.from_args(
        args,
        state_timeout_periods=args.timeout_periods,
        out=None if args.no_bag else args.out,
    )
    return run_live(options, listen=args.listen, connect=args.connect)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``up``."""
    from safetouch.ros.nodes.base import add_session_arguments

    p = sub.add_parser(
        "up",
        help="run a scenario live as separate processes over Zenoh (ROS 2 via rmw_zenoh)",
        description="Starts the skin, controller and sim nodes as processes that talk over "
        "Zenoh in rmw_zenoh's wire format, in real time. Joins the Zenoh router at "
        "tcp/127.0.0.1:7447 if one runs (rmw_zenohd), else starts one. Ctrl-C stops every "
        "node; the session also ends after the scenario's duration.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name or TOML file")
    p.add_argument(
        "--listen", metavar="ENDPOINT", help="where to find or start the router (tcp/HOST:PORT)"
    )
    p.add_argument(
        "--connect", metavar="ENDPOINT", help="join this (another machine's) router, start none"
    )
    p.add_argument("--out", default="out", help="output folder: OUT/SCENARIO/bag (default out)")
    p.add_argument("--no-bag", action="store_true", help="no recorder node, no bag")
    add_session_arguments(p)
    p.add_argument(
        "--timeout-periods",
        type=float,
        default=3.0,
        help="control periods of wall clock without a joint state or command before a "
        "protective stop (default 3; widen on a loaded machine)",
    )
    p.set_defaults(func=_up)
