"""The numpy formulation of the clearance query's pruning order: the oracle of
:mod:`safetouch.sim.clearance_kernels`."""

from __future__ import annotations

import math

import numpy as np


def nearest_first(
    xpos: np.ndarray,
    xmat: np.ndarray,
    geoms: np.ndarray,
    half: np.ndarray,
    radius: np.ndarray,
    rbound: np.ndarray,
    unprunable: np.ndarray,
    obstacle: int,
    obstacle_rbound: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Gaps (G,) m of the robot geoms' segment capsules or bounding spheres (the larger)
    to the obstacle's bounding ball and the geoms' indices in increasing gap (stable)."""
    o = xpos[obstacle]
    c, u = xpos[geoms], xmat[geoms][:, [2, 5, 8]]
    s = (o[0] - c[:, 0]) * u[:, 0] + (o[1] - c[:, 1]) * u[:, 1] + (o[2] - c[:, 2]) * u[:, 2]
    s = np.where(s < -half, -half, s)
    s = np.where(s > half, half, s)
    d = o - (c + s[:, None] * u)
    capsule = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]) - radius
    capsule = capsule - obstacle_rbound
    e = c - o
    sphere = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]) - rbound
    sphere = sphere - obstacle_rbound
    gap = np.where(sphere > capsule, sphere, capsule)
    if obstacle_rbound <= 0.0:
        gap[:] = -math.inf
    gap[unprunable] = -math.inf
    return gap, np.argsort(gap, kind="stable")
