"""``safetouch sweep``: a validation campaign of randomized cases (docs/validation.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from safetouch.cli.command import Command, arg, out, seed


def _sweep(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from safetouch.sweep.campaign import SweepOptions, options_dict, run_sweep
    from safetouch.sweep.family import available_families
    from safetouch.sweep.report import rerun_command, summary_table, write_report

    console = Console()
    if args.list:
        for name in available_families():
            console.print(name)
        return 0
    opts = SweepOptions(
        family=args.family,
        n=args.n,
        out=Path(args.out),
        seed=args.seed,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        resume=args.resume,
        timeout_s=args.timeout if args.timeout > 0 else None,
        batch_size=args.batch,
    )
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failing"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
    ) as bar:
        task = bar.add_task(f"sweep {args.family}", total=args.n, failed=0)
        failing = 0

        def on_row(row: dict[str, object], done: int, total: int) -> None:
            nonlocal failing
            failing += not row.get("passed")
            bar.update(task, completed=done, total=total, failed=failing)

        try:
            rows = run_sweep(opts, on_row)
        except KeyboardInterrupt:
            console.print(
                f"[yellow]interrupted[/yellow]: the rows so far are in {opts.out}; "
                "--resume continues the sweep"
            )
            return 130
    meta = options_dict(opts)
    import json

    meta["family"] = json.loads((opts.out / "sweep.json").read_text())["family"]
    summary = write_report(rows, opts.out, meta)
    console.print(summary_table(summary))
    for f in summary["failing"][:10]:
        rerun = rerun_command(opts.out, f["case"])
        console.print(f"  [red]{f['case']}[/red] {f['status']}: {rerun}")
    if len(summary["failing"]) > 10:
        console.print(f"  … {len(summary['failing']) - 10} more in {opts.out / 'report.md'}")
    wrote = "results.parquet, summary.json, report.md, plots/"
    console.print(f"wrote [bold]{opts.out}[/bold]: {wrote}")
    return 0


COMMANDS = (
    Command(
        "sweep",
        help="a validation campaign: N randomized cases of a family, with safety bounds",
        description="Samples N cases of FAMILY as scenario files (OUT/cases/ID.toml), runs "
        "them on a process pool or Ray, and writes results.parquet, summary.json (violation "
        "rates with one-sided 95 % Clopper-Pearson upper bounds) and report.md.",
        arguments=(
            arg("family", nargs="?", default="touches", help="a shipped family or a TOML file"),
            arg("--list", action="store_true", help="list the shipped families"),
            arg("--n", type=int, default=100, help="number of cases (default 100)"),
            seed("the sampling"),
            arg("--workers", type=int, default=1, help="parallel workers (default 1)"),
            arg("--backend", choices=("process", "ray"), default="process"),
            arg("--ray-address", default=None, help="a Ray cluster (default: a local Ray)"),
            out("out/sweep"),
            arg("--resume", action="store_true", help="continue the sweep in --out"),
            arg("--timeout", type=float, default=300.0, help="per-case timeout (s; 0: none)"),
            arg("--batch", type=int, default=None, help="cases per task (default: auto)"),
        ),
        run=_sweep,
    ),
)
