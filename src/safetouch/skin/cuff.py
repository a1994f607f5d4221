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
(:class:`SkinLayout`). The formulas run compiled (:mod:`safetouch.skin.cuff_kernels`): a
single point costs about a microsecond, which matters per MuJoCo contact.
"""

from __future__ import annotations

import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.model.description import CuffSpec
from safetouch.skin.readings import PadArrays

if TYPE_CHECKING:
    from safetouch.model.robot import Robot

FloatArray = npt.NDArray[np.float64]
_BOOL = np.dtype(np.bool_)
_I64 = np.dtype(np.int64)
_F64 = np.dtype(np.float64)
_KERNELS = "safetouch.skin.cuff_kernels"


class CuffGeometry(NamedTuple):
    """C cuffs as the kernels read them (one row per cuff; the fields of
    :class:`~safetouch.model.description.CuffSpec`).

    Attributes:
        origin, axis, zero: (C, 3) the cylinder's origin (m), unit axis and zero direction
            (link frame).
        side: (C, 3) ``axis × zero``.
        length, radius: (C,) (m).
        around, along: (C,) int64 pads around and along.
    """

    origin: FloatArray
    axis: FloatArray
    zero: FloatArray
    side: FloatArray
    length: FloatArray
    radius: FloatArray
    around: npt.NDArray[np.int64]
    along: npt.NDArray[np.int64]


def cuff_geometry(cuffs: Sequence[CuffSpec]) -> CuffGeometry:
    """The :class:`CuffGeometry` of ``cuffs`` (checked: at least one pad around and along)."""
    for c in cuffs:
        _check_cuff(c)

    def rows(name: str) -> FloatArray:
        return np.array([np.asarray(getattr(c, name), dtype=np.float64) for c in cuffs])

    return CuffGeometry(
        rows("origin").reshape(-1, 3),
        rows("axis").reshape(-1, 3),
        rows("zero").reshape(-1, 3),
        np.array([np.cross(c.axis, c.zero) for c in cuffs], dtype=np.float64).reshape(-1, 3),
        rows("length"),
        rows("radius"),
        np.array([c.pads_around for c in cuffs], dtype=np.int64),
        np.array([c.pads_along for c in cuffs], dtype=np.int64),
    )


_GEOMETRY: weakref.WeakKeyDictionary[CuffSpec, tuple[Any, ...]] = weakref.WeakKeyDictionary()


def _geometry(cuff: CuffSpec) -> tuple[Any, ...]:
    """The cuff's :class:`CuffGeometry` (C = 1) as the kernels take it, a plain tuple of
    its fields (cached per cuff, CuffSpec is frozen)."""
    geo = _GEOMETRY.get(cuff)
    if geo is None:
        geo = _GEOMETRY[cuff] = tuple(cuff_geometry([cuff]))
    return geo


def _typed(a: npt.NDArray[Any], dtype: np.dtype[Any]) -> npt.NDArray[Any]:
    """``a`` as a writable C array of ``dtype`` (no copy if it already is one; the
    kernels are compiled for writable C arrays)."""
    if a.dtype is dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype, order="C")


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
    geo = _geometry(cuff)
    k = np.atleast_1d(np.asarray(pad, dtype=np.int64))
    if k.size and (k.min() < 0 or k.max() >= cuff.pad_count):
        raise SkinError(f"cuff {cuff.name!r}: pad index outside 0…{cuff.pad_count - 1}")
    uu = np.atleast_1d(np.asarray(u, dtype=np.float64))
    vv = np.atleast_1d(np.asarray(v, dtype=np.float64))
    k, uu, vv = (np.array(a, order="C") for a in np.broadcast_arrays(k, uu, vv))
    if k.ndim != 1:
        raise SkinError(f"pad_surface: pad, u, v must be 1-D, got shape {k.shape}")
    n = k.shape[0]
    pts = np.empty((n, 3))
    nrm = np.empty((n, 3))
    jit.kernels(_KERNELS).pad_surface(k, uu, vv, 0, pts, nrm, geo)
    return pts, nrm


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
    geo = _geometry(cuff)
    p = np.asarray(p_link, dtype=np.float64)
    if p.ndim < 2:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SkinError(f"p_link: expected points of shape (N, 3), got {p.shape}")
    p = _typed(p, _F64)
    n = p.shape[0]
    pad = np.empty(n, dtype=np.int64)
    u = np.empty(n)
    v = np.empty(n)
    if jit.kernels(_KERNELS).surface_to_pad(p, 0, pad, u, v, geo):
        warnings.warn("invalid value encountered in cast", RuntimeWarning, stacklevel=2)
    return pad, u, v


class LayoutKernels(NamedTuple):
    """The cuff kernels' compiled entry points for one :class:`SkinLayout`
    (:meth:`SkinLayout.kernels`): ``hits(touched, fault)``, ``contact_points(...)`` and
    ``surface_to_pad(points, c, pad, u, v, geometry)`` of
    :mod:`~safetouch.skin.cuff_kernels`, and ``geometry``, the layout's
    :class:`CuffGeometry` fields. Call them only with writable C arrays of the types
    the kernels document (there is no check)."""

    hits: Any
    contact_points: Any
    surface_to_pad: Any
    geometry: tuple[Any, ...]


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
        jit.warm_up(_KERNELS)  # compile or load the kernels now, not at the first contact
        layout = SkinLayout(tuple(cuffs), cuff_of.astype(np.int64), local.astype(np.int64))
        layout.kernels()  # and build their entry points
        return layout

    @property
    def pad_count(self) -> int:
        """Number of pads on the board."""
        return int(self.cuff_of_pad.shape[0])

    def board_pad(self, cuff: str | int, local_pad: int) -> int:
        """Board pad index of pad ``local_pad`` of a cuff (by name or index)."""
        ci = self._cuff_index(cuff)
        if not (0 <= local_pad < self.cuffs[ci].pad_count):
            raise SkinError(f"cuff {self.cuffs[ci].name!r}: no pad {local_pad}")
        pads = self.__dict__.get("_board_pads")  # per cuff, its board pads (cached)
        if pads is None:
            pads = [np.flatnonzero(self.cuff_of_pad == i) for i in range(len(self.cuffs))]
            object.__setattr__(self, "_board_pads", pads)
        return int(pads[ci][local_pad])

    def _cuff_index(self, cuff: str | int) -> int:
        if isinstance(cuff, int):
            if not (0 <= cuff < len(self.cuffs)):
                raise SkinError(f"cuff index {cuff}: layout has {len(self.cuffs)} cuffs")
            return cuff
        index = self.__dict__.get("_cuff_by_name")
        if index is None:  # the first cuff of each name, as list.index found it
            index = {}
            for i, c in enumerate(self.cuffs):
                index.setdefault(c.name, i)
            object.__setattr__(self, "_cuff_by_name", index)
        if cuff not in index:
            names = [c.name for c in self.cuffs]
            raise SkinError(f"cuff {cuff!r}: not in the layout (cuffs: {names})")
        return int(index[cuff])

    def kernels(self) -> LayoutKernels:
        """The compiled entry points of the cuff kernels for this layout's argument types
        and its cuffs' geometry, built once per layout (``jit.entry_point``: numba's
        dispatch would type the geometry tuple in Python on every call)."""
        cached = self.__dict__.get("_entry")
        if cached is None:
            k = jit.kernels(_KERNELS)
            geos = tuple(cuff_geometry(self.cuffs))
            p = self.pad_count
            no = np.zeros(p, dtype=np.bool_)
            f, z = np.zeros(p, dtype=np.int64), np.zeros(p)
            ids = (_typed(self.cuff_of_pad, _I64), _typed(self.local_pad, _I64))
            scratch = (np.empty(p, dtype=np.int64), np.empty((p, 3)), np.empty((p, 3)))
            where = (np.empty(1, dtype=np.int64), np.empty(1), np.empty(1))
            cached = LayoutKernels(
                jit.entry_point(k.hits, no, f),
                jit.entry_point(k.contact_points, no, f, z, z, *ids, *scratch, geos),
                jit.entry_point(k.surface_to_pad, np.zeros((1, 3)), 0, *where, geos),
                geos,
            )
            object.__setattr__(self, "_entry", cached)
        return cached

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
        if not readings.touched.any():  # nobody touches (the common case): no kernel call
            return []
        touched = _typed(readings.touched, _BOOL)
        fault = _typed(readings.fault, _I64)
        hits, points, _, geos = self.kernels()
        if not hits(touched, fault):
            return []
        p = self.pad_count
        order = np.empty(p, dtype=np.int64)
        pts = np.empty((p, 3))
        nrm = np.empty((p, 3))
        m = points(
            touched,
            fault,
            _typed(readings.u, _F64),
            _typed(readings.v, _F64),
            _typed(self.cuff_of_pad, _I64),
            _typed(self.local_pad, _I64),
            order,
            pts,
            nrm,
            geos,
        )
        return self.contacts_at(m, order, pts, nrm, readings.force, stamp)

    def contacts_at(
        self,
        m: int,
        order: npt.NDArray[np.int64],
        points: FloatArray,
        normals: FloatArray,
        force: FloatArray,
        stamp: float,
    ) -> list[SkinContact]:
        """The contacts of ``contact_points``' result (:mod:`~safetouch.skin.cuff_kernels`):
        its count ``m`` (≤ 0: none, or its error codes), the board pads ``order`` (P,) and
        their ``points`` and ``normals`` (≥ m, 3), in link coordinates (m; the contacts
        keep views of them), the pads' ``force`` (P,) (N), the frame's ``stamp`` (s).

        Raises:
            SkinError: a pad index outside its cuff (``contact_points``' error code).
        """
        if m <= 0:
            if m == 0:
                return []
            if m == -1 - len(self.cuffs):
                raise IndexError("tuple index out of range")
            cuff = self.cuffs[-1 - m]
            raise SkinError(f"cuff {cuff.name!r}: pad index outside 0…{cuff.pad_count - 1}")
        pads = order[:m].tolist()
        forces = force[order[:m]].tolist()
        cuffs = self.cuffs
        cuff_of = self.cuff_of_pad
        out = []
        for j, bp in enumerate(pads):
            cuff = cuffs[cuff_of[bp]]
            out.append(
                SkinContact(cuff.name, cuff.link, points[j], normals[j], forces[j], bp, stamp)
            )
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
