"""The sensor board's binary frame and a streaming decoder (``docs/skin-protocol.md``).

Frame layout (little-endian, ``L = 14 + 13·n`` bytes for ``n`` pads)::

    offset  size  field
    0       2     sync word A5 5A
    2       1     version (1)
    3       1     pad count n (1 … 64)
    4       2     sequence number (u16, wraps)
    6       4     board timestamp (µs, u32, wraps after ~71.6 min)
    10      2     frame status bits
    12      12·n  per pad six u16 channels (x, y, z1, z2, ix, iy), 12-bit values
    12+12n  n     per pad status bits (u8)
    12+13n  2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over bytes 2 … 12+13n−1

The decoder never raises on any input: malformed data is counted in
:class:`DecoderStats` and skipped.
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.pad_model import ADC_MAX, N_CHANNELS

SYNC = b"\xa5\x5a"
VERSION = 1
HEADER_SIZE = 12
CRC_SIZE = 2
CRC_POLY = 0x1021
"""CRC-16/CCITT-FALSE polynomial (x¹⁶ + x¹² + x⁵ + 1, no reflection)."""
CRC_INIT = 0xFFFF
"""CRC-16/CCITT-FALSE initial register."""
MAX_PADS = 64
PAD_BYTES = 2 * N_CHANNELS + 1
_RANGE_MESSAGE = f"channels: values must be 12-bit counts in [0, {ADC_MAX}]"
_U8 = np.dtype(np.uint8)
_U16 = np.dtype(np.uint16)
_NO_PAD_STATUS = np.zeros(MAX_PADS, dtype=np.uint8)
_MIN_FRAME = HEADER_SIZE + PAD_BYTES + CRC_SIZE  # one pad


def scan_capacity(n_bytes: int) -> int:
    """The length of the ``starts`` array a scan of ``n_bytes`` bytes needs (a frame
    takes at least ``_MIN_FRAME`` bytes)."""
    return n_bytes // _MIN_FRAME + 1


_KERNELS = "safetouch.skin.protocol_kernels"


# frame status bits
STATUS_OVERRUN = 1 << 0
"""The board missed its sample deadline (the frame is late, not lost)."""
STATUS_BROWNOUT = 1 << 1
"""The board's supply dipped since the previous frame."""
# pad status bits
PAD_OVERCURRENT = 1 << 0
"""The board saw a drive current above its limit on this pad."""
PAD_ADC_ERROR = 1 << 1
"""The ADC reported a conversion error on this pad."""


