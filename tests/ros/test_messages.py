"""The ROS 2 message builders: what goes in comes back out of the CDR bytes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from safetouch.errors import MessageError
from safetouch.model.lie import exp_so3
from safetouch.ros import cdr
from safetouch.ros import messages as M

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
times = st.floats(0.0, 1e5, allow_nan=False, allow_infinity=False)
names = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)


def _roundtrip(msg: M.Message) -> M.Message:
    return M.deserialize(M.serialize(msg), M.type_name(msg))


def _seconds(ts: M.Message) -> float:
    return float(ts.sec + ts.nanosec * 1e-9)


@settings(max_examples=40, deadline=None)
@given(
    t=times,
    joints=st.lists(names, min_size=1, max_size=9, unique=True),
    data=st.data(),
)
def test_joint_state_round_trip(t: float, joints: list[str], data: st.DataObject) -> None:
    n = len(joints)
    q, qd, tau = (data.draw(arrays(np.float64, n, elements=finite)) for _ in range(3))
    back = M.deserialize(cdr.joint_state(t, joints, q, qd, tau), "sensor_msgs/msg/JointState")
    assert back.name == joints
    np.testing.assert_array_equal(back.position, q)
    np.testing.assert_array_equal(back.velocity, qd)
    np.testing.assert_array_equal(back.effort, tau)
    assert abs(_seconds(back.header.stamp) - t) <= 1e-9 * max(1.0, t)
    assert 0 <= back.header.stamp.nanosec < 1_000_000_000


@settings(max_examples=30, deadline=None)
@given(
    w=arrays(np.float64, (4, 3), elements=st.floats(-4, 4)),
    p=arrays(np.float64, (4, 3), elements=finite),
    t=times,
)
def test_tf_from_link_frames_recovers_the_chain(w: np.ndarray, p: np.ndarray, t: float) -> None:
    """Composing the sent parent→child transforms gives back every link's root pose."""
    T = np.tile(np.eye(4), (4, 1, 1))
    T[:, :3, :3] = exp_so3(w)
    T[:, :3, 3] = p
    children, parents = ["a", "b", "c", "d"], ["base", "a", "b", "a"]
    back = _roundtrip(M.tf_from_link_frames(t, T, children, parents))
    pose = {"base": np.eye(4)}
    for tf, child, parent in zip(back.transforms, children, parents, strict=True):
        assert (tf.header.frame_id, tf.child_frame_id) == (parent, child)
        r, x = tf.transform.rotation, tf.transform.translation
        q = np.array([r.x, r.y, r.z, r.w])
        assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[3] >= 0
        rel = np.eye(4)
        rel[:3, :3] = _matrix(q)
        rel[:3, 3] = [x.x, x.y, x.z]
        pose[child] = pose[parent] @ rel
        np.testing.assert_allclose(
            pose[child], T[children.index(child)], atol=1e-6 * (1 + np.abs(p).max())
        )


def _matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_quaternions_at_half_turns() -> None:
    """Rotations by π (where w = 0 and naive sign rules fail) come back exactly."""
    axes = np.array([[1, -1, 0], [0, 1, -1], [1, 1, 1], [-1, 0, 0], [0.3, -0.2, 0.9]], float)
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    R = exp_so3(np.pi * axes)
    q = M.quaternions_xyzw(R)
    for Ri, qi in zip(R, q, strict=True):
        np.testing.assert_allclose(_matrix(qi), Ri, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    t=times,
    f=arrays(np.float64, 3, elements=finite),
    tq=arrays(np.float64, 3, elements=finite),
    frame=names,
)
def test_wrench_and_point_round_trip(t: float, f: np.ndarray, tq: np.ndarray, frame: str) -> None:
    w = _roundtrip(M.wrench_stamped(t, frame, f, tq)).wrench
    assert [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z] == [
        *f.tolist(),
        *tq.tolist(),
    ]
    back = _roundtrip(M.point_stamped(t, frame, f))
    assert back.header.frame_id == frame
    assert [back.point.x, back.point.y, back.point.z] == f.tolist()


