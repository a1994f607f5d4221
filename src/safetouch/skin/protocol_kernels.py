"""Compiled (numba) frame encoding and stream scanning for :mod:`safetouch.skin.protocol`.

* :func:`crc16` — CRC-16/CCITT-FALSE, table-driven (the same values as
  :func:`binascii.crc_hqx` with init ``0xFFFF``, which the tests check).
* :func:`encode` — one frame into a byte buffer: header, little-endian channels, pad
  status, CRC (:func:`~safetouch.skin.protocol.encode_frame`).
* :func:`scan` — the decoder's search loop (sync word, header check, CRC, over-range
  values, the recovery from corrupted lengths, sequence gaps) over one buffer; it returns
  where the valid frames start and updates the counters.
* :func:`unpack` — the header fields, channels and pad status of those frames, copied
  into arrays from which the Python side builds the frames.

The rules are those of ``docs/skin-protocol.md`` (§ Decoder behaviour), step by step as
the earlier pure-Python loop did them (kept as the test oracle in
``tests/skin/reference_protocol.py``). The frame constants are those of
:mod:`safetouch.skin.protocol`; the decoder's counters travel as its
:class:`~safetouch.skin.protocol.ScanCounters`. Loaded through :func:`safetouch.jit.kernels`;
:class:`~safetouch.skin.protocol.FrameDecoder` runs the warm-up.
"""

from __future__ import annotations

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.pad_model import ADC_MAX, N_CHANNELS
from safetouch.skin.protocol import (
    CRC_INIT,
    CRC_POLY,
    CRC_SIZE,
    HEADER_SIZE,
    MAX_PADS,
    PAD_BYTES,
    SYNC,
    VERSION,
    ScanCounters,
    new_scan_counters,
)

SYNC0 = SYNC[0]
SYNC1 = SYNC[1]
_CHANNEL_BYTES = 2 * N_CHANNELS  # per pad: six little-endian u16
_HIGH_BITS = 0xFF & ~(ADC_MAX >> 8)  # bits of a channel's high byte above 12 bits


def _crc_tables() -> np.ndarray:
    """(8, 256) tables: row 0 the classic byte table, row k the same byte followed by k
    zero bytes (slicing-by-8: eight independent look-ups per 8 bytes)."""
    tables = np.zeros((8, 256), dtype=np.int64)
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLY) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        tables[0, byte] = crc
    for k in range(1, 8):
        for byte in range(256):
            prev = int(tables[k - 1, byte])
            tables[k, byte] = ((prev << 8) & 0xFFFF) ^ int(tables[0, prev >> 8])
    return tables


_TABLES = _crc_tables()


# numpy ints for the kernels' own calls: a literal argument (2, the CRC_INIT constant, a
# counter starting at a constant) would compile one more crc16 or _find_sync for each
_TWO = np.int64(2)
_CRC_INIT = np.int64(CRC_INIT)


@kernel
def crc16(buf: np.ndarray, start: int, stop: int, crc: int) -> int:
    """CRC-16/CCITT-FALSE of ``buf[start:stop]`` (uint8), starting from ``crc``.

    Per byte ``crc = (crc << 8) ^ T[(crc >> 8) ^ b]``; eight bytes at a time by linearity:
    the register meets the first two bytes, the other six only pass through tables.
    """
    t = _TABLES
    c = crc & 0xFFFF
    i = start
    while i + 8 <= stop:
        c = (
            t[7, ((c >> 8) ^ buf[i]) & 0xFF]
            ^ t[6, (c ^ buf[i + 1]) & 0xFF]
            ^ t[5, buf[i + 2]]
            ^ t[4, buf[i + 3]]
            ^ t[3, buf[i + 4]]
            ^ t[2, buf[i + 5]]
            ^ t[1, buf[i + 6]]
            ^ t[0, buf[i + 7]]
        )
        i += 8
    while i < stop:
        c = ((c << 8) & 0xFFFF) ^ t[0, ((c >> 8) ^ buf[i]) & 0xFF]
        i += 1
    return c


