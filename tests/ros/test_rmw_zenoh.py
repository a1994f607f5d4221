"""rmw_zenoh's wire format: keys and tokens against the examples of ros2/rmw_zenoh
docs/design.md (commit 2feea92b2e423b74ae2a4c0171c56ac851db45af), the 33-byte attachment,
and a publisher → subscription round trip across two sessions through a router."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from safetouch.errors import RosLinkError, SafetouchError
from safetouch.ros import rmw_zenoh as rz

# From docs/design.md ("Topic and Service name mapping", "Graph Cache").
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
STRING = "std_msgs/msg/String"


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _graph_until(session: object, pred: Callable[[list[str]], bool], timeout: float = 10.0) -> bool:
    """Whether the graph satisfies ``pred`` within ``timeout`` s (tokens propagate)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred(rz.graph(session)):  # type: ignore[arg-type]
            return True
        time.sleep(0.05)
    return False


def test_topic_keys_match_the_design_doc() -> None:
    assert (
        rz.topic_key(0, "chatter", STRING, STRING_HASH)
        == f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert (
        rz.topic_key(0, "chatter", STRING, STRING_HASH, namespace="/robot1")
        == f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert rz.topic_key(3, "/joint_states", "sensor_msgs/msg/JointState", "H").startswith(
        "3/joint_states/sensor_msgs::msg::dds_::JointState_/"
    )


def test_liveliness_tokens_match_the_design_doc() -> None:
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    assert rz.node_token(2, zid, 0, "listener") == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"
    sub = rz.entity_token(2, zid, 0, 10, "MS", "listener", "chatter", STRING, STRING_HASH)
    assert sub == (
        f"@ros2_lv/2/{zid}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,"
    )
    zid = "8b20917502ee955ac4476e0266340d5c"
    pub = rz.entity_token(
        2, zid, 0, 10, "MP", "talker", "chatter", STRING, STRING_HASH, rz.Qos(depth=7)
    )
    assert pub.endswith(
        f"/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
    )
    assert rz.Qos(reliable=False, transient_local=True, depth=1).keyexpr() == "2:1:,1:,:,:,,"
    assert rz.entities_on([sub, pub], "MP", "/chatter") == [pub]


@pytest.mark.parametrize(
    "bad",
    [
        lambda: rz.topic_key(0, "t", "String", "h"),
        lambda: rz.fully_qualified("a b"),
        lambda: rz.entity_token(0, "z", 0, 1, "XX", "n", "t", STRING, "h"),
        lambda: rz.router_listening("udp/1.2.3.4"),
        lambda: rz.Attachment.decode(b"x"),
    ],
)
def test_malformed_names_and_bytes_are_refused(bad: object) -> None:
    with pytest.raises(SafetouchError):
        bad()  # type: ignore[operator]


@given(
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-(2**63), 2**63 - 1),
    st.binary(min_size=16, max_size=16),
)
def test_attachment_round_trip(seq: int, stamp: int, gid: bytes) -> None:
    wire = rz.Attachment(seq, stamp, gid).encode()
    assert len(wire) == 33
    # the layout of design.md "Publishers": int64 LE, int64 LE, length 16, the GID
    assert struct.unpack("<qq", wire[:16]) == (seq, stamp) and wire[16] == 16
    assert wire[17:] == gid
    assert rz.Attachment.decode(wire) == rz.Attachment(seq, stamp, gid)


def test_attachment_with_a_wrong_gid_length_is_refused() -> None:
    wire = bytearray(rz.Attachment(1, 2, bytes(16)).encode())
    wire[16] = 15
    with pytest.raises(RosLinkError, match="length byte"):
        rz.Attachment.decode(bytes(wire))


@pytest.mark.parametrize("mode", rz.SESSION_MODES)
def test_publish_and_subscribe_across_two_sessions(mode: str) -> None:
    """Clients talk through the router; peers (rmw_zenoh's mode) are introduced by it
    and link to each other directly."""
    endpoint = free_endpoint()
    router = rz.start_router(endpoint)
    a, b = rz.open_session([endpoint], mode), rz.open_session([endpoint], mode)
    try:

        def direct() -> bool:
            return str(b.info.zid()) in {str(z) for z in a.info.peers_zid()}

        deadline = time.monotonic() + 5.0
        while mode == "peer" and not direct() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert direct() == (mode == "peer")
        talker, listener = rz.Node(a, "talker"), rz.Node(b, "listener", domain=0)
        got: list[tuple[bytes, rz.Attachment | None]] = []
        done = threading.Event()

        def on(cdr: bytes, att: rz.Attachment | None) -> None:
            got.append((cdr, att))
            if len(got) == 3:
                done.set()

        listener.subscription("chatter", STRING, STRING_HASH, on)
        queued = listener.queued_subscription("chatter", STRING, STRING_HASH)
        pub = talker.publisher("chatter", STRING, STRING_HASH)
        assert _graph_until(b, lambda g: {talker.token, pub.token} <= set(g))
        # the talker's side knows the listener (its token, declared after its subscriber)
        assert _graph_until(a, lambda g: bool(rz.entities_on(g, "MS", "/chatter")))
        for i in range(3):
            pub.put(b"\x00\x01\x00\x00" + bytes([i]))
        assert done.wait(5.0)
        assert [g[0][-1] for g in got] == [0, 1, 2]
        atts = [g[1] for g in got]
        assert all(x is not None and x.gid == pub.gid for x in atts)
        assert [x.sequence for x in atts if x] == [1, 2, 3]  # from 1, per publisher
        # the same samples wait in the queued subscription's channel for this thread
        first = queued.receive()
        time.sleep(0.1)
        assert first is not None and [first, *queued.waiting()] == [g[0] for g in got]
        assert queued.waiting() == []
        blocked: list[bytes | None] = [b""]
        reader = threading.Thread(target=lambda: blocked.__setitem__(0, queued.receive()))
        reader.start()
        time.sleep(0.05)
        queued.close()  # the subscription closes: a thread waiting in receive() returns None
        reader.join(5.0)
        assert not reader.is_alive() and blocked == [None]
        talker.close()
        assert _graph_until(b, lambda g: pub.token not in g)
        with pytest.raises(RosLinkError, match="session mode 'router'"):
            rz.open_session([endpoint], "router")
    finally:
        a.close()
        b.close()
        router.close()


def test_sequence_gaps_count_what_the_publishers_numbers_miss() -> None:
    """A subscription (callback or queued) counts every sample and, per publisher GID, the
    sequence numbers its attachments skip: samples lost on the way. Two publishers are
    counted apart; an older or repeated number neither adds nor fills a gap; a sample
    without a (well-formed) attachment is received with nothing to compare."""
    endpoint = free_endpoint()
    router = rz.start_router(endpoint)
    a, b = rz.open_session([endpoint]), rz.open_session([endpoint])
    try:
        listener = rz.Node(b, "listener")
        got = threading.Event()
        seen: list[rz.Attachment | None] = []

        def on(_cdr: bytes, att: rz.Attachment | None) -> None:
            seen.append(att)
            if len(seen) == 9:
                got.set()

        sub = listener.subscription("chatter", STRING, STRING_HASH, on)
        queued = listener.queued_subscription("chatter", STRING, STRING_HASH)
        assert sub.gaps.received == queued.gaps.received == 0 and str(sub.gaps).startswith("0 ")
        key = rz.topic_key(0, "chatter", STRING, STRING_HASH)
        raw = a.declare_publisher(key)  # the wire as another rmw would write it
        assert _graph_until(a, lambda g: bool(rz.entities_on(g, "MS", "/chatter")))
        time.sleep(0.3)  # the subscribers' routes
        g1, g2 = bytes(range(16)), bytes(range(1, 17))
        # publisher 1: 1, 2, 5 (3 and 4 lost), 4 (late: no change), 9 (three more lost);
        # publisher 2: 3 (the first seen: it published before the match), 4
        for seq, gid in ((1, g1), (2, g1), (5, g1), (4, g1), (9, g1), (3, g2), (4, g2)):
            raw.put(b"\x00\x01\x00\x00", attachment=rz.Attachment(seq, 0, gid).encode())
        raw.put(b"\x00\x01\x00\x00")  # no attachment
        raw.put(b"\x00\x01\x00\x00", attachment=b"short")  # malformed
        assert got.wait(5.0)
        assert seen[-2:] == [None, None]
        assert (sub.gaps.received, sub.gaps.lost) == (9, 2 + 3)
        assert str(sub.gaps) == "9 received, 5 lost in transport (sequence gaps)"
        taken = [queued.receive()]
        deadline = time.monotonic() + 5.0
        while len(taken) < 9 and time.monotonic() < deadline:
            taken += queued.waiting()
            time.sleep(0.01)
        assert len(taken) == 9 and (queued.gaps.received, queued.gaps.lost) == (9, 5)
        raw.undeclare()
    finally:
        a.close()
        b.close()
        router.close()
