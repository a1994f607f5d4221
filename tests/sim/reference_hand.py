"""The Python scalar formulation of the scripted hand's geometry: the oracle of
:mod:`safetouch.sim.hand_kernels` (what ``HumanScript`` ran before)."""

from __future__ import annotations

import math

import numpy as np

Vec3 = tuple[float, float, float]


def quat_z_to(d: Vec3) -> np.ndarray:
    """Quaternion (w, x, y, z) rotating +z onto the unit vector d."""
    dx, dy, c = float(d[0]), float(d[1]), float(d[2])
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    # q ∝ (1 + z·d, z × d) with z × d = (−d_y, d_x, 0)
    w = 1.0 + c
    s = 1.0 / math.sqrt(w * w + dx * dx + dy * dy)
    return np.array([w * s, -dy * s, dx * s, 0.0])


def spot(
    xmat: np.ndarray,
    xpos: np.ndarray,
    direction: Vec3,
    axis: Vec3,
    spot_axis: Vec3,
    radius: float,
) -> tuple[Vec3, Vec3]:
    """Spot on the cuff surface and the inward normal there, world frame (m; unit), of
    a cuff whose body has rotation ``xmat`` (9,) and origin ``xpos`` (3,)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = xmat.tolist()
    dx, dy, dz = direction
    ax, ay, az = axis
    lx = r00 * dx + r10 * dy + r20 * dz
    ly = r01 * dx + r11 * dy + r21 * dz
    lz = r02 * dx + r12 * dy + r22 * dz
    along = lx * ax + ly * ay + lz * az
    lx, ly, lz = lx - along * ax, ly - along * ay, lz - along * az
    k = 1.0 / math.sqrt(lx * lx + ly * ly + lz * lz)
    ix, iy, iz = lx * k, ly * k, lz * k
    cx, cy, cz = spot_axis
    r = radius
    px, py, pz = cx - r * ix, cy - r * iy, cz - r * iz
    ox, oy, oz = xpos.tolist()
    p = (
        r00 * px + r01 * py + r02 * pz + ox,
        r10 * px + r11 * py + r12 * pz + oy,
        r20 * px + r21 * py + r22 * pz + oz,
    )
    inward = (
        r00 * ix + r01 * iy + r02 * iz,
        r10 * ix + r11 * iy + r12 * iz,
        r20 * ix + r21 * iy + r22 * iz,
    )
    return p, inward


def wrist(p: Vec3, inward: Vec3, off: float, t: float, approach: float) -> Vec3:
    """The wrist's position (m): ``off`` back from the spot ``p`` along ``inward``,
    before ``approach`` s blended in from 0.4 m off."""
    (sx, sy, sz), (nx, ny, nz) = p, inward
    rest = (sx - nx * off, sy - ny * off, sz - nz * off)
    if t < approach:
        far = (sx - nx * 0.4, sy - ny * 0.4, sz - nz * 0.4)
        a = t / approach
        b = 1 - a
        rest = (b * far[0] + a * rest[0], b * far[1] + a * rest[1], b * far[2] + a * rest[2])
    return rest
