"""The ``safetouch`` command: one entry point, one sub-command per job, no logic here.

Each sub-command lives with the subpackage it drives and registers itself through an
``add_parser(subparsers)`` function listed in :data:`_COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from safetouch.errors import SafetouchError

# module path → it exposes add_parser(subparsers); each parser sets func(args) -> int.
_COMMANDS = [
    "safetouch.report.model_cli",
    "safetouch.sim.cli",
    "safetouch.skin.cli",
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="safetouch",
        description="Artificial skin and closed-form redundancy for safe human-robot work.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _COMMANDS:
        importlib.import_module(mod).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except SafetouchError as e:
        print(f"safetouch: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
