"""Compiled (numba) geometry of the scripted person's hand
(:class:`~safetouch.sim.human.HumanScript`), once per physics step.

- :func:`spot_into`: the spot on the cuff the hand presses and the cuff's inward normal
  there, world frame: the push direction d in the cuff link's frame, ``d_link = Rᵀ d``,
  its part across the cuff axis a normalised, ``i = (d_link − (d_link·a) a) / |…|``; the
  spot ``p = c − r i`` (c the point on the axis, r the cuff radius), then ``R p + o``
  and ``R i``;
- :func:`place_hand`: that, and the wrist's pose: at rest ``off`` m back along the
  normal, ``spot − off·n``, blended in from 0.4 m off during the approach (``t <
  approach``: ``(1 − t/T) far + (t/T) rest``), turned so its +z is the normal.

Scalar arithmetic in the same order as the Python formulation it replaces (the test
oracle in ``tests/sim/reference_hand.py``), so spot, normal and pose are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.jit import kernel, warm_up_hook

APPROACH_FROM_M = 0.4
"""How far off its spot (m, along the normal) the person's hand starts its approach."""


Cuff = tuple[int, np.ndarray, np.ndarray, np.ndarray, float]
"""A cuff and the push on it: ``(body, direction, axis, spot_axis, radius)`` — the
cuff's body id, the push direction (3,) unit, world frame; the cuff's axis (3,) unit and
the point on it (3,) m, link frame; its radius (m)."""


@kernel
def spot_into(xmat: np.ndarray, xpos: np.ndarray, cuff: Cuff, out: np.ndarray) -> None:
    """The spot (m) into ``out[:3]`` and the inward normal (unit) into ``out[3:]``, world
    frame, for the push on ``cuff`` (a :data:`Cuff`; its body's rotation ``xmat[body]``
    (9,) row-major, origin ``xpos[body]`` (3,) m)."""
    body, direction, axis, spot_axis, radius = cuff
    r00, r01, r02 = xmat[body, 0], xmat[body, 1], xmat[body, 2]
    r10, r11, r12 = xmat[body, 3], xmat[body, 4], xmat[body, 5]
    r20, r21, r22 = xmat[body, 6], xmat[body, 7], xmat[body, 8]
    dx, dy, dz = direction[0], direction[1], direction[2]
    ax, ay, az = axis[0], axis[1], axis[2]
    # d_link = Rᵀ d, its part perpendicular to the cuff axis, normalised
    lx = r00 * dx + r10 * dy + r20 * dz
    ly = r01 * dx + r11 * dy + r21 * dz
    lz = r02 * dx + r12 * dy + r22 * dz
    along = lx * ax + ly * ay + lz * az
    lx, ly, lz = lx - along * ax, ly - along * ay, lz - along * az
    k = 1.0 / math.sqrt(lx * lx + ly * ly + lz * lz)
    ix, iy, iz = lx * k, ly * k, lz * k
    # the spot on the surface, link frame, then both in the world frame
    px, py, pz = spot_axis[0] - radius * ix, spot_axis[1] - radius * iy, spot_axis[2] - radius * iz
    ox, oy, oz = xpos[body, 0], xpos[body, 1], xpos[body, 2]
    out[0] = r00 * px + r01 * py + r02 * pz + ox
    out[1] = r10 * px + r11 * py + r12 * pz + oy
    out[2] = r20 * px + r21 * py + r22 * pz + oz
    out[3] = r00 * ix + r01 * iy + r02 * iz
    out[4] = r10 * ix + r11 * iy + r12 * iz
    out[5] = r20 * ix + r21 * iy + r22 * iz


@kernel
def quat_z_to_into(dx: float, dy: float, c: float, out: np.ndarray) -> None:
    """The quaternion (w, x, y, z) rotating +z onto the unit vector (dx, dy, c) into
    ``out`` (4,): q ∝ (1 + z·d, z × d) with z × d = (−d_y, d_x, 0); (0, 1, 0, 0) for −z."""
    if c < -1.0 + 1e-12:
        out[0], out[1], out[2], out[3] = 0.0, 1.0, 0.0, 0.0
        return
    w = 1.0 + c
    s = 1.0 / math.sqrt(w * w + dx * dx + dy * dy)
    out[0], out[1], out[2], out[3] = w * s, -dy * s, dx * s, 0.0


@kernel
def place_hand(
    t: float,
    xmat: np.ndarray,
    xpos: np.ndarray,
    cuff: Cuff,
    off: float,
    approach: float,
    mocap: int,
    mocap_pos: np.ndarray,
    mocap_quat: np.ndarray,
    spot: np.ndarray,
) -> None:
    """At time ``t`` s: :func:`spot_into` into ``spot`` (6,), then the wrist of mocap body
    ``mocap`` into ``mocap_pos`` (nmocap, 3) m and ``mocap_quat`` (nmocap, 4): ``off`` m
    back from the spot along the normal, before ``approach`` s blended in from
    :data:`APPROACH_FROM_M` off; its +z along the normal."""
    spot_into(xmat, xpos, cuff, spot)
    sx, sy, sz = spot[0], spot[1], spot[2]
    nx, ny, nz = spot[3], spot[4], spot[5]
    rx, ry, rz = sx - nx * off, sy - ny * off, sz - nz * off
    if t < approach:
        # The person starts 40 cm off the spot and comes in along the normal, so the
        # hand never passes through the arm.
        fx = sx - nx * APPROACH_FROM_M
        fy = sy - ny * APPROACH_FROM_M
        fz = sz - nz * APPROACH_FROM_M
        a = t / approach
        b = 1.0 - a
        rx, ry, rz = b * fx + a * rx, b * fy + a * ry, b * fz + a * rz
    mocap_pos[mocap, 0] = rx
    mocap_pos[mocap, 1] = ry
    mocap_pos[mocap, 2] = rz
    quat_z_to_into(nx, ny, nz, mocap_quat[mocap])


def example() -> tuple[tuple[object, ...], tuple[object, ...]]:
    """Arguments of the types :class:`~safetouch.sim.human.HumanScript` passes (MjData's
    C-ordered float64 arrays, float64 vectors, Python ints and floats):
    ``(spot_into, place_hand)``'s."""
    xmat = np.eye(3).reshape(1, 9)
    xpos, v = np.zeros((1, 3)), np.array([1.0, 0.0, 0.0])
    axis = np.array([0.0, 0.0, 1.0])
    cuff = (0, v, axis, np.zeros(3), 0.05)
    return (
        (xmat, xpos, cuff, np.zeros(6)),
        (0.0, xmat, xpos, cuff, 0.08, 1.0, 0, np.zeros((1, 3)), np.zeros((1, 4)), np.zeros(6)),
    )


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) for the argument types the hand passes."""
    spot, place = example()
    spot_into(*spot)
    place_hand(*place)
