"""The skin chain of one board tick as one compiled call per side, against the calls it
fuses: ``SimulatedSkin.sample_frames`` (force sums → bytes) against ``step_many`` +
``encode_frames``, and ``BoardHost.read`` (bytes → contacts) against
``FrameDecoder.feed_batch`` → ``TouchDecoder.update_frame_batch`` → ``SkinLayout.contacts``
— the same bytes, contacts, faults, decoder statistics and state, through touches,
faults, malformed frames and a backlog of more frames than one batch."""

from __future__ import annotations

import numpy as np
import pytest

from safetouch.errors import SkinError
from safetouch.model.robot import load_robot
from safetouch.skin import (
    HOST_FRAMES,
    BoardHost,
    FrameDecoder,
    PadFault,
    SimulatedSkin,
    SkinCalibration,
    SkinLayout,
    TouchConfig,
    TouchDecoder,
    encode_frames,
)


def _sums(rng: np.random.Generator, k: int, p: int) -> tuple[np.ndarray, ...]:
    """(k, p) force sums Σ N, Σ N·u, Σ N·v: about one pad in four pressed, by one or two
    contacts each."""
    force = np.where(rng.random((k, p)) < 0.25, rng.uniform(0.1, 20.0, (k, p)), 0.0)
    u = rng.uniform(0, 1, (k, p))
    v = rng.uniform(0, 1, (k, p))
    return force, force * u, force * v


def test_sample_frames_equal_the_counts_and_frames_of_step_many() -> None:
    """Runs of 1 … 60 samples (across the noise blocks of ~21 samples), a fault injected
    in between: the bytes of step_many + encode_frames, the same clock and state, and
    the sums consumed."""
    p, rows = 32, 64
    rng = np.random.default_rng(7)
    fused, twin = SimulatedSkin(p, seed=4), SimulatedSkin(p, seed=4)
    sums = tuple(np.zeros((rows, p)) for _ in range(3))
    stamps = np.arange(rows, dtype=np.int64) * 1000 + (1 << 32) - 5000  # wraps
    seq = 65_530  # wraps too
    for n, k in enumerate((1, 2, 60, 21, 5, 64, 3)):
        if n == 4:
            for skin in (fused, twin):
                skin.inject_fault(3, PadFault.parse("stuck:z1"))
        force, fu, fv = _sums(rng, k, p)
        for acc, x in zip(sums, (force, fu, fv), strict=True):
            acc[:k] = x
        touched = force > 0
        u = np.divide(fu, force, out=np.full(force.shape, 0.5), where=touched)
        v = np.divide(fv, force, out=np.full(force.shape, 0.5), where=touched)
        want = encode_frames(seq, stamps[:k], twin.step_many(u, v, force))
        got = bytes(fused.sample_frames(*sums, k, seq, stamps))
        assert got == want, f"run {n} of {k} samples"
        assert fused.t == twin.t
        assert not any(a.any() for a in sums)
        seq += k
    for a, b in zip(fused._s, twin._s, strict=True):
        np.testing.assert_array_equal(a, b)


def test_sample_frames_rejects_what_it_cannot_sample() -> None:
    p = 8
    skin = SimulatedSkin(p, seed=1)
    good = tuple(np.zeros((4, p)) for _ in range(3))
    stamps = np.zeros(4, dtype=np.int64)
    cases = [
        ((np.zeros((4, p + 1)), *good[1:]), 1, stamps, "sums of shape"),
        ((good[0].astype(np.float32), *good[1:]), 1, stamps, "float64"),
        ((np.zeros((4, 2 * p))[:, ::2], *good[1:]), 1, stamps, "sums"),
        (good, 5, stamps, "k = 5"),
        (good, 1, np.zeros(3, dtype=np.int64), "stamps"),
        (good, 1, stamps.astype(np.int32), "int64"),
    ]
    for sums, k, st, text in cases:
        with pytest.raises(SkinError, match=text):
            skin.sample_frames(*sums, k, 0, st)
    skin.sample_frames(*good, 2, 0, stamps)  # checked once, then only the shapes
    with pytest.raises(SkinError, match="k = 9"):
        skin.sample_frames(*good, 9, 0, stamps)
    bad = np.zeros((4, p))
    bad[1, 2] = np.nan
    with pytest.raises(SkinError, match="NaN or inf"):
        skin.sample_frames(bad, *good[1:], 2, 0, stamps)


