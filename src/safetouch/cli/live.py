"""``safetouch live``: the simulation in real time, in a browser (viser)."""

from __future__ import annotations

import argparse


def _live(args: argparse.Namespace) -> int:
    from safetouch.live.app import serve

    serve(args.scenario, port=args.port, host=args.host, seed=args.seed, out=args.out)
    return 0


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``live``."""
    p = sub.add_parser(
        "live",
        help="push the robot in a browser: the simulation in real time (viser app)",
        description="Runs the scenario's world and controller at wall-clock pace and serves "
        "it at http://HOST:PORT: drag a cuff to press it, drag the target's gizmo to move "
        "the goal.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="fig6",
        metavar="SCENARIO",
        help="scenario name or TOML file (default: fig6)",
    )
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default: 8080)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default: 127.0.0.1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the skin board's noise")
    p.add_argument(
        "--out",
        default="out/live",
        metavar="DIR",
        help="where the Record button writes (a folder SCENARIO-NNN each; default: out/live)",
    )
    p.set_defaults(func=_live)
