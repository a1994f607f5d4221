"""ROS 2 messages: the one place safetouch values become ROS 2 Jazzy messages and bytes.

Messages are the dataclasses of rosbags' typestore for ROS 2 Jazzy
(``rosbags.typesys.get_typestore(Stores.ROS2_JAZZY)``, loaded once on first use, about
1 s). Builders are small pure functions from safetouch values (SI units, radians, sim
time in s, ``T_a_b`` poses) to message objects; :func:`serialize` turns a message into its
CDR bytes (little endian, with the 4-byte encapsulation header, as on the wire and in a
bag) and :func:`serialize_series` does the same for a whole time series of fixed-layout
messages at once (a byte template with the numbers patched in by numpy). The live nodes'
per-period messages (``sensor_msgs/msg/JointState`` among them) are written by
:mod:`safetouch.ros.cdr` instead, byte for byte the same; :func:`serialize_series` takes
those writers too, so a bag's joint states come from the same writer as the wire's.

Names for the wire: :func:`type_name` (``sensor_msgs/msg/JointState``),
:func:`dds_type_name` (``sensor_msgs::msg::dds_::JointState_``, as in rmw_zenoh's key
expressions) and :func:`type_hash` (``RIHS01_<64 hex>``, the type description hash).

Conventions: stamps are ``builtin_interfaces/Time`` from sim time ``t`` (s, ≥ 0);
transforms carry quaternions as (x, y, z, w); forces in N, torques in N·m, lengths in m.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from safetouch.errors import MessageError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: A ROS 2 message object (a rosbags dataclass).
Message = Any

#: ``diagnostic_msgs/DiagnosticStatus`` levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3

#: The ROS 2 types this module builds.
TYPES = (
    "builtin_interfaces/msg/Time",
    "std_msgs/msg/Header",
    "std_msgs/msg/String",
    "std_msgs/msg/Float64",
    "std_msgs/msg/Float64MultiArray",
    "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/Transform",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
    "geometry_msgs/msg/WrenchStamped",
    "geometry_msgs/msg/PointStamped",
    "visualization_msgs/msg/Marker",
    "visualization_msgs/msg/MarkerArray",
    "diagnostic_msgs/msg/DiagnosticStatus",
    "diagnostic_msgs/msg/DiagnosticArray",
)


@functools.cache
def typestore() -> Typestore:
    """rosbags' typestore for ROS 2 Jazzy (loaded once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _cls(name: str) -> Any:
    return typestore().types[name]


# --- names and hashes -----------------------------------------------------------------


def type_name(msg: Message | type | str) -> str:
    """The ROS 2 type name of a message, a message class or a type name, e.g.
    ``sensor_msgs/msg/JointState``."""
    if isinstance(msg, str):
        name = msg
    else:
        name = getattr(msg, "__msgtype__", "")
    if name not in typestore().types:
        raise MessageError(f"type {name or msg!r}: not a ROS 2 Jazzy message type")
    return str(name)


def dds_type_name(msg: Message | type | str) -> str:
    """The DDS-mangled type name rmw implementations use, e.g.
    ``sensor_msgs::msg::dds_::JointState_``."""
    pkg, kind, leaf = type_name(msg).split("/")
    return f"{pkg}::{kind}::dds_::{leaf}_"


@functools.cache
def _hash(name: str) -> str:
    return str(typestore().hash_rihs01(name))


def type_hash(msg: Message | type | str) -> str:
    """The RIHS01 type description hash, ``RIHS01_<64 lowercase hex>`` (REP 2011)."""
    return _hash(type_name(msg))


def message_definition(msg: Message | type | str) -> str:
    """The concatenated ``.msg`` definition (ros2msg, as in an MCAP schema)."""
    text, _ = typestore().generate_msgdef(type_name(msg), ros_version=2)
    return str(text)


# --- bytes ----------------------------------------------------------------------------


def serialize(msg: Message) -> bytes:
    """The CDR bytes of ``msg`` (little endian, with the encapsulation header)."""
    return bytes(typestore().serialize_cdr(msg, type_name(msg)))


def deserialize(data: bytes | memoryview, name: str) -> Message:
    """The message of type ``name`` that the CDR bytes ``data`` hold."""
    try:
        return typestore().deserialize_cdr(data, type_name(name))
    except MessageError:
        raise
    except Exception as err:  # rosbags raises assorted errors on malformed bytes
        raise MessageError(f"{name}: cannot decode {len(data)} bytes: {err}") from err


# --- stamps and poses -----------------------------------------------------------------


