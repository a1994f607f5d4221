"""The sub-command table: each ``safetouch`` command is a value, registered in one place.

A module of this package declares its commands as :class:`Command` values in a
``COMMANDS`` tuple — name, help, description, arguments (:func:`arg`), the function that
runs it and, for a command with sub-commands (``skin simulate``…), its children — and
:func:`safetouch.cli.build_parser` registers them all. The options several commands share
(``--seed``, ``--out``, ``--no-bag``) are made here, so they read the same everywhere.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

Runner = Callable[[argparse.Namespace], int]
"""What a command does with its parsed arguments; returns the exit code."""


@dataclass(frozen=True)
class Arg:
    """One ``ArgumentParser.add_argument`` call: its flags (or name) and its options."""

    flags: tuple[str, ...]
    options: Mapping[str, Any] = field(default_factory=dict)

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        """Add this argument to ``parser``."""
        parser.add_argument(*self.flags, **self.options)


def arg(*flags: str, **options: Any) -> Arg:
    """An argument, written as ``add_argument`` takes it: ``arg("--port", type=int)``."""
    return Arg(flags, options)


@dataclass(frozen=True)
class Command:
    """One sub-command of ``safetouch``.

    ``description`` may be a function, for a text that needs an import the command line
    should not pay for until the parser is built; ``configure`` adds arguments that
    another package defines (a function taking the parser). A command with ``children``
    and no ``run`` prints its help and exits with 2 when called alone.
    """

    name: str
    help: str
    run: Runner | None = None
    description: str | Callable[[], str] | None = None
    arguments: tuple[Arg, ...] = ()
    children: tuple[Command, ...] = ()
    configure: Callable[[argparse.ArgumentParser], None] | None = None

    def register(
        self, subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
    ) -> argparse.ArgumentParser:
        """Add this command (and its children) to ``subparsers``; the new parser."""
        text = self.description() if callable(self.description) else self.description
        parser = subparsers.add_parser(self.name, help=self.help, description=text or self.help)
        for a in self.arguments:
            a.add_to(parser)
        if self.configure is not None:
            self.configure(parser)
        if self.children:
            inner = parser.add_subparsers(dest=f"{self.name}_command", metavar="COMMAND")
            for child in self.children:
                child.register(inner)
        if self.run is not None:
            parser.set_defaults(func=self.run)
        else:
            parser.set_defaults(func=_help_of(parser))
        return parser


def _help_of(parser: argparse.ArgumentParser) -> Runner:
    """A runner that prints ``parser``'s help and returns 2 (a command needs a sub-command)."""

    def show(_args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return show


def seed(what: str) -> Arg:
    """``--seed N`` (default 0) of ``what`` (e.g. "the skin board's noise")."""
    return arg("--seed", type=int, default=0, help=f"seed of {what} (default 0)")


def out(default: str = "out", what: str = "output folder") -> Arg:
    """``--out DIR``: where the command writes."""
    return arg("--out", default=default, metavar="DIR", help=f"{what} (default: {default})")


NO_BAG = arg("--no-bag", action="store_true", help="skip the rosbag2 bag (OUT/SCENARIO/bag/)")
"""``--no-bag``: write no rosbag2 bag."""


__all__ = ["NO_BAG", "Arg", "Command", "Runner", "arg", "out", "seed"]
