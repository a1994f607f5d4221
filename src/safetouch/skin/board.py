"""The simulated sensor board: its firmware in a thread writing into a pseudo-terminal, or
in a child process (paper §2.1 hardware, ``docs/skin.md``).

:class:`SimulatedBoard` is the board's firmware in a thread: every sample period it
samples a :class:`~safetouch.skin.simulated_skin.SimulatedSkin` under a touch script,
encodes a frame and writes it to the master side of a pty; the slave side is the "cable"
a :class:`~safetouch.skin.serial_link.SerialReader` opens. It keeps the schedule: frames
a stalled writer could not deliver are dropped and counted, never queued without bound.
:class:`BoardProcess` runs one in a child process (as real hardware competes for no
interpreter lock). Every name is also importable from :mod:`safetouch.skin.serial_link`.

Times are ``time.perf_counter()`` seconds (monotonic, shared by all threads).
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SerialLinkError, SkinError
from safetouch.skin.background import Background, Threaded
from safetouch.skin.pad_model import PadFault
from safetouch.skin.paper_readout import DEFAULT_READOUT, PaperSkin, check_readout, make_skin
from safetouch.skin.protocol import (
    PAD_OVERCURRENT,
    STATUS_OVERRUN,
    encode_frame,
)
from safetouch.skin.simulated_skin import SimulatedSkin

FloatArray = npt.NDArray[np.float64]
TouchScript = Callable[[float], tuple[FloatArray, FloatArray, FloatArray]]
"""A touch pattern: board time t (s) → (u, v, force) arrays of shape (P,)."""


# -- the simulated board -------------------------------------------------------------------
def demo_script(
    pad_count: int, period: float = 2.0, idle: float = 1.0, peak: float = 12.0
) -> TouchScript:
    """A scripted touch pattern: after ``idle`` s untouched, each pad in turn is pressed.

    Each press lasts ``period`` s: 0.4·period ramp up to ``peak``·(0.5 … 1) N, a hold
    while the finger slides across the pad, and a ramp down; pads take turns in order.

    Returns:
        A :data:`TouchScript`.
    """

    def script(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        u = np.full(pad_count, 0.5)
        v = np.full(pad_count, 0.5)
        f = np.zeros(pad_count)
        if t >= idle:
            k, phase = divmod((t - idle) / period, 1.0)
            pad = int(k) % pad_count
            amp = peak * (0.5 + 0.5 * ((pad * 7) % 11) / 10)
            shape = min(phase / 0.3, 1.0, (1.0 - phase) / 0.3) if phase < 0.9 else 0.0
            f[pad] = amp * max(shape, 0.0)
            u[pad] = 0.2 + 0.6 * phase
            v[pad] = 0.3 + 0.4 * np.sin(np.pi * phase)
        return u, v, f

    return script


class SimulatedBoard(Threaded):
    """A sensor board writing frames from the pad model into a pseudo-terminal.

    Args:
        skin: the simulated pads (its ``rate_hz`` is the frame rate).
        script: the touch pattern; untouched if None.
        link: if given, a symlink created at this path to the pty (like socat's
            ``link=``), so a reader can reopen the same path after a board restart.
        fifo_bytes: size of the board's output FIFO (bytes); the pty itself buffers
            ~20 kB. Frames that do not fit are dropped and counted.
    """

    def __init__(
        self,
        skin: SimulatedSkin,
        script: TouchScript | None = None,
        link: str | Path | None = None,
        fifo_bytes: int = 64 * 1024,
    ) -> None:
        self.skin = skin
        self.script = script
        self.link = Path(link) if link is not None else None
        # compile or load the frame encoder now rather than in the first board period
        jit.warm_up("safetouch.skin.protocol_kernels")
        self.frames_written = 0
        """Frames handed to the output FIFO."""
        self.frames_dropped = 0
        """Frames dropped because the FIFO was full (nobody reading, or too slowly)."""
        self.fifo_bytes = fifo_bytes
        self._out = bytearray()
        self.write_times = np.full(65536, np.nan)
        """Host time (perf_counter, s) each sequence number was sent (queued to the pty)."""
        self._master = -1
        self._slave = -1
        self.port_name = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._faults: list[tuple[float, int, PadFault | None]] = []
        self._lock = threading.Lock()

    def open(self) -> str:
        """Create the pty (and the symlink); returns the path a reader opens."""
        if self._master >= 0:
            return self.port_name
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.port_name = os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + f".{os.getpid()}.tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.port_name)
            os.replace(tmp, self.link)
            return str(self.link)
        return self.port_name

    def start(self) -> SimulatedBoard:
        """Open (if needed) and start writing frames in a thread."""
        self.open()
        if self._thread is not None:
            raise SkinError("simulated board already started")
        self._start_thread("skin-board")
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop writing (joined with ``timeout``), close the pty, remove the symlink."""
        self._stop_thread(timeout)
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1
        if self.link is not None and self.link.is_symlink():
            with contextlib.suppress(OSError):
                if os.readlink(self.link) == self.port_name:
                    self.link.unlink()

    def schedule_fault(self, t: float, pad: int, fault: PadFault | None) -> None:
        """Inject ``fault`` on ``pad`` at board time ``t`` (s); None clears the pad's faults."""
        with self._lock:
            self._faults.append((t, pad, fault))
            self._faults.sort(key=lambda x: x[0])

    def _run(self) -> None:
        skin = self.skin
        dt = skin.dt
        p = skin.pad_count
        zeros = np.zeros(p)
        half = np.full(p, 0.5)
        iy_limit = skin.iy_overcurrent if isinstance(skin, PaperSkin) else 1000.0
        t0 = time.perf_counter()
        k = 0
        while not self._stop.is_set():
            deadline = t0 + k * dt
            now = time.perf_counter()
            if deadline > now:
                self._stop.wait(deadline - now)
                continue
            t_board = k * dt
            self._apply_faults(t_board)
            if self.script is not None:
                u, v, f = self.script(t_board)
            else:
                u, v, f = half, half, zeros
            ch = skin.step(u, v, f)
            status = STATUS_OVERRUN if now - deadline > 2 * dt else 0
            pad_status = np.where(ch[:, 4] > 1000, PAD_OVERCURRENT, 0) | np.where(
                ch[:, 5] > iy_limit, PAD_OVERCURRENT, 0
            )
            data = encode_frame(k, round(t_board * 1e6), ch, status=status, pad_status=pad_status)
            # the board's output FIFO: bounded; a frame that does not fit is dropped
            if len(self._out) + len(data) <= self.fifo_bytes:
                self.write_times[k & 0xFFFF] = time.perf_counter()
                self._out += data
                self.frames_written += 1
            else:
                self.frames_dropped += 1
            k += 1
            self._flush(t0 + k * dt)

    def _apply_faults(self, t: float) -> None:
        with self._lock:
            while self._faults and self._faults[0][0] <= t:
                _, pad, fault = self._faults.pop(0)
                if fault is None:
                    self.skin.clear_faults(pad)
                else:
                    self.skin.inject_fault(pad, fault)

    def _flush(self, until: float) -> None:
        """Write the FIFO to the pty until it is empty or the next frame is due."""
        while self._out and not self._stop.is_set():
            try:
                n = os.write(self._master, self._out)
                del self._out[:n]
                continue
            except BlockingIOError:
                pass
            except OSError as e:
                if e.errno in (errno.EIO, errno.EBADF):
                    self._out.clear()
                    return
                raise
            wait = until - time.perf_counter()
            if wait <= 0:
                return
            select.select([], [self._master], [], min(wait, 0.05))


