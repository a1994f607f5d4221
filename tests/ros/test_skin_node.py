"""The skin node's handling of what arrives on /skin/board (no processes)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from safetouch.ros.nodes import wire
from safetouch.ros.nodes.skin_node import board_chunk


def test_malformed_board_messages_are_counted_and_skipped_the_rest_kept_in_order() -> None:
    a, b = wire.board_cdr(b"\x01\x02\x03"), wire.board_cdr(b"\x04\x05")
    truncated = a[: len(a) - 2]
    chunk, bad = board_chunk([a, truncated, b"\x00\x01", b, b""])
    assert chunk == b"\x01\x02\x03\x04\x05"
    assert bad == 3


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=64), max_size=5))
def test_any_bytes_on_the_board_topic_are_decoded_or_counted_never_raised(
    messages: list[bytes],
) -> None:
    chunk, bad = board_chunk(messages)
    assert 0 <= bad <= len(messages)
    assert isinstance(chunk, bytes)
