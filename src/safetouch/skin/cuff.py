"""Pads on cylindrical cuffs: (pad, u, v) → point and inward normal in the link frame.

A cuff (:class:`~safetouch.model.description.CuffSpec`) is the cylinder
``p_link(s, φ) = origin + s·axis + radius·(cos φ·zero + sin φ·(axis × zero))``,
``s ∈ [0, length]``, ``φ ∈ [0, 2π)``. Pad ``k`` of a cuff lies in sector
``k mod pads_around`` (around) and ring ``k div pads_around`` (along); within it::

    φ = (sector + u)·2π/pads_around        s = (ring + v)·length/pads_along

The inward normal is ``n_link = −(cos φ·zero + sin φ·(axis × zero))``. On a cylinder the
scalar pressure of a pad is a force along that normal (paper §2.2): the contact force
vector is ``force·n_link``, the direction in which the touch pushes the limb.

A board's pads are numbered cuff after cuff in the order of the robot description
(:class:`SkinLayout`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from safetouch.errors import SkinError
from safetouch.model.description import CuffSpec
from safetouch.skin.touch import PadArrays

if TYPE_CHECKING:
    from safetouch.model.robot import Robot

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SkinContact:
    """A touch on a cuff, in the link frame of the cuff's link.

    Attributes:
        cuff: cuff name.
        link: name of the link the cuff is mounted on (the frame of ``point``/``normal``).
        point: (3,) contact point ``p_link`` on the cuff surface (m).
        normal: (3,) unit inward surface normal (link frame); the force pushes along it.
        force: contact force magnitude (N), ≥ 0.
        pad: pad index on the board.
        stamp: board time of the frame the touch was measured in (s).
    """

    cuff: str
    link: str
    point: FloatArray
    normal: FloatArray
    force: float
    pad: int
    stamp: float

    @property
    def force_vector(self) -> FloatArray:
        """(3,) contact force ``force·normal`` in the link frame (N)."""
        return self.force * self.normal

    def in_base(self, T_base_link: npt.ArrayLike) -> BaseContact:
        """This contact expressed in the base frame.

        Args:
            T_base_link: (4, 4) transform of the cuff's link (link → base coordinates).
        """
        T = np.asarray(T_base_link, dtype=np.float64)
        if T.shape != (4, 4):
            raise SkinError(f"T_base_link: expected shape (4, 4), got {T.shape}")
        return BaseContact(self, T[:3, :3] @ self.point + T[:3, 3], T[:3, :3] @ self.normal)


@dataclass(frozen=True, eq=False)
class BaseContact:
    """A :class:`SkinContact` in the robot's base frame.

    Attributes:
        contact: the contact in link coordinates.
        point: (3,) ``p_base`` (m).
        normal: (3,) unit inward normal in base coordinates.
    """

    contact: SkinContact
    point: FloatArray
    normal: FloatArray

    @property
    def force_vector(self) -> FloatArray:
        """(3,) contact force in base coordinates (N)."""
        return self.contact.force * self.normal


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


@dataclass(frozen=True, eq=False)
class SkinLayout:
    """How a board's pads map onto cuffs: pads numbered cuff after cuff.

    Attributes:
        cuffs: the cuffs, in board order.
        cuff_of_pad: (P,) index into ``cuffs`` of each board pad.
        local_pad: (P,) pad index within its cuff.
    """

    cuffs: tuple[CuffSpec, ...]
    cuff_of_pad: npt.NDArray[np.int64]
    local_pad: npt.NDArray[np.int64]

    @staticmethod
    def from_cuffs(cuffs: Sequence[CuffSpec]) -> SkinLayout:
        """Layout of a board that covers ``cuffs`` in this order."""
        if not cuffs:
            raise SkinError("skin layout: no cuffs (the robot description has none)")
        for c in cuffs:
            _check_cuff(c)
        cuff_of = np.concatenate([np.full(c.pad_count, i) for i, c in enumerate(cuffs)])
        local = np.concatenate([np.arange(c.pad_count) for c in cuffs])
        return SkinLayout(tuple(cuffs), cuff_of.astype(np.int64), local.astype(np.int64))

    @property
    def pad_count(self) -> int:
        """Number of pads on the board."""
        return int(self.cuff_of_pad.shape[0])

    def board_pad(self, cuff: str | int, local_pad: int) -> int:
        """Board pad index of pad ``local_pad`` of a cuff (by name or index)."""
        ci = self._cuff_index(cuff)
        if not (0 <= local_pad < self.cuffs[ci].pad_count):
            raise SkinError(f"cuff {self.cuffs[ci].name!r}: no pad {local_pad}")
        return int(np.flatnonzero(self.cuff_of_pad == ci)[local_pad])

    def _cuff_index(self, cuff: str | int) -> int:
        if isinstance(cuff, int):
            if not (0 <= cuff < len(self.cuffs)):
                raise SkinError(f"cuff index {cuff}: layout has {len(self.cuffs)} cuffs")
            return cuff
        names = [c.name for c in self.cuffs]
        if cuff not in names:
            raise SkinError(f"cuff {cuff!r}: not in the layout (cuffs: {names})")
        return names.index(cuff)

    def contacts(self, readings: PadArrays, stamp: float) -> list[SkinContact]:
        """Contacts of the touched (and not faulty) pads of one frame.

        Args:
            readings: the touch decoder's output for the board's P pads.
            stamp: board time of the frame (s).
        """
        if readings.touched.shape[0] != self.pad_count:
            raise SkinError(
                f"readings for {readings.touched.shape[0]} pads, layout has {self.pad_count}"
            )
        hit = np.flatnonzero(readings.touched & (readings.fault == 0))
        out: list[SkinContact] = []
        if hit.size == 0:
            return out
        cuff_idx = self.cuff_of_pad[hit]
        for ci in np.unique(cuff_idx).tolist():
            sel = hit[cuff_idx == ci]
            cuff = self.cuffs[ci]
            pts, nrm = pad_surface(cuff, self.local_pad[sel], readings.u[sel], readings.v[sel])
            forces = readings.force[sel].tolist()
            for j, bp in enumerate(sel.tolist()):
                out.append(SkinContact(cuff.name, cuff.link, pts[j], nrm[j], forces[j], bp, stamp))
        return out


def contacts_in_base(
    contacts: Sequence[SkinContact], link_names: Sequence[str], T_base_links: npt.ArrayLike
) -> list[BaseContact]:
    """Express contacts in the base frame.

    Args:
        contacts: contacts in link coordinates.
        link_names: (n,) names of the links, in the order of ``T_base_links``.
        T_base_links: (n, 4, 4) link frames, e.g. ``robot.joint_frames(q)``.
    """
    T = np.asarray(T_base_links, dtype=np.float64)
    names = list(link_names)
    out = []
    for c in contacts:
        if c.link not in names:
            raise SkinError(f"contact on link {c.link!r}: not among the robot's links {names}")
        out.append(c.in_base(T[names.index(c.link)]))
    return out


def contacts_at_configuration(
    contacts: Sequence[SkinContact], robot: Robot, q: npt.ArrayLike
) -> list[BaseContact]:
    """Express contacts in the base frame of ``robot`` at joint configuration ``q`` (rad).

    ``robot`` is a :class:`safetouch.model.Robot` (``link_names``, ``joint_frames(q)``).
    """
    return contacts_in_base(contacts, robot.link_names, robot.joint_frames(q))
