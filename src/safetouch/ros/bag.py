"""A run as a rosbag2 bag (MCAP storage, CDR, ROS 2 Jazzy types), and a bag's summary.

:func:`write_run_bag` writes a :class:`~safetouch.sim.recording.Recording` into
``OUT/bag/`` (``metadata.yaml`` + ``bag.mcap``) with rosbags' rosbag2 writer, version 9.
Every message of control cycle k is stamped (header and log time) with the cycle's sim
time ``rec.t[k]`` (s since 0, i.e. 1970-01-01 in wall-clock terms). Topics:

======================================  ==========================================  =============
topic                                   type                                        when
======================================  ==========================================  =============
``/robot_description``                  std_msgs/msg/String (URDF)                  once, first
``/joint_states``                       sensor_msgs/msg/JointState (q, q̇, τ)        every cycle
``/joint_command``                      sensor_msgs/msg/JointState (q, q̇)          every cycle
``/tf``                                 tf2_msgs/msg/TFMessage (URDF tree)          ``tf_rate``
``/skin/<cuff>/wrench``                 geometry_msgs/msg/WrenchStamped (link)      every cycle
``/skin/contacts``                      visualization_msgs/msg/MarkerArray          every cycle
``/safetouch/status``                   diagnostic_msgs/msg/DiagnosticArray         see below
``/sim/contact_force/<body>``           std_msgs/msg/Float64 (N)                    every cycle
``/sim/human/hand``                     geometry_msgs/msg/PointStamped (root)       with a person
======================================  ==========================================  =============

``/safetouch/status`` carries ``safetouch/controller`` (mode, arm angle) at
``status_rate`` and whenever the mode changes, and one ``safetouch/safety`` status per
safety event (kind, reason) at the event's time. The wrench is the cuff's total skin
force ``Σ f`` and its torque ``Σ p × f`` about the link origin, in the cuff's link frame.
Messages are serialised in bulk (:func:`~safetouch.ros.messages.serialize_series`).
"""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from safetouch.errors import BagError
from safetouch.ros import cdr
from safetouch.ros import messages as M

if TYPE_CHECKING:
    from safetouch.model.robot import Robot
    from safetouch.sim.recording import Recording

#: Default rates (Hz) of ``/tf`` and of the periodic ``/safetouch/status``.
TF_RATE_HZ = 100.0
STATUS_RATE_HZ = 10.0

#: Controller modes reported as WARN on ``/safetouch/status`` (the rest are OK).
STOP_MODES = frozenset({"stopping", "stopped"})


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, ROS 2 type, message count and mean rate (Hz)."""

    name: str
    type: str
    count: int
    rate_hz: float


@dataclass(frozen=True)
class BagInfo:
    """A bag's summary.

    Attributes:
        path: the bag folder.
        storage: storage plugin (``mcap``).
        start_s: first log time (s).
        duration_s: last minus first log time (s).
        message_count: messages in all topics.
        topics: every topic, in the order the bag lists them.
    """

    path: Path
    storage: str
    start_s: float
    duration_s: float
    message_count: int
    topics: tuple[BagTopic, ...]


def topic_name(text: str) -> str:
    """``text`` made a valid ROS 2 name token (letters, digits, ``_``)."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return out if out and not out[0].isdigit() else f"_{out}"


