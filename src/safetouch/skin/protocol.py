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
import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safetouch.errors import SkinError
from safetouch.skin.pad_model import ADC_MAX, N_CHANNELS

SYNC = b"\xa5\x5a"
VERSION = 1
HEADER_SIZE = 12
CRC_SIZE = 2
MAX_PADS = 64
PAD_BYTES = 2 * N_CHANNELS + 1
_RANGE_MESSAGE = f"channels: values must be 12-bit counts in [0, {ADC_MAX}]"
_U8 = np.dtype(np.uint8)
_U16 = np.dtype(np.uint16)
_NO_PAD_STATUS = np.zeros(MAX_PADS, dtype=np.uint8)
_MIN_FRAME = HEADER_SIZE + PAD_BYTES + CRC_SIZE  # one pad
_KERNELS = None


def _kernels():  # type: ignore[no-untyped-def]
    """The compiled encoder and scanner (:mod:`safetouch.skin.protocol_kernels`)."""
    global _KERNELS
    if _KERNELS is None:
        from safetouch.skin import protocol_kernels

        _KERNELS = protocol_kernels
    return _KERNELS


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

_HEADER_DTYPE = np.dtype(
    [
        ("sync", "<u2"),
        ("version", "u1"),
        ("pads", "u1"),
        ("seq", "<u2"),
        ("stamp", "<u4"),
        ("status", "<u2"),
    ]
)


@functools.cache
def _frame_dtype(pad_count: int) -> np.dtype[np.void]:
    """Structured dtype of a whole frame with ``pad_count`` pads (packed, little-endian)."""
    return np.dtype(
        [
            *((name, _HEADER_DTYPE[name]) for name in _HEADER_DTYPE.names or ()),
            ("channels", "<u2", (pad_count, N_CHANNELS)),
            ("pad_status", "u1", (pad_count,)),
            ("crc", "<u2"),
        ]
    )


def frame_size(pad_count: int) -> int:
    """Length in bytes of a frame with ``pad_count`` pads."""
    return HEADER_SIZE + PAD_BYTES * pad_count + CRC_SIZE


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).

    ``crc16_ccitt(b"123456789") == 0x29B1``. Runs in C (:func:`binascii.crc_hqx`).
    """
    return binascii.crc_hqx(data, crc)


def crc16_ccitt_py(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """The same CRC as a bitwise pure-Python loop: the reference and the naive baseline."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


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
    ok = _kernels().encode(
        int(seq & 0xFFFF), int(stamp_us & 0xFFFFFFFF), int(status & 0xFFFF), ch, ps, out
    )
    if not ok:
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
        _kernels()  # compile or load the scanner now, not at the first bytes
        self._pending = b""
        self._last_seq: int | None = None
        self._frames = 0
        self._bytes_in = 0
        # bytes skipped, CRC errors, bad headers, bad values (the scan kernel adds to them)
        self._counts = np.zeros(4, dtype=np.int64)
        self._gaps = 0
        self._gap_events = 0

    @property
    def stats(self) -> DecoderStats:
        """A snapshot of the counters."""
        skipped, crc, bad_headers, bad_values = self._counts.tolist()
        return DecoderStats(
            frames=self._frames,
            bytes_in=self._bytes_in,
            bytes_skipped=skipped,
            crc_errors=crc,
            bad_headers=bad_headers,
            bad_values=bad_values,
            gaps=self._gaps,
            gap_events=self._gap_events,
        )

    @property
    def buffered(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._pending)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Feed bytes; return the frames completed by them, in order."""
        out: list[Frame] = []
        for rec in self._feed(data):
            seq = rec["seq"].tolist()
            stamp = rec["stamp"].tolist()
            status = rec["status"].tolist()
            channels = rec["channels"]
            pad_status = rec["pad_status"]
            for k in range(len(seq)):
                out.append(Frame(seq[k], stamp[k], status[k], channels[k], pad_status[k]))
        return out

    def feed_batch(self, data: bytes | bytearray | memoryview) -> list[FrameBatch]:
        """Like :meth:`feed` but return stacked :class:`FrameBatch` es (one per pad count)."""
        return [
            FrameBatch(
                seq=rec["seq"],
                stamp_us=rec["stamp"],
                status=rec["status"],
                channels=rec["channels"],
                pad_status=rec["pad_status"],
            )
            for rec in self._feed(data)
        ]

    def _feed(self, data: bytes | bytearray | memoryview) -> list[npt.NDArray[np.void]]:
        """Scan the bytes; the valid frames as record arrays, one per run of a pad count."""
        if not isinstance(data, bytes | bytearray | memoryview):
            return []  # not bytes at all: nothing to decode (and never an exception)
        try:
            chunk = bytes(data)
        except (TypeError, ValueError, BufferError):
            return []
        self._bytes_in += len(chunk)
        buf = self._pending + chunk if self._pending else chunk
        if not buf:
            return []
        raw = np.frombuffer(buf, dtype=np.uint8)
        starts = np.empty(len(buf) // _MIN_FRAME + 1, dtype=np.int64)
        m, pos = _kernels().scan(raw, self.pad_count or 0, self.max_pads, starts, self._counts)
        self._pending = buf[pos:]
        if not m:
            return []
        return self._records(buf, raw, starts[:m].tolist())

    def _records(
        self, buf: bytes, raw: npt.NDArray[np.uint8], starts: list[int]
    ) -> list[npt.NDArray[np.void]]:
        """Record arrays of the frames at ``starts`` (views when back to back)."""
        sizes = [buf[i + 3] for i in starts]
        if min(sizes) == max(sizes):
            groups = [(starts, sizes[0])]
        else:  # consecutive runs of one pad count, in stream order
            groups = []
            first = 0
            for k in range(1, len(sizes) + 1):
                if k == len(sizes) or sizes[k] != sizes[first]:
                    groups.append((starts[first:k], sizes[first]))
                    first = k
        out = []
        for group, n in groups:
            dtype = _frame_dtype(n)
            size = dtype.itemsize
            k = len(group)
            if group[-1] - group[0] == (k - 1) * size:  # back-to-back frames: zero copy
                rec = np.frombuffer(buf, dtype=dtype, count=k, offset=group[0])
            else:
                idx = np.asarray(group, dtype=np.int64)[:, None] + np.arange(size)
                rec = raw[idx].reshape(-1).view(dtype)
            self._count_gaps(rec["seq"])
            self._frames += k
            out.append(rec)
        return out

    def _count_gaps(self, seq: npt.NDArray[np.uint16]) -> None:
        last = self._last_seq
        if seq.shape[0] <= 32:  # small batches: plain Python is cheaper
            for s in seq.tolist():
                if last is not None:
                    missing = (s - last - 1) % 65536
                    if missing:
                        self._gap_events += 1
                        # a step backwards (a repeated frame, a board restart) is a
                        # discontinuity without a count of lost frames
                        if missing < 32768:
                            self._gaps += missing
                last = s
            self._last_seq = last
            return
        s_all = seq.astype(np.int64)
        if last is not None:
            s_all = np.concatenate([[last], s_all])
        missing = (np.diff(s_all) - 1) % 65536
        self._gap_events += int(np.count_nonzero(missing))
        self._gaps += int(np.where(missing >= 32768, 0, missing).sum())
        self._last_seq = int(s_all[-1])
