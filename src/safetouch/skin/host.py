"""The host side of one board: the bytes it sent → its newest contacts and pad faults.

:class:`BoardHost` runs the chain a host runs against a real board — the frame decoder
(:class:`~safetouch.skin.protocol.FrameDecoder`: sync, CRC, malformed frames counted and
skipped), the touch decoder (:class:`~safetouch.skin.touch.TouchDecoder`) and the cuffs
(:meth:`~safetouch.skin.cuff.SkinLayout.contacts`) — as two compiled calls: the frame
decoder's scan (:meth:`~safetouch.skin.protocol.FrameDecoder.scan`) and
:func:`~safetouch.skin.host_kernels.read_newest` (the unpacking, the touch decoder and
the contact points of the newest frame, into buffers kept from call to call). Around
them only the decoders' bookkeeping runs (the bytes held back, the frame count, the
touch decoder's fresh state arrays), and :class:`~safetouch.skin.cuff.SkinContact`
values are built for the touched pads only.
The readings, the decoders' state and statistics and the contacts are those of
``FrameDecoder.feed_batch`` → ``TouchDecoder.update_frame_batch`` →
``SkinLayout.contacts`` of the newest frame, which it runs for more than
:data:`HOST_FRAMES` frames at once (the touch decoder takes at most that many per batch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.cuff import SkinContact, SkinLayout
from safetouch.skin.protocol import FrameDecoder, frame_size, scan_capacity
from safetouch.skin.readings import fault_texts
from safetouch.skin.touch import _MAX_BATCH, TouchDecoder

HOST_FRAMES = _MAX_BATCH
"""Frames one :meth:`BoardHost.read` decodes in one compiled call (the touch decoder's
batch limit); more arrive only when the host fell behind, and take the general path."""

_KERNELS = "safetouch.skin.host_kernels"
#: ``read_newest``'s ``steady`` without a steady state (no last stamp: a call that
#: unpacks returns before decoding), and a head of the decode kernel's types for that
#: call, never used.
_NO_STEADY = (-1, 0.0, np.nan)
_UNPACK_HEAD = (0, 0, False, False, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class HostFrame:
    """The newest frame of one :meth:`BoardHost.read_frame`.

    Attributes:
        stamp: its board time (s).
        contacts: its contacts (link frames; none while the touch decoder measures its
            start baseline).
        fault: (P,) its pads' fault codes (indices into ``FAULT_REASONS``, 0 = none).
    """

    stamp: float
    contacts: list[SkinContact]
    fault: npt.NDArray[np.int64]

    def fault_texts(self) -> tuple[str, ...]:
        """The faulty pads as ``"pad K: reason"`` texts, in pad order (``()`` if none)."""
        return fault_texts(self.fault) if self.fault.any() else ()


class BoardHost:
    """The frame decoder, touch decoder and cuff layout of one board, read as one chain.

    Args:
        layout: the board's pads on the cuffs.
        decoder: its frame decoder (a fixed pad count, the layout's).
        touch: its touch decoder (calibrated on the board, the layout's pad count).
    """

    def __init__(self, layout: SkinLayout, decoder: FrameDecoder, touch: TouchDecoder) -> None:
        p = layout.pad_count
        if decoder.pad_count != p or touch.pad_count != p:
            raise SkinError(
                f"BoardHost: the layout has {p} pads, the frame decoder expects "
                f"{decoder.pad_count} and the touch decoder {touch.pad_count}"
            )
        self.layout, self.decoder, self.touch = layout, decoder, touch
        jit.warm_up(_KERNELS)
        k = jit.kernels(_KERNELS)
        ids = (
            np.array(layout.cuff_of_pad, dtype=np.int64),
            np.array(layout.local_pad, dtype=np.int64),
        )
        self._bufs = bufs = k.host_buffers(HOST_FRAMES, p, ids, layout.kernels().geometry)
        self._read = jit.entry_point(
            k.read_newest, *k.read_newest_example(bufs, touch._packed, tuple(touch._state))
        )
        self._starts = np.empty(2 * scan_capacity(HOST_FRAMES * frame_size(p)), dtype=np.int64)

    def read(
        self, data: bytes | bytearray | memoryview
    ) -> tuple[list[SkinContact], tuple[str, ...]]:
        """Decode ``data``, the board's bytes since the last call.

        Returns:
            The contacts of the newest frame (none while the touch decoder measures its
            start baseline, or without a frame) and its pads' faults (texts).
        """
        newest = self._newest(data)
        if newest is None:
            return [], ()
        _, contacts, fault, faulty = newest
        return contacts, (fault_texts(fault) if faulty else ())

    def read_frame(self, data: bytes | bytearray | memoryview) -> HostFrame | None:
        """Decode ``data``, the board's bytes since the last call: the newest frame's
        stamp, contacts and fault codes, or None if ``data`` completed no frame."""
        newest = self._newest(data)
        if newest is None:
            return None
        stamp, contacts, fault, _ = newest
        return HostFrame(stamp, contacts, fault.copy())

    def _newest(
        self, data: bytes | bytearray | memoryview
    ) -> tuple[float, list[SkinContact], npt.NDArray[np.int64], int] | None:
        """The newest frame's stamp (s), contacts, (P,) fault codes (a view of the host's
        buffer, valid until the next call) and how many pads are faulty; None without a
        frame.

        Two compiled calls: the frame decoder's scan, then
        :func:`~safetouch.skin.host_kernels.read_newest`, which unpacks and decodes the
        frames in the steady state (the touch decoder's start baseline measured, the
        frames' time step that of its filter constants); where not, a second one
        decodes them after the touch decoder's own bookkeeping. More than
        :data:`HOST_FRAMES` frames take ``TouchDecoder.update_frame_batch``."""
        decoder, touch = self.decoder, self.touch
        buf = decoder.take(data)
        if buf is None:
            return None
        raw, self._starts, m = decoder.scan(buf, self._starts)
        if not m:
            return None
        if m > HOST_FRAMES:  # the touch decoder splits them into batches
            batch = decoder.batches(raw, self._starts, m)[0]
            row = touch.update_frame_batch(batch).row(-1)
            stamp = int(batch.stamp_us[-1]) * 1e-6
            contacts = self.layout.contacts(row, stamp) if row.ready else []
            return stamp, contacts, row.fault, int(np.count_nonzero(row.fault))
        steady = touch._steady()
        if steady is None:  # the first call only unpacks: _begin below needs the stamps
            head, check, state = _UNPACK_HEAD, _NO_STEADY, tuple(touch._state)
        else:
            (head, check), state = steady, tuple(touch._fresh_state())
        bufs = self._bufs
        n, faults, decoded = self._read(
            raw, self._starts, m, bufs.frames, False, check, head,
            bufs.scratch, bufs.outs, touch._packed, state, bufs.layout,
        )  # fmt: skip
        stamps = bufs.frames[3]
        if decoded:
            last_stamp = int(stamps[m - 1])
            touch._steady_decoded(m, last_stamp)
        else:
            stamp_list = stamps[:m].tolist()
            last_stamp = stamp_list[-1]
            head, touch_state = touch._begin(m, touch._frame_step(stamp_list))
            n, faults, _ = self._read(
                raw, self._starts, m, bufs.frames, True, _NO_STEADY, head,
                bufs.scratch, bufs.outs, touch._packed, tuple(touch_state), bufs.layout,
            )  # fmt: skip
        _, _, _, force, fault, ready = bufs.outs
        last_row = m - 1
        stamp = last_stamp * 1e-6
        if n == 0 or not ready[last_row]:
            return stamp, [], fault[last_row], faults
        _, _, order, points, normals, _ = bufs.layout
        contacts = self.layout.contacts_at(
            n, order, points[:n].copy(), normals[:n].copy(), force[last_row], stamp
        )
        return stamp, contacts, fault[last_row], faults