def _layout() -> SkinLayout:
    return SkinLayout.from_cuffs(load_robot("cora").description.cuffs)


def _board_bytes(layout: SkinLayout, n: int, seed: int) -> list[bytes]:
    """n frames of a board in chunks of 1 … 80 frames: idle through the start baseline,
    then presses on two cuffs, a fault, and malformed bytes (garbage, a corrupted CRC, a
    frame cut in two)."""
    rng = np.random.default_rng(seed)
    p = layout.pad_count
    skin = SimulatedSkin(p, seed=seed)
    stamps = np.arange(n, dtype=np.int64) * 1000
    chunks: list[bytes] = []
    j = 0
    sizes = [1, 2, 2, 80, 1, 3, 64, 65, 2, 1]
    while j < n:
        k = min(sizes[len(chunks) % len(sizes)], n - j)
        force = np.zeros((k, p))
        if j > 520:
            force[:, [1, 2, 17]] = rng.uniform(2.0, 12.0, 3)
        if j <= 700 < j + k:
            skin.inject_fault(9, PadFault.parse("open:x"))
        u = np.full((k, p), 0.3)
        data = bytearray(encode_frames(j, stamps[j : j + k], skin.step_many(u, u, force)))
        if len(chunks) % 7 == 3:
            data[len(data) // 2] ^= 0x40  # one frame's CRC fails
        if len(chunks) % 5 == 2:
            data = bytearray(rng.integers(0, 256, 17, dtype=np.uint8).tobytes()) + data
        chunks.append(bytes(data))
        j += k
    # a frame cut across two reads
    cut = [chunks[-2] + chunks[-1][:20], chunks[-1][20:]]
    return chunks[:-2] + cut


def test_board_host_reads_what_the_chain_of_calls_reads() -> None:
    layout = _layout()
    p = layout.pad_count
    cal = SkinCalibration.nominal(p)
    config = TouchConfig()
    host = BoardHost(layout, FrameDecoder(p), TouchDecoder(cal, config))
    framed = BoardHost(layout, FrameDecoder(p), TouchDecoder(cal, config))  # read_frame
    twin_dec, twin_touch = FrameDecoder(p), TouchDecoder(cal, config)
    touched = faulty = backlog = cut = 0
    for chunk in _board_bytes(layout, 1200, seed=5):
        got = host.read(chunk)
        frame = framed.read_frame(chunk)
        frames = twin_dec.feed_batch(chunk)
        cut += host.decoder.buffered > 0  # the bytes of a frame cut in two, held back
        assert host.decoder.buffered == twin_dec.buffered
        if not frames:
            assert got == ([], ()) and frame is None
            continue
        backlog += len(frames[0]) > HOST_FRAMES
        row = twin_touch.update_frame_batch(frames[0]).row(-1)
        stamp = int(frames[0].stamp_us[-1]) * 1e-6
        want = layout.contacts(row, stamp)
        want = want if row.ready else []
        assert got[1] == row.fault_texts()
        assert frame is not None and frame.stamp == stamp
        np.testing.assert_array_equal(frame.fault, row.fault)
        assert frame.fault_texts() == got[1]
        assert [(c.pad, c.force) for c in frame.contacts] == [(c.pad, c.force) for c in want]
        assert [(c.cuff, c.link, c.pad, c.force, c.stamp) for c in got[0]] == [
            (c.cuff, c.link, c.pad, c.force, c.stamp) for c in want
        ]
        for a, b in zip(got[0], want, strict=True):
            np.testing.assert_array_equal(a.point, b.point)
            np.testing.assert_array_equal(a.normal, b.normal)
        touched += bool(want)
        faulty += bool(got[1])
    assert touched > 5 and faulty > 5 and backlog >= 1 and cut >= 1
    assert host.decoder.stats == twin_dec.stats
    assert host.touch._last_stamp == twin_touch._last_stamp
    assert host.decoder.stats.crc_errors > 0 and host.decoder.stats.bytes_skipped > 0
    for name in ("baseline", "noise_g", "touched", "fault", "frames", "ready"):
        np.testing.assert_array_equal(getattr(host.touch, name), getattr(twin_touch, name))
    for a, b in zip(host.touch._state, twin_touch._state, strict=True):
        np.testing.assert_array_equal(a, b)


def test_board_host_reads_in_one_compiled_call_once_steady() -> None:
    """After the start baseline, a read of frames at the step of the last ones is one
    compiled call (scan, unpack, decode, contacts); a changed step (frames lost to a
    corrupted CRC, or another rate) takes a second one after the touch decoder's
    bookkeeping — and reads what the chain of calls reads either way."""
    layout = _layout()
    p = layout.pad_count
    cal = SkinCalibration.nominal(p)
    host = BoardHost(layout, FrameDecoder(p), TouchDecoder(cal))
    twin_dec, twin_touch = FrameDecoder(p), TouchDecoder(cal)
    read = host._read
    calls = []

    def counted(*args: object) -> object:
        calls.append(args[4])  # ``unpacked``: False for the first call of a read
        return read(*args)

    host._read = counted
    skin = SimulatedSkin(p, seed=3)
    force = np.zeros((2, p))
    force[:, 4] = 6.0
    u = np.full((2, p), 0.4)
    seen = []
    t_us = 0
    for j in range(0, 1400, 2):
        step = 1000 if j < 1000 else 2000  # the board slows down
        stamps = t_us + step * np.arange(1, 3, dtype=np.int64)
        t_us = int(stamps[-1])
        data = encode_frames(j, stamps, skin.step_many(u, u, force if j > 600 else 0 * force))
        calls.clear()
        got = host.read(data)
        frames = twin_dec.feed_batch(data)
        row = twin_touch.update_frame_batch(frames[0]).row(-1)
        want = layout.contacts(row, int(stamps[-1]) * 1e-6) if row.ready else []
        assert [(c.pad, c.force, c.stamp) for c in got[0]] == [
            (c.pad, c.force, c.stamp) for c in want
        ]
        seen.append((j, len(calls)))
    ready = TouchConfig().baseline_frames
    assert 0 < ready < 600
    assert all(n == 2 for j, n in seen if 0 < j and j + 2 <= ready)  # the start baseline
    assert all(n == 1 for j, n in seen if ready < j < 1000 or j > 1000)
    assert [n for j, n in seen if j in (0, 1000)] == [2, 2]  # a first or a new step
    assert got[0]  # the press is read
    for a, b in zip(host.touch._state, twin_touch._state, strict=True):
        np.testing.assert_array_equal(a, b)


def test_board_host_contacts_outlive_the_next_read() -> None:
    """The contacts' points are their own arrays, not views of the host's buffers."""
    layout = _layout()
    p = layout.pad_count
    host = BoardHost(layout, FrameDecoder(p), TouchDecoder(SkinCalibration.nominal(p)))
    held = []
    for chunk in _board_bytes(layout, 900, seed=2):
        contacts, _ = host.read(chunk)
        held += [(c, c.point.copy(), c.normal.copy()) for c in contacts]
    assert len(held) > 10
    for c, point, normal in held:
        np.testing.assert_array_equal(c.point, point)
        np.testing.assert_array_equal(c.normal, normal)


def test_board_host_needs_one_pad_count() -> None:
    layout = _layout()
    p = layout.pad_count
    with pytest.raises(SkinError, match="pads"):
        BoardHost(layout, FrameDecoder(), TouchDecoder(SkinCalibration.nominal(p)))
    with pytest.raises(SkinError, match="pads"):
        BoardHost(layout, FrameDecoder(p), TouchDecoder(SkinCalibration.nominal(p - 1)))
