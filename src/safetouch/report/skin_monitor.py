"""``safetouch skin monitor``'s live table: a board's pads, touches, faults and counters."""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.table import Table

from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.cuff import SkinLayout
from safetouch.skin.readings import FAULT_REASONS
from safetouch.skin.serial_link import SerialReader
from safetouch.skin.touch import TouchDecoder


def pad_table(
    layout: SkinLayout, readings: Any, status: Any, rate: float, ready: bool, port: str
) -> Table:
    """The live table: one row per pad (cuff, touch, force N, u, v, fault) under a title
    with the link's state, the frame rate and the decoder's counters."""
    d = status.decoder
    link = "connected" if status.connected else f"DISCONNECTED ({status.last_error})"
    title = (
        f"{port}: {link} · {rate:7.1f} frames/s · frames {d.frames} · crc errors "
        f"{d.crc_errors} · bad headers {d.bad_headers} · gaps {d.gaps} · skipped bytes "
        f"{d.bytes_skipped} · reconnects {status.reconnects}"
        + ("" if ready else " · measuring baseline (keep the skin untouched)")
    )
    table = Table(title=title, title_justify="left")
    for col in ("cuff", "pad", "touch", "force [N]", "u", "v", "fault"):
        table.add_column(col)
    if readings is None:
        return table
    for i in range(layout.pad_count):
        cuff = layout.cuffs[int(layout.cuff_of_pad[i])].name
        touched = bool(readings.touched[i])
        fault = FAULT_REASONS[int(readings.fault[i])] or ""
        table.add_row(
            cuff,
            str(int(layout.local_pad[i])),
            "[bold red]TOUCH[/]" if touched else "·",
            f"{readings.force[i]:6.2f}" if touched else "",
            f"{readings.u[i]:.2f}" if touched else "",
            f"{readings.v[i]:.2f}" if touched else "",
            f"[yellow]{fault}[/]" if fault else "",
        )
    return table


def monitor(
    layout: SkinLayout,
    calibration: SkinCalibration,
    port: str,
    baud: int = 2_000_000,
    rate_hz: float = 1000.0,
    seconds: float = 0.0,
    refresh_hz: float = 10.0,
    console: Console | None = None,
) -> None:
    """Read the board on ``port`` and keep a live table of its pads and counters.

    Args:
        layout: the cuffs the board covers (pad order).
        calibration: the pads' calibration (``layout.pad_count`` pads).
        port: a pyserial URL or device (``/dev/ttyUSB0``, a pty link, ``loop://``).
        baud: baud rate of a real port.
        rate_hz: the board's frame rate (Hz), for the touch decoder.
        seconds: how long (0: until Ctrl-C).
        refresh_hz: table redraws per second.
        console: where the table goes (a new one if None).

    Raises:
        SerialLinkError: the port cannot be opened.
    """
    decoder = TouchDecoder(calibration, rate_hz=rate_hz)
    console = console or Console()
    reader = SerialReader(port, baudrate=baud, pad_count=layout.pad_count).start()
    readings = None
    t_rate, n_rate, rate = time.monotonic(), 0, 0.0
    end = time.monotonic() + seconds if seconds else None
    try:
        with Live(
            pad_table(layout, None, reader.status, 0.0, False, port),
            console=console,
            auto_refresh=False,
            transient=False,
        ) as live:
            next_draw = time.monotonic()
            while end is None or time.monotonic() < end:
                tf = reader.get(0.05)
                batch = [tf] if tf is not None else []
                batch += reader.get_all()
                if batch:
                    readings = decoder.update_frames([i.frame for i in batch]).row(-1)
                n_rate += len(batch)
                now = time.monotonic()
                if now - t_rate >= 1.0:
                    rate, t_rate, n_rate = n_rate / (now - t_rate), now, 0
                if now >= next_draw:
                    live.update(
                        pad_table(layout, readings, reader.status, rate, decoder.ready, port),
                        refresh=True,
                    )
                    next_draw = now + 1.0 / refresh_hz
    except KeyboardInterrupt:
        pass
    finally:
        reader.stop()


__all__ = ["monitor", "pad_table"]
