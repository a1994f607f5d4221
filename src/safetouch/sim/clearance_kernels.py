"""Compiled (numba) pruning order of the clearance query
(:class:`~safetouch.sim.runner.Clearances`).

Per obstacle the gap between the bounding spheres of each robot geom and the obstacle's,
``|c_g − c_o| − r_g − r_o`` (m; −inf where a sphere is unbounded, radius 0: such a geom is
always queried), and the geoms in the order of that gap (stable: ties keep geom order).
The same operations in the same order as the numpy formulation, the test oracle in
``tests/sim/reference_clearances.py``, so gaps and order are bit-identical to it. The
exact distances stay MuJoCo's (``mj_geomDistance``, called from Python).
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.jit import kernel, warm_up_hook


@kernel
def nearest_first(
    xpos: np.ndarray,
    geoms: np.ndarray,
    rbound: np.ndarray,
    unprunable: np.ndarray,
    obstacle: int,
    obstacle_rbound: float,
    gap: np.ndarray,
) -> np.ndarray:
    """Gaps (G,) m into ``gap`` of the robot's geoms ``geoms`` (G,) (bounding radii
    ``rbound`` (G,) m, ``unprunable`` (G,) bool) to geom ``obstacle`` (bounding radius
    ``obstacle_rbound`` m), centres from ``xpos`` (ngeom, 3) m; returns the geoms'
    indices (G,) in increasing gap (a stable sort)."""
    ox = xpos[obstacle, 0]
    oy = xpos[obstacle, 1]
    oz = xpos[obstacle, 2]
    for i in range(geoms.shape[0]):
        g = geoms[i]
        dx = xpos[g, 0] - ox
        dy = xpos[g, 1] - oy
        dz = xpos[g, 2] - oz
        gap[i] = math.sqrt(dx * dx + dy * dy + dz * dz) - rbound[i] - obstacle_rbound
        if obstacle_rbound <= 0.0 or unprunable[i]:
            gap[i] = -math.inf
    # a stable insertion sort (a robot has a few tens of geoms; numba's mergesort would
    # add seconds of compile), NaN last as numpy sorts it
    order = np.arange(geoms.shape[0])
    for i in range(1, order.shape[0]):
        j = i
        key = gap[order[i]]
        while j > 0 and _after(gap[order[j - 1]], key):
            order[j] = order[j - 1]
            j -= 1
        order[j] = i
    return order


@kernel(inline="always")
def _after(a: float, b: float) -> bool:
    """Whether ``a`` sorts strictly after ``b`` (NaN after every number)."""
    return a > b or (a != a and b == b)


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) for the argument types the runner passes."""
    xpos = np.zeros((2, 3))
    nearest_first(
        xpos, np.zeros(1, np.int64), np.ones(1), np.zeros(1, np.bool_), 1, 1.0, np.empty(1)
    )
