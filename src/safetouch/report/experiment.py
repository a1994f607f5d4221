"""One experiment end to end: run a scenario (and its reference), write its report."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

if TYPE_CHECKING:
    from safetouch.sim.metrics import RunMetrics

#: Given a label, returns the callback that receives the share of that run done.
ProgressFactory = Callable[[str], Callable[[float], None]]


def run_and_report(
    name: str | Path,
    out: Path,
    seed: int = 0,
    render: bool = True,
    console: Console | None = None,
    progress: ProgressFactory | None = None,
    *,
    bag: bool = True,
) -> RunMetrics:
    """Run scenario ``name`` (and its undisturbed reference), write the report into
    ``out/NAME`` (the recording with the reference path, ``metrics.json``, plots and, if
    ``render``, storyboard and animation; if ``bag``, the run as the rosbag2 folder
    ``bag/``) and print its summary; returns the metrics.

    Args:
        name: a shipped scenario's name or a TOML file.
        out: parent folder of the report.
        seed: seed of the skin board's noise.
        render: also render the storyboard and the animation.
        console: where the summary goes (a new one if None).
        progress: called with each run's label; returns that run's progress callback.
        bag: also write the run as a rosbag2 bag (:func:`safetouch.ros.bag.write_run_bag`).

    Raises:
        ScenarioError: the scenario cannot be read.
        SimulationWarning: MuJoCo warned during a run.
    """
    from safetouch.model.robot import load_robot
    from safetouch.report.files import write_report
    from safetouch.report.table import print_summary
    from safetouch.sim.metrics import measure
    from safetouch.sim.runner import reference_run, run_scenario
    from safetouch.sim.scenario import load_scenario

    console = console or Console()
    scenario = load_scenario(name)
    robot = load_robot(scenario.robot)

    def bar(label: str) -> Callable[[float], None] | None:
        return progress(label) if progress is not None else None

    reference = None
    if scenario.target is not None:
        label = f"{scenario.name}: reference run (no touch)"
        reference = reference_run(scenario, seed, robot, progress=bar(label))
    rec = run_scenario(
        scenario,
        seed=seed,
        robot=robot,
        progress=bar(f"{scenario.name}: simulating {scenario.duration:g} s"),
    )
    rec, metrics = measure(rec, scenario, reference)
    folder = out / scenario.name
    rec.save(folder)
    written = write_report(
        rec, metrics, folder, render=render, console=console, robot=robot, bag=bag
    )
    print_summary(metrics, console)
    console.print(
        f"wrote [bold]{folder}[/bold]: {', '.join(sorted(p.name for p in written.values()))}"
    )
    return metrics
