"""Frame encoding and the streaming decoder: round trips, resync, rejection, fuzzing."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_protocol import crc16_ccitt_py

from safetouch.errors import SkinError
from safetouch.skin.protocol import (
    MAX_PADS,
    SYNC,
    FrameDecoder,
    crc16_ccitt,
    encode_frame,
    encode_frames,
    frame_size,
)

rng_global = np.random.default_rng(0)


def make_frames(n_frames: int, pads: int, seed: int = 0, seq0: int = 0) -> list[bytes]:
    rng = np.random.default_rng(seed)
    return [
        encode_frame(
            seq0 + k,
            1000 * k,
            rng.integers(0, 4096, (pads, 6)),
            pad_status=rng.integers(0, 4, pads),
        )
        for k in range(n_frames)
    ]


def test_crc_check_value() -> None:
    # CRC-16/CCITT-FALSE check value from the CRC catalogue
    assert crc16_ccitt(b"123456789") == 0x29B1
    assert crc16_ccitt_py(b"123456789") == 0x29B1


@given(st.binary(max_size=300), st.integers(0, 0xFFFF))
def test_crc_matches_pure_python_reference(data: bytes, init: int) -> None:
    from safetouch.skin.protocol_kernels import crc16

    assert crc16_ccitt(data) == crc16_ccitt_py(data)
    # the compiled, table-driven CRC of the encoder and the scanner: the same polynomial,
    # init and bit order as binascii.crc_hqx
    buf = np.frombuffer(b"." + data, dtype=np.uint8)
    assert crc16(buf, 1, len(buf), init) == crc16_ccitt_py(data, init) == crc16_ccitt(data, init)
    assert crc16(np.frombuffer(b"123456789", dtype=np.uint8), 0, 9, 0xFFFF) == 0x29B1


@given(
    pads=st.integers(1, MAX_PADS),
    seq=st.integers(0, 2**20),
    stamp=st.integers(0, 2**40),
    status=st.integers(0, 0xFFFF),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trip(pads: int, seq: int, stamp: int, status: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ch = rng.integers(0, 4096, (pads, 6))
    ps = rng.integers(0, 256, pads)
    data = encode_frame(seq, stamp, ch, status=status, pad_status=ps)
    assert len(data) == frame_size(pads)
    assert data[:2] == SYNC
    (frame,) = FrameDecoder().feed(data)
    assert frame.seq == seq % 65536
    assert frame.stamp_us == stamp % 2**32
    assert frame.status == status
    np.testing.assert_array_equal(frame.channels, ch)
    np.testing.assert_array_equal(frame.pad_status, ps)


@given(cuts=st.lists(st.integers(0, 10_000), max_size=30), pads=st.integers(1, 16))
def test_any_chunking_gives_the_same_frames(cuts: list[int], pads: int) -> None:
    frames = make_frames(12, pads)
    stream = b"".join(frames)
    points = sorted({c % (len(stream) + 1) for c in cuts})
    dec = FrameDecoder()
    got = []
    prev = 0
    for c in [*points, len(stream)]:
        got += dec.feed(stream[prev:c])
        prev = c
    assert [f.seq for f in got] == list(range(12))
    assert dec.stats.bytes_skipped == 0
    assert dec.stats.gaps == 0
    assert dec.buffered == 0


@given(garbage=st.binary(max_size=400), pads=st.integers(1, 8))
def test_resynchronises_within_one_frame_after_garbage(garbage: bytes, pads: int) -> None:
    frames = make_frames(3, pads, seq0=100)
    dec = FrameDecoder()
    dec.feed(b"".join(make_frames(1, pads, seq0=99)))
    got = dec.feed(garbage + b"".join(frames))
    # the very first frame after the garbage is already decoded
    assert [f.seq for f in got] == [100, 101, 102]


def test_garbage_is_counted_as_skipped() -> None:
    frames = make_frames(2, 4)
    dec = FrameDecoder()
    got = dec.feed(b"\x00junk\xa5" + frames[0] + b"zz" + frames[1])
    assert len(got) == 2
    assert dec.stats.bytes_skipped == 8


def test_crc_failure_is_rejected_and_counted() -> None:
    good, bad_src, after = make_frames(3, 4)
    bad = bytearray(bad_src)
    bad[20] ^= 0x10
    dec = FrameDecoder()
    got = dec.feed(good + bytes(bad) + after)
    assert [f.seq for f in got] == [0, 2]
    assert dec.stats.crc_errors == 1
    assert dec.stats.gaps == 1 and dec.stats.gap_events == 1


def test_impossible_pad_counts_are_rejected() -> None:
    frame = bytearray(make_frames(1, 4)[0])
    for n in (0, MAX_PADS + 1, 255):
        bad = bytes(frame[:3]) + bytes([n]) + bytes(frame[4:])
        dec = FrameDecoder()
        assert dec.feed(bad) == []
        assert dec.stats.bad_headers == 1
    dec = FrameDecoder(pad_count=5)
    assert dec.feed(bytes(frame)) == []
    assert dec.stats.bad_headers == 1
    assert FrameDecoder(pad_count=4).feed(bytes(frame))[0].pad_count == 4


def test_wrong_version_is_rejected() -> None:
    frame = bytearray(make_frames(1, 2)[0])
    frame[2] = 2
    dec = FrameDecoder()
    assert dec.feed(bytes(frame)) == []
    assert dec.stats.bad_headers == 1


def test_over_range_values_are_rejected() -> None:
    # a CRC-valid frame whose channel value has bits above 12: built by hand
    data = bytearray(encode_frame(0, 0, np.zeros((1, 6), dtype=int)))
    data[12:14] = (5000).to_bytes(2, "little")
    crc = crc16_ccitt(bytes(data[2:-2]))
    data[-2:] = crc.to_bytes(2, "little")
    dec = FrameDecoder()
    assert dec.feed(bytes(data)) == []
    assert dec.stats.bad_values == 1


def test_sequence_gaps_and_wrap() -> None:
    dec = FrameDecoder()
    seqs = [65533, 65534, 65535, 0, 1, 5, 6]
    data = b"".join(encode_frame(s, 0, np.zeros((2, 6), dtype=int)) for s in seqs)
    got = dec.feed(data)
    assert [f.seq for f in got] == seqs
    assert dec.stats.gaps == 3
    assert dec.stats.gap_events == 1


def test_mixed_pad_counts_keep_stream_order() -> None:
    parts = [
        make_frames(1, 2, seq0=0)[0],
        make_frames(1, 3, seq0=1)[0],
        make_frames(1, 2, seq0=2)[0],
    ]
    got = FrameDecoder().feed(b"".join(parts))
    assert [(f.seq, f.pad_count) for f in got] == [(0, 2), (1, 3), (2, 2)]


def test_encode_rejects_bad_input() -> None:
    with pytest.raises(SkinError, match="shape"):
        encode_frame(0, 0, np.zeros((3, 5)))
    with pytest.raises(SkinError, match="12-bit"):
        encode_frame(0, 0, np.full((3, 6), 4096))
    with pytest.raises(SkinError, match="pads"):
        encode_frame(0, 0, np.zeros((MAX_PADS + 1, 6)))
    with pytest.raises(SkinError, match="pad_status"):
        encode_frame(0, 0, np.zeros((3, 6)), pad_status=[0, 0])


@settings(max_examples=300)
@given(st.lists(st.binary(max_size=200), max_size=8))
def test_decoder_never_raises_and_emits_only_crc_valid_frames(chunks: list[bytes]) -> None:
    dec = FrameDecoder()
    stream = b"".join(chunks)
    for f in (fr for c in chunks for fr in dec.feed(c)):
        assert (
            encode_frame(f.seq, f.stamp_us, f.channels, status=f.status, pad_status=f.pad_status)
            in stream
        )


def _check_emitted(frames: list, stream: bytes) -> None:
    for f in frames:
        raw = encode_frame(f.seq, f.stamp_us, f.channels, status=f.status, pad_status=f.pad_status)
        assert raw in stream


N_FUZZ = 30_000  # strings of each kind (10⁵ each took ~40 s of CI; the decoder is the same)


def test_fuzz_random_and_mutated_strings() -> None:
    """3·10⁴ random strings and 3·10⁴ mutated frame streams: no exception, only genuine frames,
    and every frame untouched by a mutation is recovered."""
    rng = np.random.default_rng(12345)
    t0 = time.perf_counter()
    # random strings, some seeded with sync words and plausible headers
    blob = rng.integers(0, 256, N_FUZZ * 64, dtype=np.uint8).tobytes()
    dec = FrameDecoder()
    emitted = 0
    history = b""
    for k in range(N_FUZZ):
        s = blob[k * 64 : k * 64 + int(rng.integers(0, 64))]
        if k % 3 == 0:
            s = SYNC + bytes([1, k % 70]) + s
        out = dec.feed(s)
        history = (history + s)[-2000:]
        emitted += len(out)
        _check_emitted(out, history)
    random_time = time.perf_counter() - t0
    # mutated streams: 6 frames, one random mutation each
    base = make_frames(6, 3, seed=1)
    sizes = [len(b) for b in base]
    stream = b"".join(base)
    starts = np.cumsum([0, *sizes])
    lost_intact = 0
    t1 = time.perf_counter()
    for k in range(N_FUZZ):
        pos = int(rng.integers(0, len(stream)))
        kind = k % 4
        if kind == 0:  # bit flip
            m = bytearray(stream)
            m[pos] ^= 1 << int(rng.integers(0, 8))
            mutated = bytes(m)
        elif kind == 1:  # deletion
            mutated = stream[:pos] + stream[pos + int(rng.integers(1, 20)) :]
        elif kind == 2:  # insertion of garbage
            mutated = (
                stream[:pos]
                + bytes(rng.integers(0, 256, int(rng.integers(1, 20)), dtype=np.uint8))
                + stream[pos:]
            )
        else:  # a sync word dropped in
            mutated = stream[:pos] + SYNC + stream[pos:]
        d = FrameDecoder()
        got = d.feed(mutated[: len(mutated) // 2]) + d.feed(mutated[len(mutated) // 2 :])
        seqs = {f.seq for f in got}
        hit = int(np.searchsorted(starts, pos, side="right") - 1)
        for s in range(6):
            if s != hit and (kind != 1 or s != hit + 1) and s not in seqs:
                lost_intact += 1
        if k % 50 == 0:
            _check_emitted(got, mutated)
    mutated_time = time.perf_counter() - t1
    print(
        f"\nfuzz: {N_FUZZ} random strings in {random_time:.2f} s ({emitted} frames emitted), "
        f"{N_FUZZ} mutated streams in {mutated_time:.2f} s, intact frames lost: {lost_intact}"
    )
    assert lost_intact == 0


@given(st.one_of(st.none(), st.integers(), st.text(max_size=10), st.lists(st.integers(0, 255))))
def test_non_bytes_input_decodes_to_nothing(value: object) -> None:
    dec = FrameDecoder()
    assert dec.feed(value) == []  # type: ignore[arg-type]
    assert dec.stats.bytes_in == 0
    # and the decoder still works afterwards
    assert len(dec.feed(make_frames(1, 2)[0])) == 1


# -- the compiled encoder and scanner against the code they replaced (reference_protocol.py)
def _same_output(new: list, old: list) -> None:  # type: ignore[type-arg]
    assert [(f.seq, f.stamp_us, f.status, f.pad_count) for f in new] == [
        (f.seq, f.stamp_us, f.status, f.pad_count) for f in old
    ]
    for a, b in zip(new, old, strict=True):
        assert a.channels.dtype == b.channels.dtype and a.pad_status.dtype == b.pad_status.dtype
        # np.array_equal (same shape and values) is a tenth of assert_array_equal's cost;
        # the latter only to describe a difference
        if not np.array_equal(a.channels, b.channels):
            np.testing.assert_array_equal(a.channels, b.channels)
        if not np.array_equal(a.pad_status, b.pad_status):
            np.testing.assert_array_equal(a.pad_status, b.pad_status)


@given(
    pads=st.integers(1, MAX_PADS),
    seq=st.integers(-(2**20), 2**20),
    stamp=st.integers(0, 2**40),
    status=st.integers(0, 2**17),
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["uint16", "int64", "float64", "uint8", ">u2", "strided"]),
    with_status=st.booleans(),
)
def test_encoder_is_byte_identical_to_the_numpy_encoder(
    pads: int, seq: int, stamp: int, status: int, seed: int, kind: str, with_status: bool
) -> None:
    from reference_protocol import encode_frame as encode_old

    rng = np.random.default_rng(seed)
    ch = rng.integers(0, 256 if kind == "uint8" else 4096, (pads, 6))
    if kind == "strided":
        ch = np.repeat(ch.astype(np.uint16), 2, axis=1)[:, ::2]
    else:
        ch = ch.astype(kind)
    ps = rng.integers(-3, 600, pads) if with_status else None
    assert encode_frame(seq, stamp, ch, status=status, pad_status=ps) == encode_old(
        seq, stamp, ch, status=status, pad_status=ps
    )


@pytest.mark.parametrize("bad", [4096, 65535, -1])
def test_encoder_rejects_out_of_range_like_before(bad: int) -> None:
    for dtype in (np.uint16, np.int64):
        ch = np.zeros((3, 6), dtype=np.int64)
        ch[2, 5] = bad
        if dtype is np.uint16 and bad < 0:
            continue
        with pytest.raises(SkinError, match=r"12-bit counts in \[0, 4095\]"):
            encode_frame(0, 0, ch.astype(dtype))


def _compare_decoders(chunks: list[bytes], **kw: int) -> None:
    from reference_protocol import ReferenceFrameDecoder

    new, old = FrameDecoder(**kw), ReferenceFrameDecoder(**kw)
    for c in chunks:
        _same_output(new.feed(c), old.feed(c))
        assert new.stats == old.stats
        assert new.buffered == old.buffered
    # and the stacked form
    new, old = FrameDecoder(**kw), ReferenceFrameDecoder(**kw)
    for c in chunks:
        a, b = new.feed_batch(c), old.feed_batch(c)
        _same_output([f for x in a for f in x.frames()], [f for x in b for f in x.frames()])
        assert [len(x) for x in a] == [len(x) for x in b]
    assert new.stats == old.stats


@settings(max_examples=300)
@given(
    chunks=st.lists(st.binary(max_size=120), max_size=6),
    frames=st.lists(st.tuples(st.integers(1, 5), st.integers(0, 70000)), max_size=6),
    cuts=st.lists(st.integers(0, 2000), max_size=5),
    flips=st.lists(st.tuples(st.integers(0, 3000), st.integers(0, 7)), max_size=3),
    fixed=st.sampled_from([None, 2, 3]),
)
def test_decoder_equals_the_python_decoder_on_any_stream(
    chunks: list[bytes],
    frames: list[tuple[int, int]],
    cuts: list[int],
    flips: list[tuple[int, int]],
    fixed: int | None,
) -> None:
    """Random bytes, valid frames of mixed pad counts, sync words, bit flips, and any
    chunking: the same frames, counters and buffered bytes as the pure-Python decoder."""
    rng = np.random.default_rng(len(chunks) + 7 * len(frames))
    parts = []
    for k, (pads, seq) in enumerate(frames):
        parts.append(chunks[k] if k < len(chunks) else b"")
        parts.append(
            encode_frame(
                seq, 1000 * k, rng.integers(0, 4096, (pads, 6)), pad_status=rng.integers(0, 4, pads)
            )
        )
        if k % 2:
            parts.append(SYNC + bytes([1, pads]))
    stream = bytearray(b"".join(parts + chunks[len(frames) :]))
    for pos, bit in flips:
        if stream:
            stream[pos % len(stream)] ^= 1 << bit
    data = bytes(stream)
    points = sorted({c % (len(data) + 1) for c in cuts})
    pieces = [data[a:b] for a, b in zip([0, *points], [*points, len(data)], strict=True)]
    _compare_decoders(pieces, **({} if fixed is None else {"pad_count": fixed}))


def test_decoder_equals_the_python_decoder_on_mutated_streams() -> None:
    """Deletions, insertions, bit flips, sync words and over-range values in 6-frame
    streams, split in two: identical to the pure-Python decoder."""
    rng = np.random.default_rng(99)
    base = make_frames(6, 3, seed=1)
    over = bytearray(encode_frame(9, 0, np.zeros((3, 6), dtype=int)))
    over[12:14] = (5000).to_bytes(2, "little")
    over[-2:] = crc16_ccitt(bytes(over[2:-2])).to_bytes(2, "little")
    stream = b"".join(base[:3]) + bytes(over) + b"".join(base[3:])
    for k in range(3000):
        pos = int(rng.integers(0, len(stream)))
        kind = k % 4
        if kind == 0:
            m = bytearray(stream)
            m[pos] ^= 1 << int(rng.integers(0, 8))
            mutated = bytes(m)
        elif kind == 1:
            mutated = stream[:pos] + stream[pos + int(rng.integers(1, 20)) :]
        elif kind == 2:
            junk = bytes(rng.integers(0, 256, int(rng.integers(1, 20)), dtype=np.uint8))
            mutated = stream[:pos] + junk + stream[pos:]
        else:
            mutated = stream[:pos] + SYNC + stream[pos:]
        cut = int(rng.integers(0, len(mutated) + 1))
        _compare_decoders([mutated[:cut], mutated[cut:], b""])


def test_encoder_errors_keep_their_precedence() -> None:
    ch = np.full((3, 6), 4096, dtype=np.uint16)
    for c in (ch, ch.astype(np.int64)):
        with pytest.raises(SkinError, match="12-bit"):
            encode_frame(0, 0, c, pad_status=[0, 0])
    with pytest.raises(SkinError, match="pad_status"):
        encode_frame(0, 0, np.zeros((3, 6), dtype=np.uint16), pad_status=[0, 0])
    # any layout of the counts encodes the same bytes
    t = np.arange(18, dtype=np.int64).reshape(6, 3).T
    assert encode_frame(1, 2, t) == encode_frame(1, 2, np.ascontiguousarray(t))


def test_encode_frames_is_the_frames_one_by_one() -> None:
    rng = np.random.default_rng(2)
    ch = rng.integers(0, 4096, (5, 3, 6)).astype(np.uint16)
    stamps = np.array([2**32 - 2, 2**32 - 1, 2**32, 7, 2**40])
    want = b"".join(encode_frame(65534 + j, int(stamps[j]), ch[j]) for j in range(5))
    assert encode_frames(65534, stamps, ch) == want
    ch[4, 2, 1] = 4096
    with pytest.raises(SkinError, match="12-bit"):
        encode_frames(0, stamps, ch)
    with pytest.raises(SkinError, match="shape"):
        encode_frames(0, stamps[:2], ch)


def test_a_frame_batch_decodes_like_its_frames() -> None:
    from safetouch.skin import SimulatedSkin, TouchConfig, TouchDecoder, nominal_calibration

    skin = SimulatedSkin(3, seed=1)
    force = np.zeros((150, 3))
    force[60:, 1] = 6.0
    ch = skin.step_many(np.full((150, 3), 0.3), np.full((150, 3), 0.6), force)
    stamps = np.arange(150) * 1000 + 2**32 - 50_000  # the board clock wraps
    data = encode_frames(7, stamps, ch)
    config = TouchConfig(baseline_frames=40)
    by_frame, by_batch = (TouchDecoder(nominal_calibration(3), config) for _ in range(2))
    for part in (slice(0, 2), slice(2, 3), slice(3, 150)):  # 147 frames: split in 64s
        chunk = data[part.start * frame_size(3) : part.stop * frame_size(3)]
        want = by_frame.update_frames(FrameDecoder(3).feed(chunk))
        (batch,) = FrameDecoder(3).feed_batch(chunk)
        got = by_batch.update_frame_batch(batch)
        for field in ("touched", "u", "v", "force", "fault", "ready"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
    assert by_batch.touched[1] and by_frame.frames == by_batch.frames == 150
