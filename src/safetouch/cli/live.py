"""``safetouch live``: the simulation in real time, in a browser (viser)."""

from __future__ import annotations

import argparse

from safetouch.cli.command import Command, arg, out, seed


def _live(args: argparse.Namespace) -> int:
    from safetouch.live.app import serve

    serve(args.scenario, port=args.port, host=args.host, seed=args.seed, out=args.out)
    return 0


COMMANDS = (
    Command(
        "live",
        help="push the robot in a browser: the simulation in real time (viser app)",
        description="Runs the scenario's world and controller at wall-clock pace and serves "
        "it at http://HOST:PORT: drag a cuff to press it, drag the target's gizmo to move "
        "the goal.",
        arguments=(
            arg(
                "scenario",
                nargs="?",
                default="fig6",
                metavar="SCENARIO",
                help="scenario name or TOML file (default: fig6)",
            ),
            arg("--port", type=int, default=8080, help="port to serve on (default: 8080)"),
            arg("--host", default="127.0.0.1", help="address to serve on (default: 127.0.0.1)"),
            seed("the skin board's noise"),
            out("out/live", "where the Record button writes (a folder SCENARIO-NNN each)"),
        ),
        run=_live,
    ),
)
