"""``safetouch run``: simulate a scenario and write its report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn


def _console() -> Console:
    c = Console()
    return c if c.is_terminal else Console(width=120)


def run_and_report(
    name: str, out: Path, seed: int, render: bool, console: Console
) -> dict[str, Any]:
    """Run ``name`` (and its undisturbed reference), write the report; returns metrics."""
    from safetouch.report.sim_report import ensure_gl_backend

    ensure_gl_backend()
    from safetouch.report.sim_report import print_summary, write_report
    from safetouch.sim.metrics import compute_metrics
    from safetouch.sim.runner import controller_config, run_scenario
    from safetouch.sim.scenario import load_scenario

    scenario = load_scenario(name)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        reference = None
        if scenario.target is not None:
            ref = scenario.reference()
            task = bar.add_task(f"{scenario.name}: reference run (no touch)", total=1.0)
            reference = run_scenario(
                ref, seed=seed, progress=lambda x: bar.update(task, completed=x)
            )
        task = bar.add_task(f"{scenario.name}: simulating {scenario.duration:g} s", total=1.0)
        rec = run_scenario(scenario, seed=seed, progress=lambda x: bar.update(task, completed=x))
    metrics = compute_metrics(rec, scenario, reference)
    if reference is not None:
        metrics["reference_hand"] = reference.hand
    cfg = controller_config(scenario)  # the skin's stop threshold, for the force plot
    metrics["stop_force_n"] = min(cfg.stop_force_for(c) for c in rec.cuff_names)
    folder = out / scenario.name
    rec.save(folder)
    written = write_report(rec, metrics, folder, render=render, console=console)
    print_summary({k: v for k, v in metrics.items() if k != "reference_hand"}, console)
    console.print(
        f"wrote [bold]{folder}[/bold]: {', '.join(sorted(p.name for p in written.values()))}"
    )
    return metrics


def _run(args: argparse.Namespace) -> int:
    from safetouch.sim.scenario import available_scenarios, load_scenario

    console = _console()
    if args.list or not args.scenario:
        for name in available_scenarios():
            s = load_scenario(name)
            console.print(f"[bold]{name:10s}[/bold] {s.description}")
            if s.human is not None:
                console.print(f"[bold]{name + '-no-human':10s}[/bold] the same without the person")
        return 0
    if args.viewer:
        return _viewer(args.scenario, args.seed, console)
    failed = []
    for name in args.scenario:
        metrics = run_and_report(name, Path(args.out), args.seed, not args.no_render, console)
        failed += [f"{name}: {k}" for k, ok in metrics["checks"].items() if not ok]
    if failed:
        console.print("[red]checks failed:[/red] " + "; ".join(failed))
    return 0


def _viewer(name: str, seed: int, console: Console) -> int:
    """The interactive MuJoCo viewer (needs a display)."""
    import os

    if not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        console.print("[red]no display: the viewer needs one (try without --viewer)[/red]")
        return 1
    import mujoco.viewer

    from safetouch.sim.runner import run_scenario
    from safetouch.sim.scenario import load_scenario

    rec = run_scenario(load_scenario(name), seed=seed)
    model = mujoco.MjModel.from_xml_string(rec.mjcf)
    data = mujoco.MjData(model)
    import time

    with mujoco.viewer.launch_passive(model, data) as v:
        for k in range(len(rec.t)):
            data.qpos[:] = rec.qpos[k]
            if model.nmocap:
                data.mocap_pos[:] = rec.mocap[k]
            mujoco.mj_forward(model, data)
            v.sync()
            time.sleep(rec.dt)
            if not v.is_running():
                break
    return 0


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``run``."""
    p = sub.add_parser(
        "run",
        help="simulate a scenario (MuJoCo, scripted person) and write its report",
        description="Runs the scenario and its undisturbed reference; writes metrics.json, "
        "plots, a storyboard and an animation into OUT/SCENARIO.",
    )
    p.add_argument(
        "scenario", nargs="*", metavar="SCENARIO", help="scenario name(s) or TOML file(s)"
    )
    p.add_argument("--list", action="store_true", help="list the shipped scenarios")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--seed", type=int, default=0, help="seed of the skin board's noise")
    p.add_argument("--no-render", action="store_true", help="skip the storyboard and animation")
    p.add_argument("--viewer", action="store_true", help="replay in the interactive MuJoCo viewer")
    p.set_defaults(func=_run)


if __name__ == "__main__":  # pragma: no cover
    from safetouch.cli import main

    sys.exit(main(["run", *sys.argv[1:]]))
