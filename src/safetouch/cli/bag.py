"""``safetouch bag info PATH``: what a rosbag2 bag holds (topics, types, counts, duration)."""

from __future__ import annotations

import argparse

from safetouch.cli.command import Command, arg


def _info(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from safetouch.ros.bag import bag_info

    info = bag_info(args.path)
    console = Console() if Console().is_terminal else Console(width=120)
    console.print(f"[bold]{info.path}[/bold]", soft_wrap=True)
    console.print(
        f"{info.storage}, {info.message_count} messages, "
        f"{info.duration_s:.3f} s from t = {info.start_s:.3f} s"
    )
    table = Table()
    table.add_column("topic", style="bold")
    table.add_column("type")
    table.add_column("count", justify="right")
    table.add_column("rate (Hz)", justify="right")
    for t in info.topics:
        table.add_row(t.name, t.type, str(t.count), f"{t.rate_hz:.1f}" if t.rate_hz else "–")
    console.print(table)
    return 0


COMMANDS = (
    Command(
        "bag",
        help="inspect the rosbag2 bags (MCAP) that runs write",
        description="Every `safetouch run` writes OUT/SCENARIO/bag/ (ROS 2 Jazzy types, CDR).",
        children=(
            Command(
                "info",
                help="print a bag's topics, types, message counts, rates and duration",
                description="PATH is a bag folder (with metadata.yaml) or a run folder "
                "holding bag/.",
                arguments=(arg("path", metavar="PATH", help="bag folder or run folder"),),
                run=_info,
            ),
        ),
    ),
)
