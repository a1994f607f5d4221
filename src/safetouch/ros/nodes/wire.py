"""The messages the live nodes exchange: ROS 2 Jazzy types, CDR on rosbags' typestore.

Topics (all rmw_zenoh keys, so ROS 2 sees them; :mod:`safetouch.ros.rmw_zenoh`):

==========================================  =================================  ==========
topic                                       type                               from → to
==========================================  =================================  ==========
``/skin/board``                             std_msgs/msg/UInt8MultiArray       sim → skin
``/joint_states``                           sensor_msgs/msg/JointState         sim → ctl
``/safetouch/skin_contacts``                std_msgs/msg/Float64MultiArray     skin → ctl
``/joint_command``                          sensor_msgs/msg/JointState         ctl → sim
``/forward_velocity_controller/commands``   std_msgs/msg/Float64MultiArray     ctl → robot
``/safetouch/status``                       diagnostic_msgs/msg/DiagnosticArray ctl → all
``/safetouch/resume``                       std_msgs/msg/Empty                 user → ctl
``/sim/contact_force/<body>``               std_msgs/msg/Float64               sim → rec
``/sim/human/hand``                         geometry_msgs/msg/PointStamped     sim → rec
==========================================  =================================  ==========

``/sim/*`` is the simulation's ground truth, as in the run bags: per control period each
partner body's largest total force on the robot (N; see
:class:`~safetouch.sim.contact_scan.ContactScan`) and the person's hand (m, in the robot's
root frame, while a person is scripted and the hand is in the world).

``/skin/board`` carries the board's raw bytes of one control period (its frames, the
wire format of docs/skin-protocol.md). ``/safetouch/skin_contacts`` is the decoded skin
of the newest frame as one flat float64 array with a labelled layout: a header of
``data_offset`` values — ``stamp`` (board time, s), ``faults`` (count F), then F pairs
``pad, fault code`` — followed by one row of :data:`CONTACT_FIELDS` per contact (the
cuff as its index in the robot's cuff list).

The per-period messages (joint states and commands, board bytes, contacts, velocities)
are written and read by :mod:`safetouch.ros.cdr` (the same bytes as rosbags, in a few
microseconds); the rare ones (status, resume) by :mod:`safetouch.ros.messages`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safetouch.control.types import JointCommand, JointState, SkinInput
from safetouch.model.lie import FloatArray
from safetouch.ros import cdr, messages
from safetouch.skin import FAULT_REASONS, SkinContact
from safetouch.skin.cuff import CuffSpec

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
UINT8_ARRAY = "std_msgs/msg/UInt8MultiArray"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
EMPTY = "std_msgs/msg/Empty"
FLOAT64 = "std_msgs/msg/Float64"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"

BOARD_TOPIC = "/skin/board"
JOINT_STATES_TOPIC = "/joint_states"
CONTACTS_TOPIC = "/safetouch/skin_contacts"
COMMAND_TOPIC = "/joint_command"
VELOCITY_TOPIC = "/forward_velocity_controller/commands"
STATUS_TOPIC = "/safetouch/status"
RESUME_TOPIC = "/safetouch/resume"
SIM_HAND_TOPIC = "/sim/human/hand"

#: The columns of one contact row of ``/safetouch/skin_contacts``.
CONTACT_FIELDS = ("cuff", "pad", "px", "py", "pz", "nx", "ny", "nz", "force")
_CONTACT_LABEL = ",".join(CONTACT_FIELDS)


def type_hash(ros_type: str) -> str:
    """The type's RIHS01 hash (REP-2016), as rmw_zenoh puts it in keys and tokens."""
    return messages.type_hash(ros_type)


def _t(name: str) -> Any:
    return messages.typestore().types[name]


