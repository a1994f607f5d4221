"""Pictures of an arm: capsules, cuffs, joint axes and the shoulder/elbow/wrist points."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.axes3d import Axes3D

from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

_LINK_COLOUR = "#6b7380"
_SKIN_COLOUR = "#f08c33"


def _to_base(T: FloatArray, p: FloatArray) -> FloatArray:
    return T[:3, :3] @ p + T[:3, 3]


def draw_arm(ax: Axes3D, robot: Robot, q: FloatArray, title: str = "") -> None:
    """Draw ``robot`` at configuration ``q`` (rad) into a 3D axes, base frame, metres."""
    d = robot.description
    frames = robot.joint_frames(q)
    segs: list[tuple[FloatArray, FloatArray, float]] = []
    for c in d.base.capsules:
        segs.append((c.a, c.b, c.radius))
    for i, link in enumerate(d.links):
        for c in link.capsules:
            segs.append((_to_base(frames[i], c.a), _to_base(frames[i], c.b), c.radius))
    for a, b, r in segs:
        ax.plot(
            *np.stack([a, b]).T, color=_LINK_COLOUR, lw=max(2.0, 150 * r), solid_capstyle="round"
        )
    # Cuffs as wire cylinders.
    phi = np.linspace(0, 2 * np.pi, 25)
    for cuff in d.cuffs:
        T = frames[robot.link_names.index(cuff.link)]
        y = np.cross(cuff.axis, cuff.zero)
        for s in (0.0, cuff.length):
            ring = (
                cuff.origin[None, :]
                + s * cuff.axis
                + cuff.radius * (np.cos(phi)[:, None] * cuff.zero + np.sin(phi)[:, None] * y)
            )
            ring_b = ring @ T[:3, :3].T + T[:3, 3]
            ax.plot(*ring_b.T, color=_SKIN_COLOUR, lw=1.5)
        for k in range(cuff.pads_around):
            ang = 2 * np.pi * k / cuff.pads_around
            off = cuff.radius * (np.cos(ang) * cuff.zero + np.sin(ang) * y)
            line = np.stack([cuff.origin + off, cuff.origin + off + cuff.length * cuff.axis])
            ax.plot(*(line @ T[:3, :3].T + T[:3, 3]).T, color=_SKIN_COLOUR, lw=0.8)
    # Joint axes as short arrows where they pass closest to their link's geometry
    # (the support point q_i itself may lie off the body, as CORA's odd joints do).
    for i, (j, link) in enumerate(zip(d.joints, d.links, strict=True)):
        T = frames[i]
        w = T[:3, :3] @ j.axis
        anchor = _to_base(T, link.capsules[0].a) if link.capsules else T[:3, 3]
        p = T[:3, 3] + float((anchor - T[:3, 3]) @ w) * w
        ax.quiver(*(p - 0.06 * w), *(0.12 * w), color="#1f77b4", lw=1.2, arrow_length_ratio=0.25)
    pts = robot.arm_points(q)
    ax.scatter(*pts.T, color=["#2ca02c", "#d62728", "#9467bd"], s=30, depthshade=False)
    for name, p in zip(("shoulder", "elbow", "wrist"), pts, strict=True):
        ax.text(*(p + 0.03), name, fontsize=7)
    T_tool = robot.fk(q)
    for k, col in enumerate(("r", "g", "b")):
        ax.quiver(*T_tool[:3, 3], *(0.1 * T_tool[:3, k]), color=col, lw=1.5)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def _equal_limits(axes: Sequence[Axes3D], points: FloatArray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.3) + 0.05
    for ax in axes:
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(max(centre[2] - half, -0.3), centre[2] + half)
        ax.set_box_aspect((1, 1, 1))


def save_arm_figure(
    robot: Robot, configurations: Sequence[tuple[str, FloatArray]], path: str | Path
) -> Path:
    """Save a PNG with one 3D panel per (title, q) pair; returns the path."""
    fig = plt.figure(figsize=(5.2 * len(configurations), 5.2), dpi=110)
    axes = []
    pts = []
    for k, (title, q) in enumerate(configurations):
        ax = fig.add_subplot(1, len(configurations), k + 1, projection="3d")
        draw_arm(ax, robot, np.asarray(q, dtype=float), title)
        axes.append(ax)
        frames = robot.joint_frames(q)
        pts.append(frames[:, :3, 3])
        pts.append(robot.fk(q)[None, :3, 3])
    _equal_limits(axes, np.concatenate(pts))
    fig.suptitle(f"{robot.name}: {robot.description.description}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def bent_pose(robot: Robot) -> FloatArray:
    """A readable bent configuration inside the limits (rad): trunk turned, elbow bent."""
    q = np.zeros(robot.dof)
    p = robot.description.n_prefix
    q[:p] = 0.3
    q[p : p + 7] = [-1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]
    return np.clip(q, robot.lower, robot.upper)