# -- the simulated board in its own process (a separate device, as real hardware is) --------
@dataclass(frozen=True)
class BoardSpec:
    """What :class:`BoardProcess` simulates (picklable).

    Attributes:
        pad_count: pads on the board.
        rate_hz: frame rate (Hz).
        seed: seed of the pads' part-to-part variation and noise.
        demo: run :func:`demo_script` (True) or leave the pads untouched (False).
        period: seconds per pad in the demo script.
        idle: untouched seconds before the demo script starts.
        peak: peak force of the demo script (N).
        faults: ``(t, pad, "kind:target")`` faults to inject at board time t (s).
        fifo_bytes: the board's output FIFO (bytes), see :class:`SimulatedBoard`.
        readout: the pads' read-out, ``"four_wire"`` (TSC2046 scheme) or ``"paper"``
            (the paper's swept lower layer, :mod:`~safetouch.skin.paper_readout`).
    """

    pad_count: int
    rate_hz: float = 1000.0
    seed: int = 0
    demo: bool = True
    period: float = 2.0
    idle: float = 1.0
    peak: float = 12.0
    faults: tuple[tuple[float, int, str], ...] = ()
    fifo_bytes: int = 64 * 1024
    readout: str = DEFAULT_READOUT

    def __post_init__(self) -> None:
        check_readout(self.readout)

    @staticmethod
    def from_toml(text: str, source: str = "<board>") -> BoardSpec:
        """A spec from a board file's ``[skin]`` table, e.g.
        ``[skin]\\npad_count = 4\\nreadout = "paper"`` (fields as the attributes; missing
        ones keep their defaults, ``faults`` excepted).

        Raises:
            SkinError: unreadable TOML, no ``[skin]`` table, or a bad field (named).
        """
        import dataclasses
        import tomllib

        try:
            table = tomllib.loads(text).get("skin")
        except tomllib.TOMLDecodeError as e:
            raise SkinError(f"{source}: not a TOML board file: {e}") from e
        if not isinstance(table, dict):
            raise SkinError(f"{source}: no [skin] table")
        names = {f.name for f in dataclasses.fields(BoardSpec)} - {"faults"}
        unknown = sorted(set(table) - names)
        if unknown:
            raise SkinError(
                f"{source}: [skin] {unknown[0]}: unknown field, expected {sorted(names)}"
            )
        if "pad_count" not in table:
            raise SkinError(f"{source}: [skin] pad_count: missing")
        try:
            return BoardSpec(**table)
        except TypeError as e:
            raise SkinError(f"{source}: [skin]: {e}") from e


