"""The numpy formulation of the clearance query's pruning order: the oracle of
:mod:`safetouch.sim.clearance_kernels` (what ``safetouch.sim.runner`` ran before)."""

from __future__ import annotations

import math

import numpy as np


def nearest_first(
    xpos: np.ndarray,
    geoms: np.ndarray,
    rbound: np.ndarray,
    unprunable: np.ndarray,
    obstacle: int,
    obstacle_rbound: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Gaps (G,) m of the robot's bounding spheres to the obstacle's and the geoms'
    indices in increasing gap (stable)."""
    d = xpos[geoms] - xpos[obstacle]
    gap = np.sqrt((d * d).sum(axis=1)) - rbound - obstacle_rbound
    if obstacle_rbound <= 0.0:
        gap[:] = -math.inf
    gap[unprunable] = -math.inf
    return gap, np.argsort(gap, kind="stable")
