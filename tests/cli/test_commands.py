"""The sub-command table: every declared command registers, documents itself and runs."""

from __future__ import annotations

import importlib

import pytest

from safetouch.cli import _COMMANDS, build_parser, main
from safetouch.cli.command import Command


def _declared() -> list[tuple[str, ...]]:
    """Every command path, e.g. ("skin", "simulate"), from the modules' COMMANDS."""
    paths: list[tuple[str, ...]] = []

    def walk(c: Command, prefix: tuple[str, ...]) -> None:
        paths.append((*prefix, c.name))
        for child in c.children:
            walk(child, (*prefix, c.name))

    for module in _COMMANDS:
        for command in importlib.import_module(module).COMMANDS:
            walk(command, ())
    return paths


def test_the_table_names_each_command_once() -> None:
    paths = _declared()
    assert len(paths) == len(set(paths))
    assert {"run", "sweep", "live", "up", "drive", "bag", "skin", "model", "demo"} <= {
        p[0] for p in paths
    }


@pytest.mark.parametrize("path", _declared(), ids=" ".join)
def test_every_command_prints_its_help(
    path: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args([*path, "-h"])
    assert stop.value.code == 0
    assert f"safetouch {' '.join(path)}" in capsys.readouterr().out


@pytest.mark.parametrize("group", ["skin", "bag"])
def test_a_group_without_its_sub_command_shows_help_and_fails(
    group: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([group]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_shared_options_read_the_same_everywhere() -> None:
    parser = build_parser()
    for argv in (["run", "fig6"], ["drive", "--robot", "franka:h", "--scenario", "x"]):
        args = parser.parse_args(argv)
        assert (args.seed, args.out, args.no_bag) == (0, "out", False)
