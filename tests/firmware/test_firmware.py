"""The reference firmware (``firmware/safetouch_board.py``) on the host: CPython with
``fake_machine`` in place of MicroPython's ``machine``, its ADC backed by the paper
read-out's pad model. Its bytes go through the real ``FrameDecoder`` and ``TouchDecoder``:
once as straight bytes (with malformed data mixed in), once over a pty with pyserial; and
the same for the firmware's default scheme, the 4-wire read-out, its GPIO drive checked
by the bench (each conversion must be a TSC2046 measurement)."""

from __future__ import annotations

import importlib.util
import os
import sys
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import fake_machine  # noqa: E402

from safetouch.skin.calibration import SkinCalibration  # noqa: E402
from safetouch.skin.pad_model import ElectricalParameters  # noqa: E402
from safetouch.skin.paper_readout import (  # noqa: E402
    PaperSkin,
    SweepParameters,
    nominal_calibration,
    report_channels,
)
from safetouch.skin.protocol import Frame, FrameDecoder, frame_size  # noqa: E402
from safetouch.skin.readings import PadBatch  # noqa: E402
from safetouch.skin.serial_link import SerialReader  # noqa: E402
from safetouch.skin.simulated_skin import SimulatedSkin  # noqa: E402
from safetouch.skin.touch import TouchConfig, TouchDecoder  # noqa: E402

FIRMWARE = HERE.parents[1] / "firmware" / "safetouch_board.py"
PADS = 2
BASELINE = 100


@pytest.fixture(scope="module")
def calibration() -> SkinCalibration:
    return nominal_calibration(PADS, "paper")


def _load_firmware(bench: fake_machine.Bench) -> ModuleType:
    fake_machine.install(bench)
    spec = importlib.util.spec_from_file_location(f"safetouch_board_{id(bench)}", FIRMWARE)
    assert spec is not None and spec.loader is not None
    fw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fw)
    return fw


@pytest.fixture
def firmware() -> Iterator[tuple[ModuleType, fake_machine.Bench]]:
    """The firmware module bound to a fresh bench: nominal pads, 3 LSB ADC noise, wired
    as the firmware's PADS table says."""
    import ast

    tree = ast.parse(FIRMWARE.read_text())
    consts = {
        t.id: ast.literal_eval(n.value)
        for n in tree.body
        if isinstance(n, ast.Assign)
        for t in n.targets
        if isinstance(t, ast.Name) and t.id in ("PADS", "DAC_Y_MINUS", "DAC_Y_PLUS")
    }
    wiring = {
        pin: (pad, node) for pad, pins in enumerate(consts["PADS"]) for node, pin in enumerate(pins)
    }
    bench = fake_machine.Bench(
        PaperSkin(PADS, noise=False), wiring, (consts["DAC_Y_MINUS"], consts["DAC_Y_PLUS"]), seed=3
    )
    yield _load_firmware(bench), bench
    fake_machine.uninstall()


def _decode(calibration: SkinCalibration, frames: list[Frame]) -> PadBatch:
    dec = TouchDecoder(calibration, config=TouchConfig(baseline_frames=BASELINE))
    return dec.update_frames(frames)


def test_firmware_bytes_decode_to_the_touch_and_malformed_bytes_are_skipped(
    firmware: tuple[ModuleType, fake_machine.Bench],
    calibration: SkinCalibration,
) -> None:
    fw, bench = firmware
    board = fw.Board(uart=fw.UART(2), rate_hz=100_000, settle_us=0, scheme="paper")
    board.run(BASELINE + 20)
    bench.touches[0] = (0.3, 0.7, 6.0)
    board.run(40)
    # the firmware's report is the model's (report_channels) on the same conversions
    zero = np.array(board.zero)
    zero[:, 0] += 0.7  # any offsets: the same report
    np.testing.assert_allclose(
        [fw.report(r, board.levels, list(z)) for r, z in zip(board.reads, zero, strict=True)],
        report_channels(
            np.array(board.reads, float), SweepParameters(), ElectricalParameters(), zero
        ),
        rtol=1e-12,
    )
    data = bytes(bench.sink)
    n = frame_size(PADS)
    assert len(data) == 160 * n
    bad = bytearray(data[50 * n : 51 * n])
    bad[20] ^= 0x40  # one flipped bit in frame 50: a CRC error, that frame lost
    junk = b"\x00\xff junk \xa5"
    stream = junk + data[: 50 * n] + bytes(bad) + data[51 * n :]
    dec = FrameDecoder(pad_count=PADS)
    rng = np.random.default_rng(0)
    frames = []
    pos = 0
    while pos < len(stream):  # arbitrary chunks, as a serial port delivers them
        step = int(rng.integers(1, 200))
        frames += dec.feed(stream[pos : pos + step])
        pos += step
    st = dec.stats
    assert (st.frames, st.crc_errors, st.gaps, st.gap_events) == (159, 1, 1, 1)
    assert st.bytes_skipped >= len(junk)
    assert [f.seq for f in frames[:3]] == [0, 1, 2]
    r = _decode(calibration, frames)
    assert r.ready[-1] and not r.fault[-1].any()
    assert list(r.touched[-1]) == [True, False]
    assert r.u[-1, 0] == pytest.approx(0.3, abs=0.03)
    assert r.v[-1, 0] == pytest.approx(0.7, abs=0.03)
    assert r.force[-1, 0] == pytest.approx(6.0, rel=0.1)


