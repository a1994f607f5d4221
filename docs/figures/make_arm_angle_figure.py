"""Draw the arm-angle convention (docs/arm-angle.md): CORA at one hand pose, the
redundancy circle, the elbow at α = 0 and α = π/2, and the feasible arcs.

Usage: .venv/bin/python docs/figures/make_arm_angle_figure.py  → docs/figures/arm-angle.png
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import safetouch
from safetouch.model import arm_angles as aa


def main() -> None:
    robot = safetouch.load_robot("cora")
    q = np.array([0.0, 0.4, 0.5, -0.3, 1.3, 0.2, 0.6, 0.1])
    T = robot.fk(q)
    circ = robot.redundancy_circle(T, prefix=q[:1])
    iv = robot.feasible_arm_angles(T, prefix=q[:1])
    fig = plt.figure(figsize=(10, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    s, w, c = circ.s[0], circ.w[0], circ.centre[0]
    a = np.linspace(-math.pi, math.pi, 361)
    ring = circ.elbow(a[None])[0]
    ax.plot(*ring.T, color="0.6", lw=1, label="redundancy circle")
    ok = aa.contains(iv, a)
    ax.scatter(*ring[ok].T, s=3, color="tab:green", label="feasible α")
    for alpha, col, lab in ((0.0, "tab:blue", "α = 0"), (math.pi / 2, "tab:orange", "α = π/2")):
        qs = robot.ik(T, alpha, prefix=q[:1], within_limits=False)[0]
        pts = robot.arm_points(qs)
        tool = robot.fk(qs)[:3, 3]
        line = np.vstack([pts, tool])
        ax.plot(*line.T, "-o", color=col, ms=3, label=f"arm at {lab}")
    ax.plot(*np.vstack([s, w]).T, "k--", lw=1)
    ax.quiver(*c, *(0.12 * circ.n0[0]), color="tab:blue")
    ax.quiver(*c, *(0.12 * circ.b0[0]), color="tab:orange")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("CORA: elbow on the redundancy circle")
    ax.legend(fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2, projection="polar")
    ax2.set_theta_zero_location("S")  # α = 0: elbow straight down
    ax2.set_theta_direction(1)  # counter-clockwise as seen from the shoulder: b0 on the right
    ax2.plot(a, np.ones_like(a), color="0.7")
    for lo, hi in iv:
        t = np.linspace(lo, hi, 100)
        ax2.plot(t, np.ones_like(t), color="tab:green", lw=6)
    kap, dl = aa.wrist_rule_sector(robot.srs, circ, 0)
    t = np.linspace(kap - dl, kap + dl, 100)
    ax2.plot(t, 0.8 * np.ones_like(t), color="tab:red", lw=4, label="wrist rule κ ± δ")
    ax2.set_rticks([])
    ax2.set_title("view from the shoulder towards the wrist:\nfeasible α (green)", fontsize=9)
    ax2.legend(fontsize=7, loc="lower right")
    out = Path(__file__).with_name("arm-angle.png")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print(out, out.stat().st_size, "bytes")


if __name__ == "__main__":
    main()
