"""What the live app's Record button writes: the run's report and its bag.

A live recording is a :class:`~safetouch.sim.recording.Recording` like that of
``safetouch run`` (one row per control cycle, the same columns), so it gets the same
files: ``recording.npz`` + ``meta.json``, ``metrics.json``, the plots and the rosbag2
folder ``bag/`` (:func:`~safetouch.report.files.write_report`, which calls
:func:`~safetouch.ros.bag.write_run_bag`). The storyboard and the animation are left out:
they take longer to render than most recordings last.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.sim.recording import Recording
from safetouch.sim.scenario import Scenario


def next_folder(out: Path, name: str) -> Path:
    """The first free ``out/NAME-NNN`` (NNN = 001, 002, …)."""
    k = 1
    while (out / f"{name}-{k:03d}").exists():
        k += 1
    return out / f"{name}-{k:03d}"


def write_live_run(
    rec: Recording,
    scenario: Scenario,
    robot: Robot,
    folder: Path,
    target: FloatArray | None = None,
) -> dict[str, Path]:
    """Write the live recording ``rec`` into ``folder`` (created): the recording, its
    metrics, plots and bag.

    Args:
        rec: the recorded cycles (its ``t`` starts when the recording started, s).
        scenario: the live scenario the cycles ran (:func:`~safetouch.live.loop.live_scenario`).
        robot: its robot.
        folder: where the files go.
        target: the goal at the end of the recording (m, base frame; the gizmo may have
            moved it), or None.

    Returns:
        ``{name: path}`` of what was written (as :func:`write_report`, plus
        ``"recording"``: the folder holding ``recording.npz``).

    Raises:
        BagError: the bag cannot be written.
    """
    from safetouch.report.files import write_report
    from safetouch.sim.metrics import compute_metrics

    rec = dataclasses.replace(rec, target=target)
    # the metrics of a free run: no scripted press to measure against (the person was
    # the mouse), the goal as it was at the end
    t0 = float(rec.t[0]) if len(rec.t) else 0.0
    measured = dataclasses.replace(
        scenario,
        human=None,
        target=None if target is None else (float(target[0]), float(target[1]), float(target[2])),
        target_time=t0,
        duration=float(rec.duration_s),
    )
    metrics = compute_metrics(rec, measured)
    written = {"recording": rec.save(folder)}
    written.update(write_report(rec, metrics, folder, render=False, robot=robot, bag=True))
    return written
