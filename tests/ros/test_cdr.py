"""The hand-written CDR of the live nodes' messages against rosbags (the oracle): the
same bytes for every message, and the same values read back."""

from __future__ import annotations

import numpy as np
import pytest
import reference_messages as ref_msgs
from hypothesis import given, settings
from hypothesis import strategies as st

from safetouch.errors import MessageError
from safetouch.ros import cdr, messages

NAME = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=9)
FLOAT = st.floats(allow_nan=False, width=64)


@st.composite
def _joint_states(draw: st.DrawFn) -> tuple[float, list[str], list[list[float] | None], str]:
    names = draw(st.lists(NAME, max_size=5))
    n = len(names)
    arrays = [draw(st.none() | st.lists(FLOAT, min_size=n, max_size=n)) for _ in range(3)]
    t = draw(st.floats(0.0, 2.0e9))
    return t, names, arrays, draw(NAME)


@settings(max_examples=25, deadline=None)
@given(_joint_states())
def test_joint_states_are_rosbags_bytes_and_read_back(
    msg: tuple[float, list[str], list[list[float] | None], str],
) -> None:
    t, names, (q, qd, eff), frame = msg
    got = cdr.joint_state(t, names, q, qd, eff, frame)
    assert got == messages.serialize(ref_msgs.joint_state(t, names, q, qd, eff, frame))
    t2, names2, *arrays = cdr.read_joint_state(got)
    ref = messages.deserialize(got, "sensor_msgs/msg/JointState")
    assert t2 == ref.header.stamp.sec + 1e-9 * ref.header.stamp.nanosec and names2 == names
    for a, b in zip(arrays, (ref.position, ref.velocity, ref.effort), strict=True):
        np.testing.assert_array_equal(a, b)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(NAME, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)), max_size=3),
    st.integers(0, 2**32 - 1),
    st.lists(FLOAT, max_size=12),
    st.binary(max_size=40),
)
def test_multi_arrays_are_rosbags_bytes_and_read_back(
    dims: list[tuple[str, int, int]], offset: int, data: list[float], raw: bytes
) -> None:
    ts = messages.typestore().types
    dim = ts["std_msgs/msg/MultiArrayDimension"]
    layout = ts["std_msgs/msg/MultiArrayLayout"](
        dim=[dim(label=a, size=b, stride=c) for a, b, c in dims], data_offset=offset
    )
    f64 = ts["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array(data, np.float64))
    got = cdr.float64_multi_array(data, dims, offset)  # a list: packed without numpy
    assert got == messages.serialize(f64) == cdr.float64_multi_array(np.array(data), dims, offset)
    for _ in range(2):  # parsed, then read through the known layout of its length
        dims2, offset2, data2 = cdr.read_float64_multi_array(got)
        assert (dims2, offset2) == (dims, offset)
        np.testing.assert_array_equal(data2, data)
    u8 = ts["std_msgs/msg/UInt8MultiArray"](layout=layout, data=np.frombuffer(raw, np.uint8))
    got = cdr.uint8_multi_array(raw, dims, offset)
    assert got == messages.serialize(u8) and cdr.read_uint8_multi_array(got) == raw


def test_big_endian_payloads_are_read_by_rosbags_and_truncated_ones_are_errors() -> None:
    ts = messages.typestore()
    msg = ref_msgs.joint_state(1.5, ["a", "b"], [1.0, 2.0], [3.0, 4.0])
    big = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState", little_endian=False))
    assert big[:2] == b"\x00\x00"
    t, names, q, qd, eff = cdr.read_joint_state(big)
    assert (t, names, q.tolist(), qd.tolist(), eff.size) == (1.5, ["a", "b"], [1, 2], [3, 4], 0)
    good = cdr.joint_state(1.5, ["a", "b"], [1.0, 2.0], [3.0, 4.0])
    with pytest.raises(MessageError, match="JointState"):
        cdr.read_joint_state(good[:-5])
    with pytest.raises(MessageError, match="Float64MultiArray"):
        cdr.read_float64_multi_array(cdr.float64_multi_array([1.0, 2.0])[:-3])
    with pytest.raises(MessageError, match="position: 1 values for 2 joints"):
        cdr.joint_state(0.0, ["a", "b"], [1.0])


_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    st.floats(0.0, 1e6),
    st.text(max_size=12),
    st.lists(_finite, min_size=3, max_size=3),
    _finite,
)
def test_the_sims_ground_truth_is_rosbags_bytes(
    t: float, frame: str, p: list[float], x: float
) -> None:
    assert cdr.float64(x) == messages.serialize(messages.float64(x))
    assert cdr.point_stamped(t, frame, p) == messages.serialize(
        messages.point_stamped(t, frame, np.array(p))
    )


def test_a_point_must_be_three_finite_numbers() -> None:
    for bad in ([0.0, 1.0], [0.0, np.nan, 1.0]):
        with pytest.raises(MessageError, match="three finite numbers"):
            cdr.point_stamped(0.0, "base", bad)
