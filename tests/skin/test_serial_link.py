"""The real serial path: pyserial over a pseudo-terminal (and loop://), a simulated board
in its own process, frame loss, latency, a lost port and reconnection."""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

import numpy as np
import pytest

import safetouch
from safetouch.errors import SerialLinkError
from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.cuff import SkinLayout
from safetouch.skin.protocol import encode_frame
from safetouch.skin.serial_link import (
    BoardProcess,
    BoardSpec,
    SerialReader,
    SimulatedBoard,
    demo_script,
)
from safetouch.skin.simulated_skin import SimulatedSkin
from safetouch.skin.touch import TouchDecoder

CUFFS = safetouch.load_robot("cora").description.cuffs
P = sum(c.pad_count for c in CUFFS)


@functools.cache
def layout() -> SkinLayout:
    """CORA's skin layout, built on first use: not at import, where its kernels would
    load (or, cold, compile) in every test worker during collection (tests/conftest.py)."""
    return SkinLayout.from_cuffs(CUFFS)


def wait_for(cond, timeout: float) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_loop_url_through_pyserial() -> None:
    frames = [encode_frame(k, 1000 * k, np.full((4, 6), k)) for k in range(5)]
    with SerialReader("loop://", pad_count=4) as reader:
        assert reader.port is not None
        reader.port.write(b"garbage" + b"".join(frames))
        got = []
        end = time.monotonic() + 2.0
        while len(got) < 5 and time.monotonic() < end:
            tf = reader.get(0.1)
            if tf is not None:
                got.append(tf)
    assert [t.frame.seq for t in got] == list(range(5))
    assert all(t.host_time > 0 for t in got)
    assert reader.status.decoder.bytes_skipped == 7


def test_unopenable_port_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SerialLinkError, match=r"cannot open serial port '.*/nope'"):
        SerialReader(str(tmp_path / "nope")).start()


def test_pty_end_to_end_at_1khz_no_frame_lost_and_latency() -> None:
    """Board process → pty → pyserial reader thread → frames → touches → SkinContact.

    3 s by default; ``SAFETOUCH_PTY_SECONDS=10`` runs the issue's 10 s check."""
    seconds = float(os.environ.get("SAFETOUCH_PTY_SECONDS", "3"))
    cal = SkinCalibration.nominal(P)
    dec = TouchDecoder(cal)
    with BoardProcess(BoardSpec(P, period=0.4, idle=0.6, fifo_bytes=512 * 1024)) as board:
        reader = SerialReader(board.port_name, pad_count=P).start()
        try:
            seqs, latency, contacts = [], [], 0
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                tf = reader.get(0.1)
                if tf is None:
                    continue
                items = [tf, *reader.get_all()]  # decode what has arrived as one batch
                batch = dec.update_frames([i.frame for i in items])
                for j, item in enumerate(items):
                    seqs.append(item.frame.seq)
                    found = layout().contacts(batch.row(j), item.frame.stamp_us * 1e-6)
                    if found:
                        contacts += len(found)
                        latency.append(time.perf_counter() - board.write_times[item.frame.seq])
            status = reader.status
        finally:
            reader.stop()
    lat = np.array(latency) * 1e3
    span = seqs[-1] - seqs[0] + 1
    print(
        f"\npty at 1 kHz for {seconds:.0f} s: {len(seqs)} frames received, sequence span {span}, "
        f"gaps {status.decoder.gaps}, crc errors {status.decoder.crc_errors}, board dropped "
        f"{board.frames_dropped}; board write → SkinContact latency "
        f"median {np.median(lat):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, "
        f"max {lat.max():.2f} ms ({lat.size} frames with contacts)"
    )
    # The board process makes its frames in real time: 1 kHz with a core to spare; on a
    # machine loaded beyond its cores (make test) it makes fewer, none of them lost.
    cores = os.cpu_count() or 1
    assert len(seqs) >= 0.9 * seconds * 1000 / max(1.0, os.getloadavg()[0] / cores)
    assert status.decoder.gaps == 0 and status.decoder.crc_errors == 0
    assert len(seqs) == span  # every frame between the first and the last arrived
    assert board.frames_dropped == 0
    assert contacts > 0
    assert np.median(lat) < 50.0


def test_lost_port_is_reported_and_reconnected(tmp_path: Path) -> None:
    link = tmp_path / "skin0"
    skin = SimulatedSkin(4, rate_hz=500.0)
    board = SimulatedBoard(skin, demo_script(4), link=link).start()
    reader = SerialReader(str(link), pad_count=4, reconnect_interval=0.05).start()
    try:
        assert wait_for(lambda: reader.status.decoder.frames > 20, 5.0)
        board.stop()
        assert wait_for(lambda: not reader.status.connected, 5.0)
        assert "lost" in (reader.status.last_error or "") or "cannot open" in (
            reader.status.last_error or ""
        )
        assert wait_for(lambda: reader.status.failed_attempts > 0, 5.0)
        # the board comes back on the same path: the reader reopens it
        board2 = SimulatedBoard(SimulatedSkin(4, rate_hz=500.0), link=link).start()
        try:
            assert wait_for(lambda: reader.status.connected and reader.status.reconnects == 1, 5.0)
            before = reader.status.decoder.frames
            assert wait_for(lambda: reader.status.decoder.frames > before + 20, 5.0)
        finally:
            board2.stop()
    finally:
        reader.stop()
        board.stop()


def test_gives_up_with_an_error_after_max_reconnects(tmp_path: Path) -> None:
    link = tmp_path / "skin1"
    board = SimulatedBoard(SimulatedSkin(2, rate_hz=200.0), link=link).start()
    reader = SerialReader(str(link), reconnect_interval=0.02, max_reconnects=3).start()
    try:
        board.stop()
        end = time.monotonic() + 5.0
        with pytest.raises(SerialLinkError, match="not back after 3 attempts"):
            while time.monotonic() < end:
                reader.get(0.05)
    finally:
        t0 = time.monotonic()
        reader.stop(timeout=2.0)
        assert time.monotonic() - t0 < 2.0
