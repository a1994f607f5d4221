"""Compiled (numba) cuff geometry for :mod:`safetouch.skin.cuff`.

The cuffs' geometry comes as ``cuffs``, a :class:`~safetouch.skin.cuff.CuffGeometry` as a
plain tuple of its fields, rebuilt inside with ``CuffGeometry(*cuffs)`` (numba's dispatcher
types a plain tuple on its fast path, a NamedTuple on a slower one; C cuffs stacked:
origin, axis, zero direction, ``side = axis × zero`` computed once with ``np.cross``,
length, radius, pads around and along); a kernel is told which cuff ``c``. The formulas
are those of the module docstring of :mod:`safetouch.skin.cuff`, in the numpy version's order of
operations (dot products are summed left to right, where numpy's ``@`` may use BLAS: the
results agree to a few ulp; the numpy version is the test oracle in
``tests/skin/reference_cuff.py``). Loaded through :func:`safetouch.jit.kernels`;
:meth:`~safetouch.skin.cuff.SkinLayout.from_cuffs` runs the warm-up.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.cuff import CuffGeometry

INT64_MIN = np.iinfo(np.int64).min


@kernel
def surface_to_pad(
    points: np.ndarray,
    c: int,
    pad: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    cuffs: Any,
) -> bool:
    """Pad and (u, v) of cuff ``c`` under each of ``points`` (N, 3) into ``pad``, ``u``,
    ``v`` (N,).

    Returns True if a point was NaN (its pad is INT64_MIN and u, v are NaN, which is
    what numpy's cast gave).
    """
    geo = CuffGeometry(*cuffs)
    length = geo.length[c]
    around = geo.around[c]
    along = geo.along[c]
    origin = geo.origin[c]
    axis = geo.axis[c]
    zero = geo.zero[c]
    side = geo.side[c]
    two_pi = 2.0 * np.pi
    nan_seen = False
    for i in range(points.shape[0]):
        p0 = points[i, 0] - origin[0]
        p1 = points[i, 1] - origin[1]
        p2 = points[i, 2] - origin[2]
        s = p0 * axis[0] + p1 * axis[1] + p2 * axis[2]
        if s < 0.0:
            s = 0.0
        elif s > length:
            s = length
        y = p0 * side[0] + p1 * side[1] + p2 * side[2]
        x = p0 * zero[0] + p1 * zero[1] + p2 * zero[2]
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


@kernel
def _point(
    geo: CuffGeometry,
    c: int,
    k: int,
    u: float,
    v: float,
    out_p: np.ndarray,
    out_n: np.ndarray,
    j: int,
) -> None:
    """Point and inward normal of position (u, v) on pad k of cuff c into row j."""
    around = geo.around[c]
    sector = k % around
    ring = k // around
    phi = (sector + u) * (2.0 * np.pi / around)
    s = (ring + v) * (geo.length[c] / np.float64(geo.along[c]))
    cs = math.cos(phi)
    sn = math.sin(phi)
    radius = geo.radius[c]
    for d in range(3):
        radial = cs * geo.zero[c, d] + sn * geo.side[c, d]
        out_p[j, d] = geo.origin[c, d] + s * geo.axis[c, d] + radius * radial
        out_n[j, d] = -radial


@kernel
def pad_surface(
    pad: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    c: int,
    pts: np.ndarray,
    nrm: np.ndarray,
    cuffs: Any,
) -> None:
    """Points and inward normals (N, 3) of positions (u, v) on pads ``pad`` (N,) of cuff c."""
    geo = CuffGeometry(*cuffs)
    for j in range(pad.shape[0]):
        _point(geo, c, pad[j], u[j], v[j], pts, nrm, j)


@kernel
def hits(touched: np.ndarray, fault: np.ndarray) -> int:
    """Number of touched pads without a fault."""
    n = 0
    for i in range(touched.shape[0]):
        if touched[i] and fault[i] == 0:
            n += 1
    return n


@kernel
def contact_points(
    touched: np.ndarray,
    fault: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    cuff_of_pad: np.ndarray,
    local_pad: np.ndarray,
    order: np.ndarray,
    pts: np.ndarray,
    nrm: np.ndarray,
    cuffs: Any,
) -> int:
    """The touched, healthy pads of a frame: board pads, points and normals.

    Contacts are ordered cuff by cuff (ascending cuff index), then by board pad. Fills
    ``order`` (P,), ``pts`` and ``nrm`` (P, 3) and returns how many; ``-1 − c`` if a hit
    pad's local index lies outside its cuff ``c``, ``-1 − C`` if its cuff index is not
    one of the C cuffs.
    """
    geo = CuffGeometry(*cuffs)
    p_count = touched.shape[0]
    n_cuffs = geo.length.shape[0]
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
        count = geo.around[c] * geo.along[c]
        for i in range(p_count):
            if touched[i] and fault[i] == 0 and cuff_of_pad[i] == c:
                k = local_pad[i]
                if k < 0 or k >= count:
                    return -1 - c
                _point(geo, c, k, u[i], v[i], pts, nrm, m)
                order[m] = i
                m += 1
    return m


def warm_up_geometry() -> tuple[Any, ...]:
    """One cuff of one pad as the kernels take it (the fields of a :class:`CuffGeometry`):
    the argument types the cuff kernels are warmed up with."""
    e = np.eye(3)
    one = np.ones(1)
    n1 = np.ones(1, dtype=np.int64)
    geo = CuffGeometry(
        np.zeros((1, 3)), e[2:].copy(), e[:1].copy(), e[1:2].copy(), one, one.copy(), n1, n1.copy()
    )
    return tuple(geo)


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types of
    :mod:`safetouch.skin.cuff`."""
    i = np.zeros(1, dtype=np.int64)
    f = np.zeros(1)
    cuffs = warm_up_geometry()
    surface_to_pad(np.ones((1, 3)), 0, i, f, f.copy(), cuffs)
    hits(np.ones(1, dtype=np.bool_), i)
    pad_surface(i, f, f.copy(), 0, np.empty((1, 3)), np.empty((1, 3)), cuffs)
    contact_points(
        np.ones(1, dtype=np.bool_),
        i,
        f,
        f.copy(),
        i.copy(),
        i.copy(),
        i.copy(),
        np.empty((1, 3)),
        np.empty((1, 3)),
        cuffs,
    )