def urdf_tree(urdf: str) -> tuple[str, list[tuple[str, str]]]:
    """The root link and the ``(parent, child)`` link pairs of the URDF's joints."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise BagError(f"robot_description: not valid URDF XML: {err}") from err
    pairs = []
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is not None and child is not None:
            pairs.append((parent.get("link", ""), child.get("link", "")))
    children = {c for _, c in pairs}
    roots = [lk.get("name", "") for lk in root.iter("link") if lk.get("name") not in children]
    if len(roots) != 1:
        raise BagError(f"robot_description: {len(roots)} root links {roots}, expected one")
    return roots[0], pairs


def link_poses(robot: Robot, q: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]:
    """``T_root_link`` (T, 4, 4) of every link of the robot's URDF for the joints q (T, n):
    the base (identity), the links the joints move and the tool."""
    q = np.asarray(q, np.float64).reshape(-1, robot.dof)
    frames = robot.joint_frames(q)
    out = {robot.description.base.name: np.broadcast_to(np.eye(4), (len(q), 4, 4))}
    out.update({name: frames[:, i] for i, name in enumerate(robot.link_names)})
    out[robot.description.tool_name] = robot.fk(q)
    return out


def _cycle_series(
    t: npt.NDArray[np.float64], rate_hz: float, control_dt: float
) -> npt.NDArray[Any]:
    stride = max(1, round(1.0 / (rate_hz * control_dt)))
    return np.arange(0, len(t), stride)


class TopicMessages:
    """Messages gathered by topic, ``{topic: (type, log times ns, CDR bytes)}`` in order
    of arrival: what :meth:`BagRecorder.write_all` takes."""

    def __init__(self) -> None:
        self.topics: dict[str, tuple[str, list[int], list[bytes]]] = {}

    def add(
        self,
        topic: str,
        msgtype: str,
        t: npt.ArrayLike,
        data: list[bytes],
        log_ns: npt.ArrayLike | None = None,
    ) -> None:
        """Add ``data`` logged at the times ``t`` (s), or at ``log_ns`` (ns) if given."""
        if log_ns is None:
            ns = M.nanoseconds(np.atleast_1d(np.asarray(t, np.float64))).tolist()
        else:
            ns = np.atleast_1d(np.asarray(log_ns, np.int64)).tolist()
        entry = self.topics.setdefault(topic, (msgtype, [], []))
        entry[1].extend(ns)
        entry[2].extend(data)


def add_robot_description(
    out: TopicMessages, urdf: str, t: float, log_ns: int | None = None
) -> None:
    """``/robot_description`` (the URDF, latched) once, at ``t`` (s) or ``log_ns``."""
    out.add(
        "/robot_description",
        "std_msgs/msg/String",
        t,
        [M.serialize(M.string(urdf))],
        None if log_ns is None else [log_ns],
    )


def add_tf(
    out: TopicMessages,
    robot: Robot,
    t: npt.ArrayLike,
    q: npt.ArrayLike,
    *,
    rate_hz: float = TF_RATE_HZ,
    dt: float | None = None,
    log_ns: npt.ArrayLike | None = None,
) -> None:
    """``/tf``: the robot's URDF tree at the joints q (T, n) of the samples at t (T,) (s),
    every ``1 / (rate_hz dt)``-th sample (dt: the samples' period, s; None: their median
    spacing); logged at t or at ``log_ns`` (T,) (ns)."""
    t = np.asarray(t, np.float64).reshape(-1)
    if not len(t):
        return
    if dt is None:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0 / rate_hz
    dt = dt if dt > 0 else 1.0 / rate_hz
    rows = _cycle_series(t, min(rate_hz, 1.0 / dt), dt)
    _, pairs = urdf_tree(robot.urdf())
    poses = link_poses(robot, np.asarray(q, np.float64)[rows])
    pairs = [(p, c) for p, c in pairs if p in poses and c in poses]
    T_root = np.stack([poses[c] for _, c in pairs], axis=1)
    index = {c: i for i, (_, c) in enumerate(pairs)}
    tr, rot = M.relative_frames(T_root, [index.get(p, -1) for p, _ in pairs])
    data = M.serialize_series(
        M.tf_message,
        {"t": t[rows], "translations": tr, "rotations_xyzw": rot},
        parents=[p for p, _ in pairs],
        children=[c for _, c in pairs],
    )
    ns = None if log_ns is None else np.asarray(log_ns, np.int64).reshape(-1)[rows]
    out.add("/tf", "tf2_msgs/msg/TFMessage", t[rows], data, ns)


def _status(rec: Recording, out: TopicMessages, rate_hz: float) -> None:
    t, mode, alpha = rec.t, np.asarray(rec.mode).astype(str), rec.arm_angle
    rows = set(_cycle_series(t, rate_hz, rec.dt).tolist())
    rows.update(np.nonzero(mode[1:] != mode[:-1])[0] + 1)
    stamps, data = [], []
    for k in sorted(rows):
        level = M.WARN if mode[k] in STOP_MODES else M.OK
        values = {"mode": mode[k], "arm_angle_rad": repr(float(alpha[k]))}
        st = M.diagnostic_status("safetouch/controller", level, str(mode[k]), values)
        stamps.append(t[k])
        data.append(M.serialize(M.diagnostic_array(t[k], [st])))
    for e in rec.events:
        level = M.WARN if e["kind"] == "stop" else M.OK
        values = {"kind": e["kind"], "reason": e["reason"], "t": repr(float(e["t"]))}
        st = M.diagnostic_status("safetouch/safety", level, str(e["reason"]), values)
        stamps.append(float(e["t"]))
        data.append(M.serialize(M.diagnostic_array(float(e["t"]), [st])))
    out.add("/safetouch/status", "diagnostic_msgs/msg/DiagnosticArray", stamps, data)


def add_skin(
    out: TopicMessages,
    robot: Robot,
    cuff_names: Sequence[str],
    t: npt.ArrayLike,
    contacts: npt.ArrayLike,
    log_ns: npt.ArrayLike | None = None,
) -> None:
    """``/skin/<cuff>/wrench`` and ``/skin/contacts`` at every sample time t (T,) (s).

    Args:
        out: where the messages go.
        robot: the robot (its cuffs' links are the frames).
        cuff_names: the cuffs the contacts' cuff indices refer to.
        t: the samples' times (s): header stamps, and log times unless ``log_ns``.
        contacts: (M, 9) rows ``[sample, cuff, px, py, pz, fx, fy, fz, pad]`` sorted by
            sample: the contact point (m) and force vector (N) in the cuff's link frame
            (:attr:`~safetouch.sim.recording.Recording.skin_contacts`).
        log_ns: (T,) log times (ns); None: t.
    """
    t = np.asarray(t, np.float64).reshape(-1)
    T = len(t)
    ns = None if log_ns is None else np.asarray(log_ns, np.int64).reshape(-1)
    links = {c.name: c.link for c in robot.description.cuffs}
    c = np.asarray(contacts, np.float64).reshape(-1, 9)
    cycle, cuff = c[:, 0].astype(int), c[:, 1].astype(int)
    p, f = c[:, 2:5], c[:, 5:8]
    for i, name in enumerate(cuff_names):
        sel = cuff == i
        force, torque = np.zeros((T, 3)), np.zeros((T, 3))
        np.add.at(force, cycle[sel], f[sel])
        np.add.at(torque, cycle[sel], np.cross(p[sel], f[sel]))
        data = M.serialize_series(
            M.wrench_stamped, {"t": t, "force": force, "torque": torque}, frame_id=links[name]
        )
        topic = f"/skin/{topic_name(name)}/wrench"
        out.add(topic, "geometry_msgs/msg/WrenchStamped", t, data, ns)
    # arrows: rows with the same cuffs in the same order share a layout → one series each
    frames = [links[cuff_names[i]] for i in cuff]
    tails, tips = p - M.ARROW_M_PER_N * f, p
    starts = np.searchsorted(cycle, np.arange(T + 1))
    groups: dict[tuple[int, ...], list[int]] = {}
    for k in range(T):
        groups.setdefault(tuple(cuff[starts[k] : starts[k + 1]].tolist()), []).append(k)
    for key, ks in groups.items():
        m, rows = len(key), np.asarray(ks)
        first = int(starts[ks[0]])
        pick = starts[rows][:, None] + np.arange(m)
        cols = {"t": t[rows], "tails": tails[pick], "tips": tips[pick]} if m else {"t": t[rows]}
        empty = {} if m else {"tails": np.zeros((0, 3)), "tips": np.zeros((0, 3))}
        data = M.serialize_series(
            M.arrow_markers, cols, frame_ids=frames[first : first + m], **empty
        )
        at = None if ns is None else ns[rows]
        out.add("/skin/contacts", "visualization_msgs/msg/MarkerArray", t[rows], data, at)


def _sim(rec: Recording, root: str, out: TopicMessages) -> None:
    t = rec.t
    forces = np.asarray(rec.body_contact_force, np.float64)
    for b, body in enumerate(rec.contact_bodies):
        if forces.shape[:1] != t.shape:
            break
        data = M.serialize_series(M.float64, {"x": forces[:, b]})
        out.add(f"/sim/contact_force/{topic_name(body)}", "std_msgs/msg/Float64", t, data)
    human = np.asarray(rec.human, np.float64).reshape(len(t), -1)
    seen = np.all(np.isfinite(human), axis=1) if human.shape[1] == 3 else np.zeros(len(t), bool)
    if np.any(seen):
        data = M.serialize_series(
            M.point_stamped, {"t": t[seen], "position": human[seen]}, frame_id=root
        )
        out.add("/sim/human/hand", "geometry_msgs/msg/PointStamped", t[seen], data)


def _joints(rec: Recording, out: TopicMessages) -> None:
    t, T, names = rec.t, len(rec.t), list(rec.joint_names)

    def present(a: npt.ArrayLike) -> npt.NDArray[np.float64] | None:
        arr = np.asarray(a, np.float64)
        return arr if arr.shape == (T, len(names)) and np.all(np.isfinite(arr)) else None

    for topic, arrays in (
        ("/joint_states", {"position": rec.q, "velocity": rec.qd, "effort": rec.tau}),
        ("/joint_command", {"position": rec.q_cmd, "velocity": rec.qd_cmd}),
    ):
        cols: dict[str, npt.ArrayLike] = {"t": t}
        cols.update(
            {k: v for k, v in ((k, present(a)) for k, a in arrays.items()) if v is not None}
        )
        data = M.serialize_series(cdr.joint_state, cols, names=names)
        out.add(topic, "sensor_msgs/msg/JointState", t, data)


#: Topics offered transient local (late subscribers get the last message).
LATCHED = frozenset({"/robot_description"})


def _qos() -> list[Any]:
    """The QoS robot_state_publisher offers ``/robot_description`` with."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    infinite = QosTime(9223372036, 854775807)
    return [
        Qos(
            QosHistory.KEEP_LAST,
            1,
            QosReliability.RELIABLE,
            QosDurability.TRANSIENT_LOCAL,
            infinite,
            infinite,
            QosLiveliness.AUTOMATIC,
            infinite,
            False,
        )
    ]


def write_run_bag(
    rec: Recording,
    robot: Robot,
    out_dir: str | Path,
    *,
    tf_rate_hz: float = TF_RATE_HZ,
    status_rate_hz: float = STATUS_RATE_HZ,
) -> Path:
    """Write the run ``rec`` of ``robot`` as the rosbag2 folder ``out_dir/bag``.

    Args:
        rec: the run (one row per control cycle).
        robot: the robot it ran (its URDF is ``/robot_description``; the TF frames are its
            URDF links).
        out_dir: the run's folder; an earlier ``bag/`` there is replaced.
        tf_rate_hz: rate of ``/tf`` (Hz; the control rate at most).
        status_rate_hz: rate of the periodic ``/safetouch/status`` (Hz).

    Returns:
        The bag folder.

    Raises:
        BagError: ``out_dir/bag`` exists and is not a bag, or the bag cannot be written.
    """
    folder = Path(out_dir) / "bag"
    _clear(folder)
    out = TopicMessages()
    t = np.asarray(rec.t, np.float64)
    urdf = robot.urdf()
    root, _ = urdf_tree(urdf)
    add_robot_description(out, urdf, float(t[0]) if len(t) else 0.0)
    _joints(rec, out)
    if len(t):
        add_tf(out, robot, t, rec.q, rate_hz=tf_rate_hz, dt=rec.dt)
        add_skin(out, robot, rec.cuff_names, t, rec.skin_contacts)
        _status(rec, out, status_rate_hz)
        _sim(rec, root, out)
    with BagRecorder(folder) as bag:
        bag.write_all(out.topics)
    return folder


@contextmanager
def _writing(folder: Path) -> Iterator[None]:
    """rosbags' writer errors as :class:`BagError` naming the bag."""
    from rosbags.rosbag2.errors import WriterError

    try:
        yield
    except (WriterError, OSError) as err:
        raise BagError(f"{folder}: cannot write the bag: {err}") from err


class BagRecorder:
    """A rosbag2 bag (version 9, MCAP, CDR) written as messages come: a live recorder.

    Use as a context manager; :meth:`write` adds a topic on its first message. An earlier
    bag in ``folder`` is replaced (a folder holding anything else is not touched).

    Raises:
        BagError: ``folder`` exists and is not a bag, or the bag cannot be written.
    """

    def __init__(self, folder: str | Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.folder = Path(folder)
        _clear(self.folder)
        self._writer = Writer(self.folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self._conns: dict[str, Any] = {}
        with _writing(self.folder):
            self._writer.open()

    def _connection(self, topic: str, msgtype: str) -> Any:
        conn = self._conns.get(topic)
        if conn is None:
            with _writing(self.folder):
                conn = self._writer.add_connection(
                    topic,
                    M.type_name(msgtype),
                    typestore=M.typestore(),
                    # only the latched URDF needs its QoS recorded: players default
                    # to reliable + volatile, what the other topics offer (and each
                    # profile costs rosbags a YAML dump)
                    offered_qos_profiles=_qos() if topic in LATCHED else (),
                )
            self._conns[topic] = conn
        elif conn.msgtype != msgtype:
            raise BagError(f"{self.folder}: topic {topic} is {conn.msgtype}, not {msgtype}")
        return conn

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Add one message (CDR bytes of type ``msgtype``) at ``log_time_ns``."""
        conn = self._connection(topic, msgtype)
        with _writing(self.folder):
            self._writer.write(conn, int(log_time_ns), data)

    def write_all(self, topics: Mapping[str, tuple[str, list[int], list[bytes]]]) -> None:
        """Add many messages at once, ``{topic: (type, log times ns, CDR bytes)}``, in
        log-time order (ties in the order given)."""
        conns, times, blobs, ids = [], [], [], []
        for i, (topic, (msgtype, ns, data)) in enumerate(topics.items()):
            conns.append(self._connection(topic, msgtype))
            times.extend(ns)
            blobs.extend(data)
            ids.extend([i] * len(ns))
        w = self._writer
        # the MCAP storage's own write; Writer.write would only add per-message checks
        # and the counters set below (no compression is used)
        write = w.storage.write  # type: ignore[union-attr]
        with _writing(self.folder):
            for j in np.argsort(np.asarray(times, np.int64), kind="stable").tolist():
                write(conns[ids[j]], times[j], blobs[j])
        for conn, (_, ns, _) in zip(conns, topics.values(), strict=True):
            w.counts[conn.id] += len(ns)
        if times:
            w.min_timestamp = min(w.min_timestamp, min(times))
            w.max_timestamp = max(w.max_timestamp, max(times))

    def close(self) -> None:
        """Finish the bag: the MCAP summary and ``metadata.yaml``."""
        if self._writer.storage is not None:
            with _writing(self.folder):
                self._writer.close()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, kind: object, err: object, tb: object) -> None:
        if err is None:
            self.close()
        else:
            self._writer.abort()


def _clear(folder: Path) -> None:
    """Remove an earlier bag in ``folder`` (only metadata.yaml and .mcap files)."""
    if not folder.exists():
        return
    files = list(folder.iterdir()) if folder.is_dir() else [folder]
    if not folder.is_dir() or any(f.name != "metadata.yaml" and f.suffix != ".mcap" for f in files):
        raise BagError(f"{folder}: exists and is not a bag; not overwriting it")
    shutil.rmtree(folder)


def bag_info(path: str | Path) -> BagInfo:
    """The summary of the rosbag2 folder ``path`` (or of ``path/bag``, a run's folder).

    Raises:
        BagError: no bag there, or it cannot be read.
    """
    from rosbags.rosbag2 import Reader

    folder = Path(path)
    if (folder / "bag" / "metadata.yaml").exists() and not (folder / "metadata.yaml").exists():
        folder = folder / "bag"
    if not folder.exists():
        raise BagError(f"{path}: no such bag folder")
    try:
        with Reader(folder) as reader:
            duration = reader.duration * 1e-9 if reader.message_count else 0.0
            topics = tuple(
                BagTopic(
                    c.topic,
                    c.msgtype,
                    c.msgcount,
                    (c.msgcount - 1) / duration if duration > 0 and c.msgcount > 1 else 0.0,
                )
                for c in reader.connections
            )
            return BagInfo(
                folder,
                "mcap" if any(folder.glob("*.mcap")) else "sqlite3",
                reader.start_time * 1e-9 if reader.message_count else 0.0,
                duration,
                reader.message_count,
                topics,
            )
    except Exception as err:  # rosbags raises assorted errors on a broken bag
        text = " ".join(str(err).split()) or type(err).__name__
        raise BagError(f"{path}: not a readable rosbag2 bag: {text}") from err


__all__ = [
    "LATCHED",
    "STATUS_RATE_HZ",
    "STOP_MODES",
    "TF_RATE_HZ",
    "BagInfo",
    "BagRecorder",
    "BagTopic",
    "TopicMessages",
    "add_robot_description",
    "add_skin",
    "add_tf",
    "bag_info",
    "link_poses",
    "topic_name",
    "urdf_tree",
    "write_run_bag",
]