def _finite_time(t: float) -> float:
    x = float(t)
    if not (math.isfinite(x) and x >= 0.0):
        raise MessageError(f"t = {t}: a stamp must be a finite time ≥ 0 (s)")
    return x


def stamps(t: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """(..., 2) ``[sec, nanosec]`` of the times ``t`` (s, finite, ≥ 0), rounded to 1 ns."""
    ns = np.rint(np.asarray(t, np.float64) * 1e9)
    if not (np.all(np.isfinite(ns)) and np.all(ns >= 0) and np.all(ns < 2**31 * 1e9)):
        raise MessageError("t: stamps must be finite times in [0, 2^31) s")
    ns_i = ns.astype(np.int64)
    return np.stack([ns_i // 1_000_000_000, ns_i % 1_000_000_000], axis=-1)


def nanoseconds(t: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """The times ``t`` (s) as integer nanoseconds (the bag's log times)."""
    s = stamps(t)
    return s[..., 0] * 1_000_000_000 + s[..., 1]


def stamp(t: float | Message) -> Message:
    """``builtin_interfaces/Time`` of sim time ``t`` (s); a Time passes through."""
    if getattr(t, "__msgtype__", None) == "builtin_interfaces/msg/Time":
        return t
    sec, nsec = stamps(_finite_time(t)).tolist()
    return _cls("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)


def header(t: float | Message, frame_id: str = "") -> Message:
    """``std_msgs/Header`` at sim time ``t`` (s) in frame ``frame_id``."""
    return _cls("std_msgs/msg/Header")(stamp=stamp(t), frame_id=str(frame_id))


def quaternions_xyzw(R: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(..., 4) unit quaternions (x, y, z, w), w ≥ 0, of the rotations ``R`` (..., 3, 3)."""
    R = np.asarray(R, np.float64)
    if R.shape[-2:] != (3, 3):
        raise MessageError(f"R: expected shape (..., 3, 3), got {R.shape}")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Shepperd: 4 q_i² from the diagonal; the largest one is computed directly, the
    # others from the off-diagonal sums and differences (well conditioned everywhere).
    sq = np.stack(
        [1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22],
        axis=-1,
    )
    big = np.argmax(sq, axis=-1)[..., None]
    d = 0.5 * np.sqrt(np.maximum(np.take_along_axis(sq, big, -1)[..., 0], 1e-300))
    s = 0.25 / d
    a, b, c = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    e, f, g = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    cand = np.stack(
        [
            np.stack([d, e * s, f * s, a * s], -1),  # x largest
            np.stack([e * s, d, g * s, b * s], -1),  # y largest
            np.stack([f * s, g * s, d, c * s], -1),  # z largest
            np.stack([a * s, b * s, c * s, d], -1),  # w largest
        ],
        axis=-2,
    )
    q = np.take_along_axis(cand, big[..., None], -2)[..., 0, :]
    q = np.where(q[..., 3:] < 0, -q, q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def vector3(v: npt.ArrayLike) -> Message:
    """``geometry_msgs/Vector3`` of a (3,) vector."""
    x, y, z = _vec(v, 3, "vector")
    return _cls("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)


def point(p: npt.ArrayLike) -> Message:
    """``geometry_msgs/Point`` of a (3,) position (m)."""
    x, y, z = _vec(p, 3, "point")
    return _cls("geometry_msgs/msg/Point")(x=x, y=y, z=z)


def _vec(v: npt.ArrayLike, n: int, what: str) -> list[float]:
    a = np.asarray(v, np.float64)
    if a.shape != (n,):
        raise MessageError(f"{what}: expected shape ({n},), got {a.shape}")
    return [float(x) for x in a]


def transform(translation: npt.ArrayLike, rotation_xyzw: npt.ArrayLike) -> Message:
    """``geometry_msgs/Transform`` from a (3,) translation (m) and a (4,) quaternion
    (x, y, z, w)."""
    x, y, z, w = _vec(rotation_xyzw, 4, "rotation")
    q = _cls("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)
    return _cls("geometry_msgs/msg/Transform")(translation=vector3(translation), rotation=q)


def transform_from_matrix(T: npt.ArrayLike) -> Message:
    """``geometry_msgs/Transform`` of a (4, 4) homogeneous transform."""
    T = np.asarray(T, np.float64)
    if T.shape != (4, 4):
        raise MessageError(f"T: expected shape (4, 4), got {T.shape}")
    return transform(T[:3, 3], quaternions_xyzw(T[:3, :3]))


def relative_frames(
    T_root_link: npt.ArrayLike, parents: Sequence[int]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Each link's pose in its parent link: ``T_parent_link = T_root_parent⁻¹ T_root_link``.

    Args:
        T_root_link: (..., k, 4, 4) link poses in the root frame.
        parents: (k,) index of each link's parent among the k links, -1 for the root.

    Returns:
        (..., k, 3) translations (m) and (..., k, 4) quaternions (x, y, z, w).
    """
    T = np.asarray(T_root_link, np.float64)
    k = len(parents)
    if T.shape[-3:] != (k, 4, 4):
        raise MessageError(f"T_root_link: expected shape (..., {k}, 4, 4), got {T.shape}")
    P = np.broadcast_to(np.eye(4), T.shape).copy()
    idx = np.asarray(parents, int)
    has = idx >= 0
    P[..., has, :, :] = T[..., idx[has], :, :]
    R_p = P[..., :3, :3]
    R_rel = np.swapaxes(R_p, -1, -2) @ T[..., :3, :3]
    t_rel = np.einsum("...ji,...j->...i", R_p, T[..., :3, 3] - P[..., :3, 3])
    return t_rel, quaternions_xyzw(R_rel)


# --- message builders -----------------------------------------------------------------


def string(text: str) -> Message:
    """``std_msgs/String``."""
    return _cls("std_msgs/msg/String")(data=str(text))


def float64(x: float) -> Message:
    """``std_msgs/Float64``."""
    return _cls("std_msgs/msg/Float64")(data=float(x))


def float64_multi_array(data: npt.ArrayLike, label: str = "") -> Message:
    """``std_msgs/Float64MultiArray`` of a 1-D array (one dimension named ``label``)."""
    a = np.ascontiguousarray(data, np.float64)
    if a.ndim != 1:
        raise MessageError(f"data: expected a 1-D array, got shape {a.shape}")
    dim = _cls("std_msgs/msg/MultiArrayDimension")(label=str(label), size=a.size, stride=a.size)
    layout = _cls("std_msgs/msg/MultiArrayLayout")(dim=[dim], data_offset=0)
    return _cls("std_msgs/msg/Float64MultiArray")(layout=layout, data=a)


def tf_message(
    t: float | Message,
    parents: Sequence[str],
    children: Sequence[str],
    translations: npt.ArrayLike,
    rotations_xyzw: npt.ArrayLike,
) -> Message:
    """``tf2_msgs/TFMessage``: transform i maps ``children[i]`` coordinates to
    ``parents[i]`` coordinates; translations (k, 3) m, rotations (k, 4) (x, y, z, w)."""
    tr = np.asarray(translations, np.float64)
    rot = np.asarray(rotations_xyzw, np.float64)
    k = len(children)
    if len(parents) != k or tr.shape != (k, 3) or rot.shape != (k, 4):
        raise MessageError(
            f"tf: {len(parents)} parents, {k} children, translations {tr.shape}, "
            f"rotations {rot.shape}: expected k, k, (k, 3), (k, 4)"
        )
    ts = stamp(t)
    out = [
        _cls("geometry_msgs/msg/TransformStamped")(
            header=header(ts, parents[i]),
            child_frame_id=str(children[i]),
            transform=transform(tr[i], rot[i]),
        )
        for i in range(k)
    ]
    return _cls("tf2_msgs/msg/TFMessage")(transforms=out)


def tf_from_link_frames(
    t: float | Message,
    T_root_link: npt.ArrayLike,
    children: Sequence[str],
    parents: Sequence[str],
) -> Message:
    """``tf2_msgs/TFMessage`` from (k, 4, 4) link poses in the root frame: each link's
    transform relative to its parent (``parents[i]`` is a name in ``children`` or the
    root frame's name), as robot_state_publisher sends them from the URDF's tree."""
    index = {c: i for i, c in enumerate(children)}
    tr, rot = relative_frames(T_root_link, [index.get(p, -1) for p in parents])
    return tf_message(t, parents, children, tr, rot)


def wrench_stamped(
    t: float | Message, frame_id: str, force: npt.ArrayLike, torque: npt.ArrayLike
) -> Message:
    """``geometry_msgs/WrenchStamped``: force (3,) N and torque (3,) N·m in ``frame_id``."""
    wrench = _cls("geometry_msgs/msg/Wrench")(force=vector3(force), torque=vector3(torque))
    return _cls("geometry_msgs/msg/WrenchStamped")(header=header(t, frame_id), wrench=wrench)


def point_stamped(t: float | Message, frame_id: str, position: npt.ArrayLike) -> Message:
    """``geometry_msgs/PointStamped``: a (3,) position (m) in ``frame_id``."""
    return _cls("geometry_msgs/msg/PointStamped")(header=header(t, frame_id), point=point(position))


#: Arrow length per newton of contact force (m/N) and the arrows' look.
ARROW_M_PER_N = 0.01
ARROW_SHAFT_M, ARROW_HEAD_M = 0.008, 0.016
ARROW_RGBA = (1.0, 0.25, 0.1, 1.0)


def _marker(t: Message, frame_id: str, ns: str, mid: int, kind: int, action: int) -> Message:
    Marker = _cls("visualization_msgs/msg/Marker")
    pose = _cls("geometry_msgs/msg/Pose")(
        position=point(np.zeros(3)),
        orientation=_cls("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0),
    )
    return Marker(
        header=header(t, frame_id),
        ns=ns,
        id=mid,
        type=kind,
        action=action,
        pose=pose,
        scale=vector3([ARROW_SHAFT_M, ARROW_HEAD_M, ARROW_HEAD_M]),
        color=_cls("std_msgs/msg/ColorRGBA")(*ARROW_RGBA),
        lifetime=_cls("builtin_interfaces/msg/Duration")(sec=0, nanosec=0),
        frame_locked=True,
        points=[],
        colors=[],
        texture_resource="",
        texture=_cls("sensor_msgs/msg/CompressedImage")(
            header=header(0.0), format="", data=np.zeros(0, np.uint8)
        ),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=_cls("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )


def arrow_markers(
    t: float | Message,
    frame_ids: Sequence[str],
    tails: npt.ArrayLike,
    tips: npt.ArrayLike,
    ns: str = "skin",
) -> Message:
    """``visualization_msgs/MarkerArray``: a DELETEALL, then ARROW i from ``tails[i]`` to
    ``tips[i]`` (m) in frame ``frame_ids[i]``; no arrows gives just the DELETEALL (the
    arrows of the previous message vanish)."""
    a = np.asarray(tails, np.float64).reshape(-1, 3)
    b = np.asarray(tips, np.float64).reshape(-1, 3)
    if len(a) != len(b) or len(frame_ids) != len(a):
        raise MessageError(
            f"arrows: {len(frame_ids)} frames, {len(a)} tails, {len(b)} tips: must match"
        )
    Marker = _cls("visualization_msgs/msg/Marker")
    ts = stamp(t)
    out = [_marker(ts, "", ns, 0, Marker.ARROW, Marker.DELETEALL)]
    for i in range(len(a)):
        m = _marker(ts, frame_ids[i], ns, i, Marker.ARROW, Marker.ADD)
        m.points = [point(a[i]), point(b[i])]
        out.append(m)
    return _cls("visualization_msgs/msg/MarkerArray")(markers=out)


def contact_arrows(
    t: float | Message,
    frame_ids: Sequence[str],
    points: npt.ArrayLike,
    forces: npt.ArrayLike,
    ns: str = "skin",
    scale: float = ARROW_M_PER_N,
) -> Message:
    """:func:`arrow_markers` of skin contacts: arrow i ends at ``points[i]`` (m) in
    ``frame_ids[i]``, pointing along the force ``forces[i]`` (N) that pushes on the
    surface there, ``scale`` m/N long."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    f = np.asarray(forces, np.float64).reshape(-1, 3)
    if len(p) != len(f):
        raise MessageError(f"contacts: {len(p)} points, {len(f)} forces: must match")
    return arrow_markers(t, frame_ids, p - scale * f, p, ns)


def diagnostic_status(
    name: str,
    level: int,
    message: str,
    values: Mapping[str, object] | None = None,
    hardware_id: str = "",
) -> Message:
    """``diagnostic_msgs/DiagnosticStatus``: ``level`` one of OK, WARN, ERROR, STALE;
    ``values`` become key/value strings (floats with repr precision)."""
    if level not in (OK, WARN, ERROR, STALE):
        raise MessageError(f"level = {level}: must be OK 0, WARN 1, ERROR 2 or STALE 3")
    KeyValue = _cls("diagnostic_msgs/msg/KeyValue")
    kv = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    return _cls("diagnostic_msgs/msg/DiagnosticStatus")(
        level=level, name=str(name), message=str(message), hardware_id=hardware_id, values=kv
    )


def diagnostic_array(t: float | Message, statuses: Sequence[Message]) -> Message:
    """``diagnostic_msgs/DiagnosticArray`` at ``t`` (s)."""
    return _cls("diagnostic_msgs/msg/DiagnosticArray")(header=header(t), status=list(statuses))


# --- many messages at once ------------------------------------------------------------

#: Marker patterns that stand for the numbers of a template (never valid data values:
#: floats near 1e300; a stamp of 23294 s with an odd nanosecond count, given to the
#: builder as the time ``_MARK_T`` (s), exact to the nanosecond in a float64).
_FLOAT_MARK = 0x7E5A_0000_0000_00A5
_MARK_SEC, _MARK_NSEC = 0x5AFE, 0x3A1B_2C3D
_MARK_T = _MARK_SEC + _MARK_NSEC * 1e-9


def _float_marks(first: int, shape: tuple[int, ...]) -> npt.NDArray[np.float64]:
    n = int(np.prod(shape, dtype=int))
    bits = _FLOAT_MARK + (np.arange(first, first + n, dtype=np.uint64) << np.uint64(8))
    return bits.astype(np.uint64).view(np.float64).reshape(shape)


def _find_all(data: bytes, pattern: bytes) -> list[int]:
    out, at = [], data.find(pattern)
    while at >= 0:
        out.append(at)
        at = data.find(pattern, at + 1)
    return out


def serialize_series(
    build: Callable[..., Message | bytes],
    columns: Mapping[str, npt.ArrayLike],
    **static: object,
) -> list[bytes]:
    """The CDR bytes of ``build(t=t[i], **{name: column[i]}, **static)`` for every row i.

    For messages whose layout (string and array lengths) is the same in every row: one
    message is built with marker values in place of the numbers, serialised once, and the
    rows' numbers are written into copies of those bytes by numpy — the same bytes as
    :func:`serialize` of each message, hundreds of times faster.

    Args:
        build: a builder of this module, or a CDR writer of :mod:`safetouch.ros.cdr`
            (bytes; e.g. ``cdr.joint_state``); its stamp argument is ``t`` (s).
        columns: ``t`` (T,) sim times (s) and float columns (T, ...), each passed to
            ``build`` row by row (a row is a float or an array) and written unchanged
            into the message.
        static: the builder's other arguments, the same for every row.

    Raises:
        MessageError: the columns' lengths differ, or a column is not written into the
            message unchanged (the builder transforms it: not a series column).
    """
    cols = {k: np.asarray(v, np.float64) for k, v in columns.items()}
    lengths = {len(v) for v in cols.values()}
    if len(lengths) != 1:
        raise MessageError(f"columns: rows differ in length {sorted(lengths)}")
    (rows,) = lengths
    marks: dict[str, Any] = {}
    values: list[npt.NDArray[np.float64]] = []
    first = 0
    for name, col in cols.items():
        if name == "t":
            marks[name] = _MARK_T
            continue
        m = _float_marks(first, col.shape[1:])
        first += m.size
        marks[name] = float(m) if m.ndim == 0 else m
        values.append(col.reshape(rows, -1))
    built = build(**marks, **static)
    template = built if isinstance(built, bytes) else serialize(built)
    offsets: list[int] = []
    for m in (np.atleast_1d(marks[k]).ravel() for k in cols if k != "t"):
        for mark in m:
            found = _find_all(template, mark.tobytes())
            if len(found) != 1:
                raise MessageError(f"{build.__name__}: a column is not written unchanged")
            offsets.append(found[0])
    stamp_at = _find_all(template, np.array([_MARK_SEC, _MARK_NSEC], "<u4").tobytes())
    if "t" in cols and not stamp_at:
        raise MessageError(f"{build.__name__}: the stamp column t is not in the message")
    out = np.tile(np.frombuffer(template, np.uint8), (rows, 1))
    if values:
        v = np.concatenate(values, axis=1).astype("<f8")
        idx = np.asarray(offsets)[:, None] + np.arange(8)
        out[:, idx] = v.view(np.uint8).reshape(rows, -1, 8)
    if "t" in cols:
        s = stamps(cols["t"]).astype("<u4").view(np.uint8).reshape(rows, 8)
        for at in stamp_at:
            out[:, at : at + 8] = s
    size = len(template)
    flat = out.tobytes()
    return [flat[i * size : (i + 1) * size] for i in range(rows)]


__all__ = [
    "ERROR",
    "OK",
    "STALE",
    "TYPES",
    "WARN",
    "Message",
    "arrow_markers",
    "contact_arrows",
    "dds_type_name",
    "deserialize",
    "diagnostic_array",
    "diagnostic_status",
    "float64",
    "float64_multi_array",
    "header",
    "message_definition",
    "nanoseconds",
    "point",
    "point_stamped",
    "quaternions_xyzw",
    "relative_frames",
    "serialize",
    "serialize_series",
    "stamp",
    "stamps",
    "string",
    "tf_from_link_frames",
    "tf_message",
    "transform",
    "transform_from_matrix",
    "type_hash",
    "type_name",
    "vector3",
    "wrench_stamped",
]