@kernel
def encode(
    seq: int,
    stamp: int,
    status: int,
    channels: np.ndarray,
    pad_status: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Frame of ``channels`` (n, 6) uint16 into ``out`` (uint8, ``14 + 13·n``).

    ``seq``, ``stamp``, ``status`` are already reduced to their field widths;
    ``pad_status`` (≥ n,) uint8. Returns False (and leaves ``out`` incomplete) if a
    channel value exceeds 12 bits.
    """
    n = channels.shape[0]
    out[0] = SYNC0
    out[1] = SYNC1
    out[2] = VERSION
    out[3] = n
    out[4] = seq & 0xFF
    out[5] = (seq >> 8) & 0xFF
    out[6] = stamp & 0xFF
    out[7] = (stamp >> 8) & 0xFF
    out[8] = (stamp >> 16) & 0xFF
    out[9] = (stamp >> 24) & 0xFF
    out[10] = status & 0xFF
    out[11] = (status >> 8) & 0xFF
    o = np.int64(HEADER_SIZE)  # typed, not a literal (see _TWO)
    for p in range(n):
        for c in range(N_CHANNELS):
            value = channels[p, c]
            if value > ADC_MAX:
                return False
            out[o] = value & 0xFF
            out[o + 1] = value >> 8
            o += 2
    for p in range(n):
        out[o] = pad_status[p]
        o += 1
    crc = crc16(out, _TWO, o, _CRC_INIT)
    out[o] = crc & 0xFF
    out[o + 1] = crc >> 8
    return True


@kernel
def encode_many(
    seq: int,
    stamps: np.ndarray,
    status: int,
    channels: np.ndarray,
    pad_status: np.ndarray,
    out: np.ndarray,
) -> bool:
    """k frames into ``out`` (uint8, k·(14 + 13·n)), one after the other: frame j is
    :func:`encode` of ``channels[j]`` (k, n, 6) uint16 with sequence number ``seq + j``
    and board time ``stamps[j]`` (k,) int64 µs, both reduced to their field widths here.
    Returns False if a channel value exceeds 12 bits."""
    size = out.shape[0] // channels.shape[0]
    for j in range(channels.shape[0]):
        ok = encode(
            (seq + j) & 0xFFFF,
            stamps[j] & 0xFFFFFFFF,
            status,
            channels[j],
            pad_status,
            out[j * size : (j + 1) * size],
        )
        if not ok:
            return False
    return True


@kernel
def _header_ok(buf: np.ndarray, i: int, fixed: int, max_pads: int) -> bool:
    n = buf[i + 3]
    return buf[i + 2] == VERSION and 0 < n <= max_pads and (fixed == 0 or n == fixed)


@kernel
def _find_sync(buf: np.ndarray, start: int) -> int:
    """Offset of the next ``A5 5A`` at or after ``start``, or −1."""
    for i in range(start, buf.shape[0] - 1):
        if buf[i] == SYNC0 and buf[i + 1] == SYNC1:
            return i
    return -1


@kernel
def _crc_ok(buf: np.ndarray, i: int, end: int) -> bool:
    return crc16(buf, i + 2, end - 2, _CRC_INIT) == (buf[end - 2] | (int(buf[end - 1]) << 8))


@kernel
def _valid_frame_after(buf: np.ndarray, i: int, fixed: int, max_pads: int) -> int:
    """Start of the first complete, CRC-valid frame after offset i, or −1."""
    n_buf = buf.shape[0]
    j = _find_sync(buf, i + 1)
    while 0 <= j <= n_buf - 4:
        if _header_ok(buf, j, fixed, max_pads):
            end = j + HEADER_SIZE + PAD_BYTES * int(buf[j + 3]) + CRC_SIZE
            if end <= n_buf and _crc_ok(buf, j, end):
                return j
        j = _find_sync(buf, j + 1)
    return -1


@kernel
def scan(
    buf: np.ndarray,
    fixed: int,
    max_pads: int,
    starts: np.ndarray,
    skipped: np.ndarray,
    crc_errors: np.ndarray,
    bad_headers: np.ndarray,
    bad_values: np.ndarray,
    gaps: np.ndarray,
    gap_events: np.ndarray,
    last_seq: np.ndarray,
) -> tuple[int, int]:
    """Find the valid frames in ``buf`` (uint8).

    Args:
        buf: the pending bytes followed by the new chunk.
        fixed: the decoder's fixed pad count, 0 if none.
        max_pads: the largest pad count accepted.
        starts: (≥ len(buf) // 27 + 1,) int64, filled with the start offsets of the
            CRC-valid, in-range frames, in stream order.
        skipped … last_seq: the decoder's :class:`~safetouch.skin.protocol.ScanCounters`,
            field by field (plain parameters are faster to pass than a NamedTuple;
            each a (1,) int64 array), updated: bytes skipped,
            CRC errors, bad headers, bad values, and the sequence gaps of the accepted
            frames (``gaps`` missing frames in ``gap_events`` discontinuities; a step
            backwards — a repeated frame, a board restart — is a discontinuity without a
            count) after ``last_seq``.

    Returns:
        ``(m, pos)``: the number of frames in ``starts`` and the offset of the first byte
        to keep for the next call.
    """
    counts = ScanCounters(skipped, crc_errors, bad_headers, bad_values, gaps, gap_events, last_seq)
    n_buf = buf.shape[0]
    pos = np.int64(0)  # typed, not a literal: one _find_sync (see _TWO)
    m = 0
    while True:
        i = _find_sync(buf, pos)
        if i < 0:
            # keep a trailing first sync byte: the word may straddle two chunks
            keep = 1 if n_buf > pos and buf[n_buf - 1] == SYNC0 else 0
            counts.skipped[0] += n_buf - pos - keep
            pos = n_buf - keep
            break
        counts.skipped[0] += i - pos
        if n_buf - i < 4:
            pos = i
            break
        if not _header_ok(buf, i, fixed, max_pads):
            counts.bad_headers[0] += 1
            counts.skipped[0] += 1
            pos = i + 1
            continue
        n = int(buf[i + 3])
        size = HEADER_SIZE + PAD_BYTES * n + CRC_SIZE
        if n_buf - i < size:
            # a corrupted pad count can claim more bytes than the real frame has: if a
            # complete valid frame starts inside the claimed span, the candidate is bogus
            # and the decoder moves on without waiting for it
            j = _valid_frame_after(buf, i, fixed, max_pads)
            if j < 0:
                pos = i
                break
            counts.crc_errors[0] += 1
            counts.skipped[0] += j - i
            pos = j
            continue
        end = i + size
        if not _crc_ok(buf, i, end):
            counts.crc_errors[0] += 1
            counts.skipped[0] += 1
            pos = i + 1
            continue
        # a CRC-valid frame with a channel above 12 bits is rejected (bad_values)
        over = False
        for o in range(i + HEADER_SIZE + 1, i + HEADER_SIZE + _CHANNEL_BYTES * n, 2):
            if buf[o] & _HIGH_BITS:
                over = True
                break
        if over:
            counts.bad_values[0] += 1
        else:
            starts[m] = i
            m += 1
            seq = int(buf[i + 4]) | (int(buf[i + 5]) << 8)
            last = counts.last_seq[0]
            if last >= 0:
                missing = (seq - last - 1) % 65536
                if missing:
                    counts.gap_events[0] += 1
                    if missing < 32768:
                        counts.gaps[0] += missing
            counts.last_seq[0] = seq
        pos = end
    return m, pos


@kernel
def unpack(
    buf: np.ndarray,
    starts: np.ndarray,
    first: int,
    stop: int,
    channels: np.ndarray,
    pad_status: np.ndarray,
    seq: np.ndarray,
    stamp: np.ndarray,
    status: np.ndarray,
) -> None:
    """Copy the frames at ``starts[first:stop]`` (all with ``channels.shape[1]`` pads) out
    of ``buf``: channels (k, n, 6) uint16, pad status (k, n) uint8 and the header fields
    (k,) sequence number (uint16), board time (uint32) and frame status (uint16)."""
    n = channels.shape[1]
    for j in range(first, stop):
        i = starts[j]
        r = j - first
        seq[r] = int(buf[i + 4]) | (int(buf[i + 5]) << 8)
        stamp[r] = (
            int(buf[i + 6])
            | (int(buf[i + 7]) << 8)
            | (int(buf[i + 8]) << 16)
            | (int(buf[i + 9]) << 24)
        )
        status[r] = int(buf[i + 10]) | (int(buf[i + 11]) << 8)
        o = i + HEADER_SIZE
        for p in range(n):
            for c in range(N_CHANNELS):
                channels[r, p, c] = buf[o] | (np.uint16(buf[o + 1]) << 8)
                o += 2
        for p in range(n):
            pad_status[r, p] = buf[o]
            o += 1


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types the protocol
    module passes (read-only buffers in the decoder)."""
    out = np.empty(HEADER_SIZE + PAD_BYTES + CRC_SIZE, dtype=np.uint8)
    encode(0, 0, 0, np.zeros((1, 6), dtype=np.uint16), np.zeros(MAX_PADS, dtype=np.uint8), out)
    stamps = np.zeros(1, dtype=np.int64)
    channels = np.zeros((1, 1, 6), dtype=np.uint16)
    encode_many(0, stamps, 0, channels, np.zeros(MAX_PADS, dtype=np.uint8), out)
    frame = np.frombuffer(out.tobytes(), dtype=np.uint8)  # read-only, as in the decoder
    crc16(frame, 0, frame.shape[0], CRC_INIT)
    starts = np.zeros(2, dtype=np.int64)
    scan(frame, 0, MAX_PADS, starts, *new_scan_counters())
    unpack(
        frame,
        starts,
        0,
        1,
        np.empty((1, 1, N_CHANNELS), dtype=np.uint16),
        np.empty((1, 1), dtype=np.uint8),
        np.empty(1, dtype=np.uint16),
        np.empty(1, dtype=np.uint32),
        np.empty(1, dtype=np.uint16),
    )
