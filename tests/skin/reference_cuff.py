"""Test oracle: the numpy cuff geometry as it was before the compiled kernels.

Frozen copies of ``pad_surface``, ``surface_to_pad`` and ``SkinLayout.contacts`` (as a
function of the layout) from ``safetouch.skin.cuff`` at commit 931ca4b.
``test_cuff.py`` checks the compiled versions against them and
``benchmarks/bench_skin.py`` times them. Do not "fix" or speed up this file.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from safetouch.errors import SkinError
from safetouch.model.description import CuffSpec
from safetouch.skin.cuff import SkinContact, SkinLayout
from safetouch.skin.readings import PadArrays

FloatArray = npt.NDArray[np.float64]


def _check_cuff(cuff: CuffSpec) -> None:
    if cuff.pads_around < 1 or cuff.pads_along < 1:
        raise SkinError(f"cuff {cuff.name!r}: needs at least one pad around and along")


def pad_surface(
    cuff: CuffSpec, pad: npt.ArrayLike, u: npt.ArrayLike, v: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Points and inward normals of pad positions (vectorised).

    Args:
        cuff: the cuff.
        pad: (N,) pad indices within the cuff, in [0, pad_count).
        u: (N,) position across each pad (around), [0, 1].
        v: (N,) position along each pad (axial), [0, 1].

    Returns:
        ``(p_link, n_link)``, each (N, 3): points (m) and unit inward normals, link frame.

    Raises:
        SkinError: a pad index outside the cuff.
    """
    _check_cuff(cuff)
    k = np.atleast_1d(np.asarray(pad, dtype=np.int64))
    if k.size and (k.min() < 0 or k.max() >= cuff.pad_count):
        raise SkinError(f"cuff {cuff.name!r}: pad index outside 0…{cuff.pad_count - 1}")
    uu = np.atleast_1d(np.asarray(u, dtype=np.float64))
    vv = np.atleast_1d(np.asarray(v, dtype=np.float64))
    sector = k % cuff.pads_around
    ring = k // cuff.pads_around
    phi = (sector + uu) * (2.0 * np.pi / cuff.pads_around)
    s = (ring + vv) * (cuff.length / cuff.pads_along)
    side = np.cross(cuff.axis, cuff.zero)
    radial = np.cos(phi)[:, None] * cuff.zero + np.sin(phi)[:, None] * side
    p_link = cuff.origin + s[:, None] * cuff.axis + cuff.radius * radial
    return p_link, -radial


def surface_to_pad(
    cuff: CuffSpec, p_link: npt.ArrayLike
) -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    """The pad and (u, v) under points near the cuff surface (inverse of :func:`pad_surface`).

    Points are projected radially onto the cylinder; ``s`` is clipped to the cuff.

    Args:
        cuff: the cuff.
        p_link: (N, 3) points in the link frame (m), not on the axis.

    Returns:
        ``(pad, u, v)``, each (N,).
    """
    _check_cuff(cuff)
    p = np.atleast_2d(np.asarray(p_link, dtype=np.float64)) - cuff.origin
    side = np.cross(cuff.axis, cuff.zero)
    s = np.clip(p @ cuff.axis, 0.0, cuff.length)
    phi = np.mod(np.arctan2(p @ side, p @ cuff.zero), 2.0 * np.pi)
    a = phi / (2.0 * np.pi) * cuff.pads_around
    b = s / cuff.length * cuff.pads_along
    sector = np.minimum(np.floor(a), cuff.pads_around - 1)
    ring = np.minimum(np.floor(b), cuff.pads_along - 1)
    pad = (ring * cuff.pads_around + sector).astype(np.int64)
    return pad, np.clip(a - sector, 0.0, 1.0), np.clip(b - ring, 0.0, 1.0)


def contacts(layout: SkinLayout, readings: PadArrays, stamp: float) -> list[SkinContact]:
    """``SkinLayout.contacts`` as it was."""
    if readings.touched.shape[0] != layout.pad_count:
        raise SkinError(
            f"readings for {readings.touched.shape[0]} pads, layout has {layout.pad_count}"
        )
    hit = np.flatnonzero(readings.touched & (readings.fault == 0))
    out: list[SkinContact] = []
    if hit.size == 0:
        return out
    cuff_idx = layout.cuff_of_pad[hit]
    for ci in np.unique(cuff_idx).tolist():
        sel = hit[cuff_idx == ci]
        cuff = layout.cuffs[ci]
        pts, nrm = pad_surface(cuff, layout.local_pad[sel], readings.u[sel], readings.v[sel])
        forces = readings.force[sel].tolist()
        for j, bp in enumerate(sel.tolist()):
            out.append(SkinContact(cuff.name, cuff.link, pts[j], nrm[j], forces[j], bp, stamp))
    return out
