"""The ``safetouch`` command: one entry point, one small module per sub-command.

Each module in :data:`_COMMANDS` declares its sub-commands as a ``COMMANDS`` tuple of
:class:`~safetouch.cli.command.Command` values (name, help, arguments, the function that
runs it) and only handles arguments; the work is done by the library
(``safetouch.report``, ``safetouch.sim``, ``safetouch.skin``…). Also runnable as
``python -m safetouch.cli ...``.

Errors: a :class:`~safetouch.errors.SafetouchError` (bad input, a scenario, a serial
port…) or an :class:`OSError` (a missing file…) prints one line
``safetouch: error: …`` to stderr and exits with 1, never a traceback; the global
``--debug`` flag re-raises it instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from safetouch.errors import SafetouchError

# the modules that declare COMMANDS (see safetouch.cli.command)
_COMMANDS = [
    "safetouch.cli.bag",
    "safetouch.cli.drive",
    "safetouch.cli.live",
    "safetouch.cli.model",
    "safetouch.cli.run",
    "safetouch.cli.skin",
    "safetouch.cli.sweep",
    "safetouch.cli.up",
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="safetouch",
        description="Artificial skin and closed-form redundancy for safe human-robot work.",
    )
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        for command in importlib.import_module(name).COMMANDS:
            command.register(sub)
    return parser


def error_line(err: BaseException) -> str:
    """The one line ``safetouch: error: …`` that stands for ``err``."""
    text = " ".join(str(err).split()) or type(err).__name__
    return f"safetouch: error: {text}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    from safetouch.report.gl import ensure_gl_backend

    # MuJoCo picks its OpenGL backend when first imported: choose it before any command.
    ensure_gl_backend()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (SafetouchError, OSError) as err:
        if args.debug:
            raise
        print(error_line(err), file=sys.stderr)
        return 1


__all__ = ["build_parser", "error_line", "main"]
