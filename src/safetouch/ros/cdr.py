"""CDR of the live nodes' per-period messages, written and read in a few microseconds.

The live nodes exchange four messages every control period (``/skin/board``,
``/joint_states``, ``/safetouch/skin_contacts``, ``/joint_command``). rosbags' generic
serialiser costs 0.1–0.4 ms per message in Python (a third of the whole period budget of
the issue-12 target), so these types are written (and the first three read) here directly, byte for
byte as rosbags (and so rmw_zenoh_cpp's Fast-CDR) writes them — the tests compare every
byte against rosbags, the oracle:

* ``sensor_msgs/msg/JointState``;
* ``std_msgs/msg/Float64MultiArray``;
* ``std_msgs/msg/Float64`` and ``geometry_msgs/msg/PointStamped`` (the sim's ground truth);
* ``std_msgs/msg/UInt8MultiArray``.

The format: XCDR1 little endian (encapsulation header ``00 01 00 00``), every primitive
aligned to its size counted from the end of that header; a string is its uint32 length
(with the NUL), its bytes and a NUL; a sequence its uint32 count and its elements.
A payload in another encapsulation (big endian) is read by rosbags instead.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from safetouch.errors import MessageError

#: The encapsulation header of little-endian plain CDR.
HEADER_LE = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")

#: One dimension of a ``std_msgs/MultiArrayLayout``: (label, size, stride).
Dimension = tuple[str, int, int]
#: A JointState's (t, names, position, velocity, effort).
JointStateFields = tuple[
    float, list[str], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]


class _Writer:
    """Appends CDR primitives to a buffer that starts with the encapsulation header."""

    __slots__ = ("buf",)

    def __init__(self, head: bytes = HEADER_LE) -> None:
        self.buf = bytearray(head)

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += bytes(pad)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def string(self, s: str) -> None:
        b = s.encode()
        self.u32(len(b) + 1)
        self.buf += b
        self.buf += b"\x00"

    def f64s(self, a: npt.NDArray[np.float64]) -> None:
        self.u32(a.size)
        if a.size:
            self.align(8)
            self.buf += a.astype("<f8", copy=False).tobytes()

    def layout(self, dims: Sequence[Dimension], offset: int) -> None:
        self.u32(len(dims))
        for label, size, stride in dims:
            self.string(label)
            self.u32(size)
            self.u32(stride)
        self.u32(offset)


class _Reader:
    """Reads CDR primitives from a little-endian payload (after its header)."""

    __slots__ = ("data", "pos", "what")

    def __init__(self, data: bytes | memoryview, what: str) -> None:
        if bytes(data[:2]) != HEADER_LE[:2]:
            raise MessageError(f"{what}: not little-endian CDR")
        self.data, self.pos, self.what = memoryview(data), 4, what

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise MessageError(f"{self.what}: truncated at byte {self.pos} of {len(self.data)}")

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def u32(self) -> int:
        self.align(4)
        self._need(4)
        (v,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(v)

    def string(self) -> str:
        n = self.u32()
        self._need(n)
        s = bytes(self.data[self.pos : self.pos + n - 1]).decode()
        self.pos += n
        return s

    def f64s(self) -> npt.NDArray[np.float64]:
        n = self.u32()
        if not n:
            return np.zeros(0)
        self.align(8)
        self._need(8 * n)
        a = np.frombuffer(self.data, "<f8", n, self.pos).astype(np.float64)
        self.pos += 8 * n
        return a

    def u8s(self) -> bytes:
        n = self.u32()
        self._need(n)
        out = bytes(self.data[self.pos : self.pos + n])
        self.pos += n
        return out

    def layout(self) -> tuple[list[Dimension], int]:
        dims = [(self.string(), self.u32(), self.u32()) for _ in range(self.u32())]
        return dims, self.u32()


def _stamp(t: float) -> bytes:
    ns = round(t * 1e9)
    if not (0 <= ns < 2**31 * 10**9):
        raise MessageError(f"t = {t}: a stamp must be a finite time in [0, 2^31) s")
    return _STAMP.pack(ns // 1_000_000_000, ns % 1_000_000_000)


@functools.lru_cache(maxsize=64)
def _names_block(frame_id: str, names: tuple[str, ...]) -> bytes:
    """The bytes of a JointState after its stamp up to its arrays (starts 8-aligned)."""
    w = _Writer(HEADER_LE + bytes(8))
    w.string(frame_id)
    w.u32(len(names))
    for n in names:
        w.string(n)
    return bytes(w.buf[12:])


_F64 = struct.Struct("<d")
_POINT = struct.Struct("<3d")


def float64(x: float) -> bytes:
    """The CDR of a ``std_msgs/msg/Float64`` (the header, then the 8-aligned double)."""
    return HEADER_LE + _F64.pack(x)


def point_stamped(t: float, frame_id: str, p: npt.ArrayLike) -> bytes:
    """The CDR of a ``geometry_msgs/msg/PointStamped`` at ``t`` (s) of the point ``p``
    (3,) m in ``frame_id`` — the bytes ``messages.serialize(messages.point_stamped(...))``
    gives.

    Raises:
        MessageError: ``p`` is not three finite numbers, or a bad stamp.
    """
    a = np.asarray(p, np.float64).ravel()
    if a.size != 3 or not np.isfinite(a).all():
        raise MessageError(f"point: expected three finite numbers, got {p!r}")
    w = _Writer(HEADER_LE + _stamp(t))
    w.string(frame_id)
    w.align(8)
    w.buf += _POINT.pack(*a.tolist())
    return bytes(w.buf)


def joint_array(x: npt.ArrayLike | None, n: int, what: str) -> npt.NDArray[np.float64]:
    """``x`` as a flat float64 array of ``n`` joint values (or none: empty).

    Raises:
        MessageError: another number of values.
    """
    if x is None:
        return np.zeros(0)
    a = np.ascontiguousarray(x, np.float64).ravel()
    if a.size not in (0, n):
        raise MessageError(f"{what}: {a.size} values for {n} joints")
    return a


def joint_state(
    t: float,
    names: Sequence[str],
    position: npt.ArrayLike | None = None,
    velocity: npt.ArrayLike | None = None,
    effort: npt.ArrayLike | None = None,
    frame_id: str = "",
) -> bytes:
    """The CDR of a ``sensor_msgs/msg/JointState`` at ``t`` (s): positions (rad),
    velocities (rad/s), efforts (N·m) of the joints ``names`` (a missing array empty) —
    the bytes rosbags serialises that message to (the tests' oracle). The one writer of
    joint states: the live nodes send it, bags hold it (``messages.serialize_series``).

    Raises:
        MessageError: an array whose length is not the joints', or a bad stamp.
    """
    n = len(names)
    block = _names_block(frame_id, tuple(names))
    parts = [HEADER_LE, _stamp(t), block]
    at = 8 + len(block)  # where the arrays start, counted from the end of the header
    for x, what in ((position, "position"), (velocity, "velocity"), (effort, "effort")):
        values = joint_array(x, n, what).tolist()
        pad4 = -at % 4
        at += pad4 + 4
        parts.append(bytes(pad4) + _U32.pack(len(values)))
        if values:  # packed by struct: a third of numpy's cost at these sizes
            pad8 = -at % 8
            parts.append(bytes(pad8) + struct.pack(f"<{len(values)}d", *values))
            at += pad8 + 8 * len(values)
    return b"".join(parts)


def read_joint_state(
    data: bytes | memoryview,
) -> JointStateFields:
    """``(t, names, position, velocity, effort)`` of a ``sensor_msgs/msg/JointState``
    (t in s; empty arrays where the message has none).

    Raises:
        MessageError: truncated bytes.
    """
    if bytes(data[:2]) != HEADER_LE[:2]:
        return _fallback_joint_state(data)
    return _read_joint_state(memoryview(data))


def _read_joint_state(
    d: memoryview,
) -> JointStateFields:
    # inlined (no method calls): this runs for every joint state and command
    size = len(d)
    try:
        sec, nsec = _STAMP.unpack_from(d, 4)
        (n,) = _U32.unpack_from(d, 12)
        pos = 16 + n + (-n % 4)  # past frame_id: its length, bytes and padding
        (count,) = _U32.unpack_from(d, pos)
        pos += 4
        names = []
        for _ in range(count):
            (n,) = _U32.unpack_from(d, pos)
            names.append(bytes(d[pos + 4 : pos + 3 + n]).decode())
            pos += 4 + n + (-n % 4)
        arrays = []
        for _ in range(3):
            pos += -pos % 4
            (n,) = _U32.unpack_from(d, pos)
            pos += 4
            if n:
                pos += -(pos - 4) % 8
            arrays.append(np.frombuffer(d, "<f8", n, pos).astype(np.float64))
            pos += 8 * n
    except (struct.error, ValueError) as err:
        raise MessageError(f"sensor_msgs/msg/JointState: {size} bytes truncated ({err})") from err
    return sec + 1e-9 * nsec, names, arrays[0], arrays[1], arrays[2]


def _fallback_joint_state(data: bytes | memoryview) -> JointStateFields:
    m = _rosbags(data, "sensor_msgs/msg/JointState")
    t = float(m.header.stamp.sec) + 1e-9 * float(m.header.stamp.nanosec)
    q, qd, eff = (np.array(a, np.float64) for a in (m.position, m.velocity, m.effort))
    return t, list(m.name), q, qd, eff


def _rosbags(data: bytes | memoryview, name: str) -> Any:
    """The message in ``data`` decoded by rosbags (a payload that is not little endian)."""
    from safetouch.ros import messages

    return messages.deserialize(data, name)


def float64_multi_array(
    data: npt.ArrayLike, dims: Sequence[Dimension] = (), data_offset: int = 0
) -> bytes:
    """The CDR of a ``std_msgs/msg/Float64MultiArray``: its layout (``dims`` as
    (label, size, stride), ``data_offset``) and the flattened ``data``."""
    head = _layout_head(tuple(dims), data_offset)
    if isinstance(data, list):  # a few numbers (a contact-free skin message): packed
        pad4 = -(len(head) - 4) % 4
        count = bytes(pad4) + _U32.pack(len(data))
        if not data:
            return head + count
        pad8 = bytes(-(len(head) + len(count) - 4) % 8)
        return b"".join((head, count, pad8, struct.pack(f"<{len(data)}d", *data)))
    w = _Writer(head)
    w.f64s(np.ascontiguousarray(data, np.float64).ravel())
    return bytes(w.buf)


@functools.lru_cache(maxsize=64)
def _layout_head(dims: tuple[Dimension, ...], data_offset: int) -> bytes:
    """The encapsulation header and a ``MultiArrayLayout``: the same for every message of
    one shape (the skin node's contacts: one per contact count), so written once."""
    w = _Writer()
    w.layout(dims, data_offset)
    return bytes(w.buf)


def read_float64_multi_array(
    data: bytes | memoryview,
) -> tuple[list[Dimension], int, npt.NDArray[np.float64]]:
    """``(dims, data_offset, data)`` of a ``std_msgs/msg/Float64MultiArray``.

    Raises:
        MessageError: truncated bytes.
    """
    if bytes(data[:2]) != HEADER_LE[:2]:
        m = _rosbags(data, "std_msgs/msg/Float64MultiArray")
        dims = [(d.label, int(d.size), int(d.stride)) for d in m.layout.dim]
        return dims, int(m.layout.data_offset), np.array(m.data, np.float64)
    known = _F64_LAYOUTS.get(len(data))
    if known is not None and data[: len(known[0])] == known[0]:
        prefix, dims, offset, n = known
        return list(dims), offset, np.frombuffer(data, "<f8", n, len(prefix)).astype(np.float64)
    r = _Reader(data, "std_msgs/msg/Float64MultiArray")
    dims, offset = r.layout()
    x = r.f64s()
    if len(_F64_LAYOUTS) >= _F64_LAYOUTS_MAX:
        _F64_LAYOUTS.clear()
    _F64_LAYOUTS[len(data)] = (bytes(data[: r.pos - 8 * x.size]), dims, offset, x.size)
    return dims, offset, x


#: The parsed head of the ``Float64MultiArray`` messages read so far, by message length:
#: (its bytes up to the data — layout, count, padding —, dims, data_offset, count). A
#: message whose first bytes equal a known head has that layout: one parse per shape (the
#: contacts of one contact and fault count), then a bytes compare (cold, the parse cost
#: ~50 µs of the controller's 0.1 ms skin callback).
_F64_LAYOUTS: dict[int, tuple[bytes, list[Dimension], int, int]] = {}
_F64_LAYOUTS_MAX = 64


def uint8_multi_array(raw: bytes, dims: Sequence[Dimension] = (), data_offset: int = 0) -> bytes:
    """The CDR of a ``std_msgs/msg/UInt8MultiArray`` holding the bytes ``raw``."""
    w = _Writer()
    w.layout(dims, data_offset)
    w.u32(len(raw))
    w.buf += raw
    return bytes(w.buf)


def read_uint8_multi_array(data: bytes | memoryview) -> bytes:
    """The data bytes of a ``std_msgs/msg/UInt8MultiArray``.

    Raises:
        MessageError: truncated bytes.
    """
    if bytes(data[:2]) != HEADER_LE[:2]:
        m = _rosbags(data, "std_msgs/msg/UInt8MultiArray")
        return bytes(np.asarray(m.data, np.uint8))
    r = _Reader(data, "std_msgs/msg/UInt8MultiArray")
    r.layout()
    return r.u8s()


__all__ = [
    "HEADER_LE",
    "Dimension",
    "JointStateFields",
    "float64_multi_array",
    "joint_array",
    "joint_state",
    "read_float64_multi_array",
    "read_joint_state",
    "read_uint8_multi_array",
    "uint8_multi_array",
]
