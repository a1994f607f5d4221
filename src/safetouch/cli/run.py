"""``safetouch run``: simulate scenarios and write their reports."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from safetouch.cli.command import NO_BAG, Command, arg, out, seed


def _console() -> Console:
    c = Console()
    return c if c.is_terminal else Console(width=120)


@contextmanager
def _progress(console: Console) -> Iterator[Callable[[str], Callable[[float], None]]]:
    """A progress display; yields a factory: label → callback taking the share done."""
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:

        def factory(label: str) -> Callable[[float], None]:
            task = bar.add_task(label, total=1.0)
            return lambda x: bar.update(task, completed=x)

        yield factory


def _list(console: Console) -> int:
    from safetouch.sim.scenario import available_scenarios, load_scenario

    for name in available_scenarios():
        s = load_scenario(name)
        console.print(f"[bold]{name:10s}[/bold] {s.description}")
        if s.human is not None:
            console.print(f"[bold]{name + '-no-human':10s}[/bold] the same without the person")
    return 0


def _viewer(name: str, seed: int, console: Console) -> int:
    if not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        console.print("[red]no display: the viewer needs one (try without --viewer)[/red]")
        return 1
    from safetouch.sim.runner import run_scenario
    from safetouch.sim.scenario import load_scenario
    from safetouch.sim.viewer import replay

    replay(run_scenario(load_scenario(name), seed=seed))
    return 0


def _run(args: argparse.Namespace) -> int:
    from safetouch.report.experiment import run_and_report

    console = _console()
    if args.list or not args.scenario:
        return _list(console)
    if args.viewer:
        return _viewer(args.scenario[0], args.seed, console)
    failed = []
    for name in args.scenario:
        with _progress(console) as progress:
            metrics = run_and_report(
                name,
                Path(args.out),
                args.seed,
                not args.no_render,
                console,
                progress,
                bag=not args.no_bag,
            )
        failed += [f"{name}: {k}" for k, ok in metrics.checks.items() if not ok]
    if failed:
        console.print("[red]checks failed:[/red] " + "; ".join(failed))
    return 0


COMMANDS = (
    Command(
        "run",
        help="simulate a scenario (MuJoCo, scripted person) and write its report",
        description="Runs the scenario and its undisturbed reference; writes metrics.json, "
        "plots, a storyboard, an animation and a rosbag2 bag (MCAP) into OUT/SCENARIO.",
        arguments=(
            arg("scenario", nargs="*", metavar="SCENARIO", help="scenario name(s) or TOML file(s)"),
            arg("--list", action="store_true", help="list the shipped scenarios"),
            out(),
            seed("the skin board's noise"),
            arg("--no-render", action="store_true", help="skip the storyboard and animation"),
            NO_BAG,
            arg("--viewer", action="store_true", help="replay in the interactive MuJoCo viewer"),
        ),
        run=_run,
    ),
)