def frame_size(pad_count: int) -> int:
    """Length in bytes of a frame with ``pad_count`` pads."""
    return HEADER_SIZE + PAD_BYTES * pad_count + CRC_SIZE


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).

    ``crc16_ccitt(b"123456789") == 0x29B1``. Runs in C (:func:`binascii.crc_hqx`, the
    same CRC); the encoder and the scanner use the compiled table-driven
    ``protocol_kernels.crc16`` on their buffers, which the tests check against it.
    """
    return binascii.crc_hqx(data, crc)


class ScanCounters(NamedTuple):
    """The counters the scan kernel keeps for a :class:`FrameDecoder`, each a (1,) int64
    array updated in place (see :class:`DecoderStats`; ``last_seq`` is the sequence
    number of the last accepted frame, −1 before the first)."""

    skipped: npt.NDArray[np.int64]
    crc_errors: npt.NDArray[np.int64]
    bad_headers: npt.NDArray[np.int64]
    bad_values: npt.NDArray[np.int64]
    gaps: npt.NDArray[np.int64]
    gap_events: npt.NDArray[np.int64]
    last_seq: npt.NDArray[np.int64]


def new_scan_counters() -> ScanCounters:
    """Counters of a decoder that has seen nothing."""

    def zero() -> npt.NDArray[np.int64]:
        return np.zeros(1, dtype=np.int64)

    return ScanCounters(
        zero(), zero(), zero(), zero(), zero(), zero(), np.full(1, -1, dtype=np.int64)
    )


@dataclass(frozen=True, eq=False)
class Frame:
    """One decoded board frame.

    Attributes:
        seq: sequence number (u16, wraps).
        stamp_us: board timestamp (µs, u32, wraps).
        status: frame status bits (``STATUS_*``).
        channels: (n, 6) uint16 raw ADC counts per pad, order ``pad_model.CHANNELS``.
        pad_status: (n,) uint8 pad status bits (``PAD_*``).
        version: protocol version.
    """

    seq: int
    stamp_us: int
    status: int
    channels: npt.NDArray[np.uint16]
    pad_status: npt.NDArray[np.uint8]
    version: int = VERSION

    @property
    def pad_count(self) -> int:
        """Number of pads in the frame."""
        return int(self.channels.shape[0])


@dataclass(frozen=True, eq=False)
class FrameBatch:
    """Several decoded frames with the same pad count, stacked (the vectorised form).

    Attributes:
        seq: (k,) uint16 sequence numbers.
        stamp_us: (k,) uint32 board timestamps (µs).
        status: (k,) uint16 frame status bits.
        channels: (k, n, 6) uint16 raw counts.
        pad_status: (k, n) uint8 pad status bits.
    """

    seq: npt.NDArray[np.uint16]
    stamp_us: npt.NDArray[np.uint32]
    status: npt.NDArray[np.uint16]
    channels: npt.NDArray[np.uint16]
    pad_status: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.seq.shape[0])

    def frames(self) -> list[Frame]:
        """The batch as a list of :class:`Frame` (views into the batch arrays)."""
        seq = self.seq.tolist()
        stamp = self.stamp_us.tolist()
        status = self.status.tolist()
        return [
            Frame(seq[k], stamp[k], status[k], self.channels[k], self.pad_status[k])
            for k in range(len(seq))
        ]


@dataclass(frozen=True)
class DecoderStats:
    """Counters of a :class:`FrameDecoder` (a snapshot).

    Attributes:
        frames: frames decoded and emitted.
        bytes_in: bytes fed.
        bytes_skipped: bytes discarded while searching for a valid frame.
        crc_errors: candidate frames whose CRC did not match.
        bad_headers: candidates with a wrong version or an impossible pad count (length).
        bad_values: CRC-valid frames carrying a channel value above 12 bits (rejected).
        gaps: frames missing according to the sequence numbers.
        gap_events: number of discontinuities in the sequence numbers.
    """

    frames: int = 0
    bytes_in: int = 0
    bytes_skipped: int = 0
    crc_errors: int = 0
    bad_headers: int = 0
    bad_values: int = 0
    gaps: int = 0
    gap_events: int = 0


def encode_frame(
    seq: int,
    stamp_us: int,
    channels: npt.ArrayLike,
    *,
    status: int = 0,
    pad_status: npt.ArrayLike | None = None,
) -> bytes:
    """Encode one frame (what the simulated board, or a board's firmware, sends).

    Args:
        seq: sequence number, taken modulo 2¹⁶.
        stamp_us: board timestamp (µs), taken modulo 2³².
        channels: (n, 6) raw counts in [0, 4095], 1 ≤ n ≤ 64.
        status: frame status bits (u16).
        pad_status: (n,) pad status bits (u8); zeros if omitted.

    Returns:
        The frame bytes (``frame_size(n)`` long).

    Raises:
        SkinError: wrong shape, values outside 12 bits, or too many pads.
    """
    ch = np.asarray(channels)
    if ch.ndim != 2 or ch.shape[1] != N_CHANNELS:
        raise SkinError(f"channels: expected shape (n, {N_CHANNELS}), got {ch.shape}")
    n = ch.shape[0]
    if not (1 <= n <= MAX_PADS):
        raise SkinError(f"channels: {n} pads, a frame carries 1 … {MAX_PADS}")
    if ch.dtype is not _U16:  # uint16 (the pad model's counts) is checked in the kernel
        if ch.size and (ch.min() < 0 or ch.max() > ADC_MAX):
            raise SkinError(_RANGE_MESSAGE)
        ch = ch.astype("<u2", order="C")
    elif not (ch.flags.c_contiguous and ch.flags.writeable):
        ch = np.array(ch)  # the kernel is compiled for writable C arrays
    if pad_status is None:
        ps = _NO_PAD_STATUS
    else:
        ps = np.asarray(pad_status)
        if ps.shape != (n,):
            if ch.max() > ADC_MAX:  # the range is checked first, as it always was
                raise SkinError(_RANGE_MESSAGE)
            raise SkinError(f"pad_status: expected shape ({n},), got {ps.shape}")
        if ps.dtype is not _U8 or not (ps.flags.c_contiguous and ps.flags.writeable):
            ps = ps.astype(np.uint8, order="C")
    out = np.empty(HEADER_SIZE + PAD_BYTES * n + CRC_SIZE, dtype=np.uint8)
    ok = jit.kernels(_KERNELS).encode(
        int(seq & 0xFFFF), int(stamp_us & 0xFFFFFFFF), int(status & 0xFFFF), ch, ps, out
    )
    if not ok:
        raise SkinError(_RANGE_MESSAGE)
    return out.tobytes()


_ENTRY: dict[str, Any] = {}


def _entry(name: str) -> Any:
    """The compiled entry point (``jit.entry_point``) of the kernel ``name`` for the
    argument types this module passes (writable C arrays, read-only bytes for the scan),
    built once per process: numba's dispatch of a call costs more than encoding or
    scanning a frame does."""
    fn = _ENTRY.get(name)
    if fn is None:
        k = jit.kernels(_KERNELS)
        frame = np.zeros(_MIN_FRAME, dtype=np.uint8)
        starts = np.zeros(2, dtype=np.int64)
        ch = np.zeros((1, 1, N_CHANNELS), dtype=np.uint16)
        if name == "encode_many":
            stamps = np.zeros(1, dtype=np.int64)
            example: tuple[object, ...] = (0, stamps, 0, ch, _NO_PAD_STATUS, frame)
        elif name == "scan":
            read_only = np.frombuffer(bytes(_MIN_FRAME), dtype=np.uint8)
            example = (read_only, 0, MAX_PADS, starts, *new_scan_counters())
        else:  # unpack
            read_only = np.frombuffer(bytes(_MIN_FRAME), dtype=np.uint8)
            header = (np.empty(1, np.uint16), np.empty(1, np.uint32), np.empty(1, np.uint16))
            example = (read_only, starts, 0, 0, ch, np.empty((1, 1), np.uint8), *header)
        fn = _ENTRY[name] = jit.entry_point(getattr(k, name), *example)
    return fn


def _writable_c(a: np.ndarray) -> np.ndarray:
    """``a`` as the writable C-ordered array the kernels are compiled for (a copy only if
    it is not one)."""
    f = a.flags
    return a if f.c_contiguous and f.writeable else np.array(a)


def encode_frames(seq: int, stamps_us: npt.ArrayLike, channels: npt.ArrayLike) -> bytes:
    """Encode k consecutive frames at once: the bytes of :func:`encode_frame` for
    ``(seq + j, stamps_us[j], channels[j])``, j = 0 … k−1, concatenated (frame status and
    pad status 0).

    Args:
        seq: sequence number of the first frame (taken modulo 2¹⁶, as each one is).
        stamps_us: (k,) board timestamps (µs), each taken modulo 2³².
        channels: (k, n, 6) uint16 raw counts in [0, 4095], 1 ≤ n ≤ 64.

    Raises:
        SkinError: wrong shapes or dtype, values outside 12 bits, or too many pads.
    """
    ch = np.asarray(channels)
    if ch.ndim != 3 or ch.shape[2] != N_CHANNELS or ch.dtype is not _U16:
        raise SkinError(f"channels: expected uint16 of shape (k, n, {N_CHANNELS}), got {ch.shape}")
    k, n = ch.shape[:2]
    if not (1 <= n <= MAX_PADS):
        raise SkinError(f"channels: {n} pads, a frame carries 1 … {MAX_PADS}")
    stamps = _writable_c(np.asarray(stamps_us, dtype=np.int64))
    if stamps.shape != (k,):
        raise SkinError(f"stamps_us: expected shape ({k},), got {stamps.shape}")
    ch = _writable_c(ch)
    out = np.empty(k * frame_size(n), dtype=np.uint8)
    if k and not _entry("encode_many")(int(seq), stamps, 0, ch, _NO_PAD_STATUS, out):
        raise SkinError(_RANGE_MESSAGE)
    return out.tobytes()


class FrameDecoder:
    """Streaming frame decoder: bytes in any chunking → frames.

    Resynchronises on the sync word after garbage, rejects CRC failures, wrong versions,
    impossible pad counts and over-range values, notices sequence gaps and keeps
    :attr:`stats`. It never raises on any byte string. A frame is emitted as soon as its
    last byte arrives.

    Args:
        pad_count: if given, frames with another pad count are rejected as impossible.
        max_pads: the largest pad count accepted.
    """

    def __init__(self, pad_count: int | None = None, max_pads: int = MAX_PADS) -> None:
        if pad_count is not None and not (1 <= pad_count <= max_pads):
            raise SkinError(f"pad_count = {pad_count}: must be in 1 … {max_pads}")
        self.pad_count = pad_count
        self.max_pads = max_pads
        jit.warm_up(_KERNELS)  # compile or load the scanner now, not at the first bytes
        self._scan, self._unpack = _entry("scan"), _entry("unpack")
        self._fixed, self._max = int(pad_count or 0), int(max_pads)  # the scan's int64s
        self._pending = b""
        self._frames = 0
        self._bytes_in = 0
        self._counts = new_scan_counters()  # kept by the scan kernel

    @property
    def stats(self) -> DecoderStats:
        """A snapshot of the counters."""
        c = self._counts
        return DecoderStats(
            frames=self._frames,
            bytes_in=self._bytes_in,
            bytes_skipped=int(c.skipped[0]),
            crc_errors=int(c.crc_errors[0]),
            bad_headers=int(c.bad_headers[0]),
            bad_values=int(c.bad_values[0]),
            gaps=int(c.gaps[0]),
            gap_events=int(c.gap_events[0]),
        )

    @property
    def buffered(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._pending)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Feed bytes; return the frames completed by them, in order."""
        return [frame for batch in self.feed_batch(data) for frame in batch.frames()]

    def feed_batch(self, data: bytes | bytearray | memoryview) -> list[FrameBatch]:
        """Like :meth:`feed` but return the frames stacked: one :class:`FrameBatch` per
        run of frames with the same pad count."""
        buf = self.take(data)
        if buf is None:
            return []
        raw, starts, m = self.scan(buf)
        return self.batches(raw, starts, m) if m else []

    def take(self, data: bytes | bytearray | memoryview) -> bytes | None:
        """The bytes to scan, the held-back ones followed by ``data`` (counted as fed),
        or None if there are none or ``data`` is not bytes (which :meth:`feed_batch`
        ignores): a feed is ``take``, :meth:`scan`, :meth:`batches`."""
        if not isinstance(data, bytes | bytearray | memoryview):
            return None  # not bytes at all: nothing to decode (and never an exception)
        try:
            chunk = bytes(data)
        except (TypeError, ValueError, BufferError):
            return None
        self._bytes_in += len(chunk)
        buf = self._pending + chunk if self._pending else chunk
        return buf or None

    def scan(
        self, buf: bytes, starts: npt.NDArray[np.int64] | None = None
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64], int]:
        """Find the valid frames in :meth:`take`'s ``buf`` (one compiled call,
        :func:`~safetouch.skin.protocol_kernels.scan`; the counters updated, the bytes
        after the last complete frame held back for the next feed).

        Args:
            buf: the bytes.
            starts: an int64 array for the frames' start offsets, used if it is long
                enough (:func:`scan_capacity`), else a new one.

        Returns:
            ``buf`` as a read-only uint8 array, the starts array used and the number m
            of frames (their offsets in its first m entries).
        """
        raw = np.frombuffer(buf, dtype=np.uint8)
        need = scan_capacity(len(buf))
        if starts is None or len(starts) < need:
            starts = np.empty(need, dtype=np.int64)
        m, pos = self._scan(raw, self._fixed, self._max, starts, *self._counts)
        self._pending = buf[pos:]
        self._frames += m
        return raw, starts, m

    def batches(
        self, raw: npt.NDArray[np.uint8], starts: npt.NDArray[np.int64], m: int
    ) -> list[FrameBatch]:
        """The ``m`` frames a scan of ``raw`` found at ``starts``, unpacked: one
        :class:`FrameBatch` per run of frames with the same pad count, in stream order."""
        if self.pad_count:
            runs = [(0, m, self.pad_count)]
        else:  # consecutive runs of one pad count, in stream order
            sizes = [int(raw[i + 3]) for i in starts[:m].tolist()]
            runs = []
            first = 0
            for j in range(1, m + 1):
                if j == m or sizes[j] != sizes[first]:
                    runs.append((first, j, sizes[first]))
                    first = j
        out = []
        for first, stop, n in runs:
            k = stop - first
            batch = FrameBatch(
                seq=np.empty(k, dtype=np.uint16),
                stamp_us=np.empty(k, dtype=np.uint32),
                status=np.empty(k, dtype=np.uint16),
                channels=np.empty((k, n, N_CHANNELS), dtype=np.uint16),
                pad_status=np.empty((k, n), dtype=np.uint8),
            )
            self._unpack(raw, starts, first, stop, batch.channels, batch.pad_status,
                         batch.seq, batch.stamp_us, batch.status)  # fmt: skip
            out.append(batch)
        return out