def _board_main(
    spec: BoardSpec,
    link: str | None,
    conn: object,
    stop: object,
    times: object,
    counters: object,
) -> None:  # pragma: no cover - runs in the child process
    skin = make_skin(spec.readout, spec.pad_count, rate_hz=spec.rate_hz, seed=spec.seed)
    script = demo_script(spec.pad_count, spec.period, spec.idle, spec.peak) if spec.demo else None
    board = SimulatedBoard(skin, script, link=link, fifo_bytes=spec.fifo_bytes)
    board.write_times = np.frombuffer(times, dtype=np.float64)  # type: ignore[call-overload]
    for t, pad, text in spec.faults:
        board.schedule_fault(t, pad, PadFault.parse(text))
    try:
        path = board.open()
        board.start()
        conn.send(path)  # type: ignore[attr-defined]
        while not stop.wait(0.05):  # type: ignore[attr-defined]
            counters[0] = board.frames_written  # type: ignore[index]
            counters[1] = board.frames_dropped  # type: ignore[index]
    except Exception as e:
        conn.send(e)  # type: ignore[attr-defined]
    finally:
        board.stop()
        counters[0] = board.frames_written  # type: ignore[index]
        counters[1] = board.frames_dropped  # type: ignore[index]


class BoardProcess(Background):
    """A :class:`SimulatedBoard` in a child process, so that it competes with the reader
    for the CPU as real hardware would not — and not for the interpreter lock.

    Args:
        spec: what to simulate.
        link: optional symlink path to the pty.
        start_timeout: seconds to wait for the child to come up.
    """

    def __init__(
        self, spec: BoardSpec, link: str | Path | None = None, start_timeout: float = 20.0
    ) -> None:
        import multiprocessing as mp

        self.spec = spec
        self.link = None if link is None else str(link)
        self.start_timeout = start_timeout
        self._ctx = mp.get_context("spawn")
        self._times = self._ctx.RawArray("d", 65536)
        self._counters = self._ctx.RawArray("q", 2)
        self._stop = self._ctx.Event()
        self._proc: object | None = None
        self.port_name = ""
        np.frombuffer(self._times, dtype=np.float64)[:] = np.nan

    @property
    def write_times(self) -> FloatArray:
        """(65536,) send time (perf_counter, s) per sequence number (shared with the child)."""
        return np.frombuffer(self._times, dtype=np.float64)

    @property
    def frames_written(self) -> int:
        """Frames the board has sent."""
        return int(self._counters[0])

    @property
    def frames_dropped(self) -> int:
        """Frames the board dropped (its FIFO was full)."""
        return int(self._counters[1])

    def start(self) -> str:
        """Start the child; returns the path to open.

        Raises:
            SerialLinkError: the child did not come up in time or failed.
        """
        parent, child = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(
            target=_board_main,
            args=(self.spec, self.link, child, self._stop, self._times, self._counters),
            daemon=True,
        )
        proc.start()
        self._proc = proc
        if not parent.poll(self.start_timeout):
            self.stop()
            raise SerialLinkError(
                f"simulated board process did not start in {self.start_timeout} s"
            )
        msg = parent.recv()
        if isinstance(msg, Exception):
            self.stop()
            raise SerialLinkError(f"simulated board process failed: {msg}")
        self.port_name = str(msg)
        return self.port_name

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the child (joined with ``timeout``, then terminated)."""
        self._stop.set()
        proc = self._proc
        if proc is not None:
            proc.join(timeout)  # type: ignore[attr-defined]
            if proc.is_alive():  # type: ignore[attr-defined]
                proc.terminate()  # type: ignore[attr-defined]
                proc.join(timeout)  # type: ignore[attr-defined]
        self._proc = None