def test_firmware_over_a_pty_through_pyserial(
    firmware: tuple[ModuleType, fake_machine.Bench],
    calibration: SkinCalibration,
) -> None:
    fw, bench = firmware
    master, slave = os.openpty()
    tty.setraw(slave)
    bench.sink = master
    total = BASELINE + 60
    try:
        with SerialReader(os.ttyname(slave), pad_count=PADS) as reader:
            board = fw.Board(uart=fw.UART(2), rate_hz=2000, settle_us=0, scheme="paper")

            def run() -> None:
                board.run(BASELINE + 10)
                bench.touches[1] = (0.65, 0.35, 15.0)
                board.run(50)

            writer = threading.Thread(target=run, daemon=True)
            writer.start()
            got = []
            end = time.monotonic() + 30.0
            while len(got) < total and time.monotonic() < end:
                got += reader.get_all() or []
                time.sleep(0.01)
            writer.join(5.0)
            assert reader.status.decoder.crc_errors == 0
    finally:
        os.close(master)
        os.close(slave)
    assert len(got) == total
    r = _decode(calibration, [t.frame for t in got])
    assert list(r.touched[-1]) == [False, True]
    assert r.u[-1, 1] == pytest.approx(0.65, abs=0.03)
    assert r.v[-1, 1] == pytest.approx(0.35, abs=0.03)
    assert r.force[-1, 1] == pytest.approx(15.0, rel=0.1)


def test_four_wire_firmware_drives_the_tsc2046_phases_and_decodes() -> None:
    """``SCHEME = "four_wire"`` (the default, as the host's board model): the GPIOs drive
    the X layer, the Y layer and Y+ → X− in turn (the bench rejects any other drive); the
    six raw counts decode with the nominal 4-wire calibration to the touch."""
    import ast

    tree = ast.parse(FIRMWARE.read_text())
    pads = next(
        ast.literal_eval(n.value)
        for n in tree.body
        if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "FOUR_WIRE_PADS"
    )
    wiring = {pin: (pad, e) for pad, (_, sense) in enumerate(pads) for e, pin in enumerate(sense)}
    bench = fake_machine.FourWireBench(
        SimulatedSkin(PADS, noise=False), wiring, (), drive=tuple(d for d, _ in pads), seed=4
    )
    try:
        fw = _load_firmware(bench)
        assert fw.SCHEME == "four_wire"
        board = fw.Board(uart=fw.UART(2), rate_hz=100_000, settle_us=0)
        board.run(BASELINE + 20)
        bench.touches[1] = (0.25, 0.6, 8.0)
        board.run(40)
    finally:
        fake_machine.uninstall()
    assert bench.conversions == 160 * PADS * 6
    assert set(bench.levels.values()) == {None}  # idle between frames: no foam current
    frames = FrameDecoder(pad_count=PADS).feed(bytes(bench.sink))
    assert len(frames) == 160 and not any(f.pad_status.any() for f in frames)
    r = _decode(SkinCalibration.nominal(PADS), frames)
    assert r.ready[-1] and not r.fault[-1].any()
    assert list(r.touched[-1]) == [False, True]
    assert r.u[-1, 1] == pytest.approx(0.25, abs=0.03)
    assert r.v[-1, 1] == pytest.approx(0.6, abs=0.03)
    assert r.force[-1, 1] == pytest.approx(8.0, rel=0.1)