@settings(max_examples=30, deadline=None)
@given(
    t=times,
    data=st.data(),
    k=st.integers(0, 4),
)
def test_contact_arrows_round_trip(t: float, data: st.DataObject, k: int) -> None:
    p = data.draw(arrays(np.float64, (k, 3), elements=finite))
    f = data.draw(arrays(np.float64, (k, 3), elements=st.floats(-100, 100)))
    frames = data.draw(st.lists(names, min_size=k, max_size=k))
    back = _roundtrip(M.contact_arrows(t, frames, p, f))
    first, *arrows = back.markers
    assert first.action == 3 and len(arrows) == k  # DELETEALL, then one per contact
    for m, pi, fi, frame in zip(arrows, p, f, frames, strict=True):
        assert (m.type, m.action, m.header.frame_id) == (0, 0, frame)
        tail, tip = (np.array([x.x, x.y, x.z]) for x in m.points)
        np.testing.assert_array_equal(tip, pi)
        np.testing.assert_allclose(
            tip - tail, M.ARROW_M_PER_N * fi, atol=1e-9 * (1 + np.abs(pi).max())
        )


@settings(max_examples=30, deadline=None)
@given(
    t=times,
    level=st.sampled_from([M.OK, M.WARN, M.ERROR, M.STALE]),
    text=st.text(max_size=30),
    values=st.dictionaries(names, st.text(max_size=10), max_size=4),
    data=arrays(np.float64, st.integers(0, 6), elements=finite),
)
def test_status_string_and_arrays_round_trip(
    t: float, level: int, text: str, values: dict[str, str], data: np.ndarray
) -> None:
    back = _roundtrip(
        M.diagnostic_array(t, [M.diagnostic_status("safetouch", level, text, values)])
    )
    (s,) = back.status
    assert (s.level, s.name, s.message) == (level, "safetouch", text)
    assert {kv.key: kv.value for kv in s.values} == values
    assert _roundtrip(M.string(text)).data == text
    arr = _roundtrip(M.float64_multi_array(data, "body"))
    np.testing.assert_array_equal(arr.data, data)
    assert (arr.layout.dim[0].label, arr.layout.dim[0].size) == ("body", data.size)
    assert _roundtrip(M.float64(float(data.sum()))).data == float(data.sum())


@settings(max_examples=20, deadline=None)
@given(
    t=arrays(np.float64, st.integers(1, 20), elements=times),
    data=st.data(),
)
def test_serialize_series_equals_one_by_one(t: np.ndarray, data: st.DataObject) -> None:
    rows = len(t)
    q = data.draw(arrays(np.float64, (rows, 3), elements=finite))
    f = data.draw(arrays(np.float64, (rows, 3), elements=finite))
    joints = ["j1", "j2", "j3"]
    fast = M.serialize_series(cdr.joint_state, {"t": t, "position": q, "effort": f}, names=joints)
    slow = [cdr.joint_state(t[i], joints, q[i], None, f[i]) for i in range(rows)]
    assert fast == slow
    fast = M.serialize_series(
        M.wrench_stamped, {"t": t, "force": q, "torque": f}, frame_id="forearm"
    )
    slow = [M.serialize(M.wrench_stamped(t[i], "forearm", q[i], f[i])) for i in range(rows)]
    assert fast == slow


def test_names_and_hashes() -> None:
    assert M.type_name(M.string("x")) == "std_msgs/msg/String"
    assert M.dds_type_name("sensor_msgs/msg/JointState") == "sensor_msgs::msg::dds_::JointState_"
    # the published REP 2011 hash of std_msgs/msg/String (ROS 2 Jazzy)
    assert M.type_hash("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert M.message_definition("std_msgs/msg/String").strip() == "string data"
    for name in M.TYPES:
        assert M.type_hash(name).startswith("RIHS01_") and len(M.type_hash(name)) == 71


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: M.stamp(-1.0), "t = -1.0"),
        (lambda: M.stamp(float("nan")), "finite"),
        (lambda: M.type_hash("std_msgs/msg/Nope"), "not a ROS 2 Jazzy message type"),
        (lambda: M.diagnostic_status("x", 7, ""), "level = 7"),
        (
            lambda: M.deserialize(b"\x00\x01\x00\x00\x05", "sensor_msgs/msg/JointState"),
            "cannot decode",
        ),
        (lambda: M.wrench_stamped(0.0, "a", [1, 2], [0, 0, 0]), r"vector: expected shape \(3,\)"),
    ],
)
def test_bad_values_raise_message_error(call: object, match: str) -> None:
    with pytest.raises(MessageError, match=match):
        call()  # type: ignore[operator]
