"""Compiled (numba) cuff geometry for :mod:`safetouch.skin.cuff`.

A cuff's geometry is one float64 row (``GEOMETRY_SIZE``): origin, axis, zero direction,
``side = axis × zero`` (computed once with ``np.cross``), length, radius, pads around and
along. The formulas are those of the module docstring of :mod:`safetouch.skin.cuff`, in
the numpy version's order of operations (dot products are summed left to right, where
numpy's ``@`` may use BLAS: the results agree to a few ulp). Imported on first use;
``cache=True``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ORIGIN, AXIS, ZERO, SIDE = 0, 3, 6, 9
LENGTH, RADIUS, AROUND, ALONG = 12, 13, 14, 15
GEOMETRY_SIZE = 16
INT64_MIN = np.iinfo(np.int64).min


@njit(cache=True, nogil=True, error_model="numpy")
def surface_to_pad(
    points: np.ndarray, geo: np.ndarray, pad: np.ndarray, u: np.ndarray, v: np.ndarray
) -> bool:
    """Pad and (u, v) under each of ``points`` (N, 3) into ``pad``, ``u``, ``v`` (N,).

    Returns True if a point was NaN (its pad is INT64_MIN and u, v are NaN, which is
    what numpy's cast gave).
    """
    length = geo[LENGTH]
    around = geo[AROUND]
    along = geo[ALONG]
    two_pi = 2.0 * np.pi
    nan_seen = False
    for i in range(points.shape[0]):
        p0 = points[i, 0] - geo[ORIGIN]
        p1 = points[i, 1] - geo[ORIGIN + 1]
        p2 = points[i, 2] - geo[ORIGIN + 2]
        s = p0 * geo[AXIS] + p1 * geo[AXIS + 1] + p2 * geo[AXIS + 2]
        if s < 0.0:
            s = 0.0
        elif s > length:
            s = length
        y = p0 * geo[SIDE] + p1 * geo[SIDE + 1] + p2 * geo[SIDE + 2]
        x = p0 * geo[ZERO] + p1 * geo[ZERO + 1] + p2 * geo[ZERO + 2]
        phi = np.fmod(math.atan2(y, x), two_pi)  # np.mod: the result takes the sign of 2π
        if phi < 0.0:
            phi += two_pi
        elif phi == 0.0:
            phi = 0.0
        a = phi / two_pi * around
        b = s / length * along
        sector = np.floor(a)  # np.minimum: NaN stays NaN
        if sector > around - 1:
            sector = around - 1
        ring = np.floor(b)
        if ring > along - 1:
            ring = along - 1
        k = ring * around + sector
        if k == k:
            pad[i] = np.int64(k)
        else:
            pad[i] = INT64_MIN
            nan_seen = True
        uu = a - sector
        vv = b - ring
        u[i] = 0.0 if uu < 0.0 else (1.0 if uu > 1.0 else uu)
        v[i] = 0.0 if vv < 0.0 else (1.0 if vv > 1.0 else vv)
    return nan_seen


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _point(
    geo: np.ndarray, k: int, u: float, v: float, out_p: np.ndarray, out_n: np.ndarray, j: int
) -> None:
    """Point and inward normal of position (u, v) on pad k of the cuff into row j."""
    around = np.int64(geo[AROUND])
    sector = k % around
    ring = k // around
    phi = (sector + u) * (2.0 * np.pi / around)
    s = (ring + v) * (geo[LENGTH] / geo[ALONG])
    c = math.cos(phi)
    sn = math.sin(phi)
    radius = geo[RADIUS]
    for d in range(3):
        radial = c * geo[ZERO + d] + sn * geo[SIDE + d]
        out_p[j, d] = geo[ORIGIN + d] + s * geo[AXIS + d] + radius * radial
        out_n[j, d] = -radial


@njit(cache=True, nogil=True, error_model="numpy")
def pad_surface(
    pad: np.ndarray, u: np.ndarray, v: np.ndarray, geo: np.ndarray, pts: np.ndarray, nrm: np.ndarray
) -> None:
    """Points and inward normals (N, 3) of positions (u, v) on pads ``pad`` (N,)."""
    for j in range(pad.shape[0]):
        _point(geo, pad[j], u[j], v[j], pts, nrm, j)


@njit(cache=True, nogil=True, error_model="numpy")
def hits(touched: np.ndarray, fault: np.ndarray) -> int:
    """Number of touched pads without a fault."""
    n = 0
    for i in range(touched.shape[0]):
        if touched[i] and fault[i] == 0:
            n += 1
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def contact_points(
    touched: np.ndarray,
    fault: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    cuff_of_pad: np.ndarray,
    local_pad: np.ndarray,
    geos: np.ndarray,
    order: np.ndarray,
    pts: np.ndarray,
    nrm: np.ndarray,
) -> int:
    """The touched, healthy pads of a frame: board pads, points and normals.

    Contacts are ordered cuff by cuff (ascending cuff index), then by board pad. Fills
    ``order`` (P,), ``pts`` and ``nrm`` (P, 3) and returns how many; ``-1 − c`` if a hit
    pad's local index lies outside its cuff ``c``, ``-1 − C`` if its cuff index is not
    one of the C cuffs.
    """
    p_count = touched.shape[0]
    n_cuffs = geos.shape[0]
    hits = 0
    for i in range(p_count):
        if touched[i] and fault[i] == 0:
            hits += 1
            c = cuff_of_pad[i]
            if c < 0 or c >= n_cuffs:
                return -1 - n_cuffs
    if hits == 0:
        return 0
    m = 0
    for c in range(n_cuffs):
        geo = geos[c]
        count = np.int64(geo[AROUND]) * np.int64(geo[ALONG])
        for i in range(p_count):
            if touched[i] and fault[i] == 0 and cuff_of_pad[i] == c:
                k = local_pad[i]
                if k < 0 or k >= count:
                    return -1 - c
                _point(geo, k, u[i], v[i], pts, nrm, m)
                order[m] = i
                m += 1
    return m


def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types of
    :mod:`safetouch.skin.cuff`, at import rather than at the first contact."""
    geo = np.zeros(GEOMETRY_SIZE)
    geo[AXIS + 2] = geo[ZERO] = geo[SIDE + 1] = geo[LENGTH] = geo[RADIUS] = 1.0
    geo[AROUND] = geo[ALONG] = 1.0
    i = np.zeros(1, dtype=np.int64)
    f = np.zeros(1)
    surface_to_pad(np.ones((1, 3)), geo, i, f, f.copy())
    hits(np.ones(1, dtype=np.bool_), i)
    pad_surface(i, f, f.copy(), geo, np.empty((1, 3)), np.empty((1, 3)))
    contact_points(
        np.ones(1, dtype=np.bool_),
        i,
        f,
        f.copy(),
        i.copy(),
        i.copy(),
        geo[None].copy(),
        i.copy(),
        np.empty((1, 3)),
        np.empty((1, 3)),
    )


_warm_up()