def _time_of(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


# --- joint states and commands -------------------------------------------------------


def joint_state_cdr(
    t: float,
    names: Sequence[str],
    q: FloatArray,
    qd: FloatArray,
    effort: FloatArray | None = None,
) -> bytes:
    """``sensor_msgs/msg/JointState`` at time t (s): positions (rad), velocities (rad/s),
    efforts (N·m; empty if None)."""
    return cdr.joint_state(t, names, q, qd, effort)


def joint_state_of(data: bytes) -> JointState:
    """The :class:`JointState` in a ``sensor_msgs/msg/JointState`` (tau None if no efforts)."""
    t, _names, q, qd, eff = cdr.read_joint_state(data)
    return JointState(t, q, qd, eff if eff.size else None)


def command_of(data: bytes) -> JointCommand:
    """The :class:`JointCommand` in a ``/joint_command`` message."""
    s = joint_state_of(data)
    return JointCommand(s.t, s.q, s.qd)


def velocity_cdr(qd: FloatArray) -> bytes:
    """``std_msgs/msg/Float64MultiArray`` of joint velocities (rad/s), what a ros2_control
    ``forward_command_controller`` of velocity interfaces takes."""
    n = int(np.size(qd))
    return cdr.float64_multi_array(qd, [("velocity", n, n)])


def floats_of(data: bytes) -> FloatArray:
    """The data of a ``std_msgs/msg/Float64MultiArray``."""
    return cdr.read_float64_multi_array(data)[2]


# --- the skin -----------------------------------------------------------------------


def board_cdr(raw: bytes) -> bytes:
    """``std_msgs/msg/UInt8MultiArray`` of the board's raw bytes."""
    return cdr.uint8_multi_array(raw)


def board_bytes_of(data: bytes) -> bytes:
    """The raw bytes in a ``/skin/board`` message."""
    return cdr.read_uint8_multi_array(data)


@dataclass(frozen=True, eq=False)
class SkinFrame:
    """The skin of one decoded board frame.

    Attributes:
        stamp: board time of the frame (s).
        contacts: its contacts (link frames).
        faults: (pad, fault code) of every faulty pad (codes index ``FAULT_REASONS``).
    """

    stamp: float
    contacts: tuple[SkinContact, ...] = ()
    faults: tuple[tuple[int, int], ...] = ()


def contacts_cdr(frame: SkinFrame, cuff_index: dict[str, int]) -> bytes:
    """``/safetouch/skin_contacts``: the skin of one frame (cuffs by ``cuff_index``)."""
    head = [frame.stamp, float(len(frame.faults))]
    for pad, code in frame.faults:
        head += [float(pad), float(code)]
    n, w = len(frame.contacts), len(CONTACT_FIELDS)
    if not n:  # most periods: the header alone, packed without numpy
        return cdr.float64_multi_array(
            head, [("contacts", 0, 0), (_CONTACT_LABEL, w, w)], len(head)
        )
    flat = np.empty(len(head) + n * w)
    flat[: len(head)] = head
    rows = flat[len(head) :].reshape(n, w)
    for row, c in zip(rows, frame.contacts, strict=True):
        row[0], row[1], row[8] = cuff_index[c.cuff], c.pad, c.force
        row[2:5], row[5:8] = c.point, c.normal
    dims = [("contacts", n, n * w), (_CONTACT_LABEL, w, w)]
    return cdr.float64_multi_array(flat, dims, len(head))


def skin_input_of(data: bytes, cuffs: Sequence[CuffSpec]) -> SkinInput:
    """The controller's :class:`SkinInput` from a ``/safetouch/skin_contacts`` message."""
    _dims, offset, x = cdr.read_float64_multi_array(data)
    head = x[:offset].tolist()
    stamp, nf = head[0], int(head[1])
    faults = tuple(
        f"pad {int(head[2 + 2 * i])}: {FAULT_REASONS[int(head[3 + 2 * i])]}" for i in range(nf)
    )
    if x.size == offset:  # no contact (most periods): no row to read
        return SkinInput(stamp, (), faults)
    rows = x[offset:].reshape(-1, len(CONTACT_FIELDS))
    contacts = tuple(
        SkinContact(
            cuff=cuffs[int(r[0])].name,
            link=cuffs[int(r[0])].link,
            point=r[2:5].copy(),
            normal=r[5:8].copy(),
            force=float(r[8]),
            pad=int(r[1]),
            stamp=stamp,
        )
        for r in rows
    )
    return SkinInput(stamp, contacts, faults)


# --- status -------------------------------------------------------------------------


def status_cdr(t: float, mode: str, arm_angle: float, last_event: str, level: int) -> bytes:
    """``diagnostic_msgs/msg/DiagnosticArray``: the controller's mode, arm angle (rad) and
    newest safety event; level OK, or WARN while stopped."""
    status = messages.diagnostic_status(
        "safetouch/controller",
        level,
        mode,
        {"mode": mode, "arm_angle": f"{arm_angle:.6f}", "event": last_event},
        hardware_id="safetouch",
    )
    return messages.serialize(messages.diagnostic_array(t, [status]))


def status_of(data: bytes) -> dict[str, str]:
    """The key/values of a ``/safetouch/status`` message (plus ``t``)."""
    m = messages.deserialize(data, DIAGNOSTICS)
    out = {kv.key: kv.value for kv in m.status[0].values}
    out["t"] = f"{_time_of(m.header):.6f}"
    return out


def empty_cdr() -> bytes:
    """``std_msgs/msg/Empty``."""
    return messages.serialize(_t(EMPTY)(structure_needs_at_least_one_member=0))


def sim_force_topic(body: str) -> str:
    """``/sim/contact_force/<body>``: the topic of a partner body's force on the robot."""
    from safetouch.ros.bag import topic_name

    return f"/sim/contact_force/{topic_name(body)}"


def sim_topics(partners: Sequence[str], person: bool) -> list[tuple[str, str]]:
    """The (topic, type) pairs of the sim node's ground truth for these partner bodies
    (and the person's hand when ``person``)."""
    out = [(sim_force_topic(b), FLOAT64) for b in partners]
    return [*out, (SIM_HAND_TOPIC, POINT_STAMPED)] if person else out


def float64_cdr(x: float) -> bytes:
    """``std_msgs/msg/Float64`` (:func:`safetouch.ros.cdr.float64`)."""
    return cdr.float64(x)


def point_cdr(t: float, frame_id: str, p: FloatArray) -> bytes:
    """``geometry_msgs/msg/PointStamped`` of the point ``p`` (3,) m in ``frame_id``
    (:func:`safetouch.ros.cdr.point_stamped`, a few µs: the sim node sends one a period)."""
    return cdr.point_stamped(t, frame_id, p)
