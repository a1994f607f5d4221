"""Compiled (numba) pruning order of the clearance query
(:class:`~safetouch.sim.runner.Clearances`).

Per obstacle a lower bound of each robot geom's distance to it (m). The obstacle lies
inside its bounding ball (centre ``c_o``, radius ``r_o``); the geom inside a capsule of
radius ``r_g`` around the segment ``c_g ± h_g u_g`` (``u_g`` the geom's z axis; a
capsule or a cylinder of half-length ``h_g``: its own radius; any other geom: ``h_g =
0`` and its bounding radius) and inside its bounding sphere (radius ``R_g``). The bound
is the larger of the two gaps (a cylinder's capsule reaches past its bounding sphere at
the ends):

    |c_o − (c_g + clamp((c_o − c_g)·u_g, −h_g, h_g) u_g)| − r_g − r_o,
    |c_g − c_o| − R_g − r_o

(−inf where a ball is unbounded, radius 0: such a geom is always queried). The geoms
come in the order of their bounds (stable: ties keep geom order). The same operations in
the same order as the numpy formulation, the test oracle in
``tests/sim/reference_clearances.py``, so bounds and order are bit-identical to it. The
exact distances stay MuJoCo's (``mj_geomDistance``, called from Python).
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.jit import kernel, warm_up_hook


@kernel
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
    gap: np.ndarray,
) -> np.ndarray:
    """Gaps (G,) m into ``gap`` of the robot's geoms ``geoms`` (G,) (segment half-lengths
    ``half`` (G,) m along their z axes, radii ``radius`` (G,) m, bounding radii
    ``rbound`` (G,) m, ``unprunable`` (G,) bool) to geom ``obstacle`` (bounding radius
    ``obstacle_rbound`` m), centres from ``xpos`` (ngeom, 3) m, axes from ``xmat``
    (ngeom, 9); returns the geoms' indices (G,) in increasing gap (a stable sort)."""
    ox = xpos[obstacle, 0]
    oy = xpos[obstacle, 1]
    oz = xpos[obstacle, 2]
    for i in range(geoms.shape[0]):
        g = geoms[i]
        ux, uy, uz = xmat[g, 2], xmat[g, 5], xmat[g, 8]
        cx, cy, cz = xpos[g, 0], xpos[g, 1], xpos[g, 2]
        s = (ox - cx) * ux + (oy - cy) * uy + (oz - cz) * uz
        h = half[i]
        if s < -h:
            s = -h
        if s > h:
            s = h
        dx = ox - (cx + s * ux)
        dy = oy - (cy + s * uy)
        dz = oz - (cz + s * uz)
        capsule = math.sqrt(dx * dx + dy * dy + dz * dz) - radius[i] - obstacle_rbound
        dx, dy, dz = cx - ox, cy - oy, cz - oz
        sphere = math.sqrt(dx * dx + dy * dy + dz * dz) - rbound[i] - obstacle_rbound
        gap[i] = sphere if sphere > capsule else capsule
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


@kernel
def _after(a: float, b: float) -> bool:
    """Whether ``a`` sorts strictly after ``b`` (NaN after every number)."""
    return a > b or (a != a and b == b)


def example(ngeom: int = 2) -> tuple[object, ...]:
    """Arguments of the types :class:`~safetouch.sim.runner.Clearances` passes (MjData's
    geom_xpos and geom_xmat, float64 and int64 vectors, a Python int and float)."""
    v = np.ones(1)
    return (
        np.zeros((ngeom, 3)), np.zeros((ngeom, 9)), np.zeros(1, np.int64), v, v, v,
        np.zeros(1, np.bool_), 1, 1.0, np.empty(1),
    )  # fmt: skip


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) for the argument types the runner passes."""
    nearest_first(*example())
