"""The host side of one board: the bytes it sent → its newest contacts and pad faults.

:class:`BoardHost` runs the chain a host runs against a real board — the frame decoder
(:meth:`~safetouch.skin.protocol.FrameDecoder.feed_batch`: sync, CRC, malformed frames
counted and skipped), the touch decoder (:class:`~safetouch.skin.touch.TouchDecoder`) and
the cuffs (:meth:`~safetouch.skin.cuff.SkinLayout.contacts`) — as two compiled calls: the
frame decoder's, and :func:`~safetouch.skin.host_kernels.decode_contacts` (the touch
decoder and the contact points of the newest frame, into buffers kept from call to
call). Between them only the touch decoder's bookkeeping runs (the time step from the
frames' stamps, the start baseline's count), and
:class:`~safetouch.skin.cuff.SkinContact` values are built for the touched pads only.
The readings, the decoders' state and statistics and the contacts are those of
``FrameDecoder.feed_batch`` → ``TouchDecoder.update_frame_batch`` →
``SkinLayout.contacts`` of the newest frame, which it runs for more than
:data:`HOST_FRAMES` frames at once (the touch decoder takes at most that many per batch).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.cuff import SkinContact, SkinLayout
from safetouch.skin.protocol import FrameDecoder
from safetouch.skin.readings import fault_texts
from safetouch.skin.touch import _MAX_BATCH, TouchDecoder

HOST_FRAMES = _MAX_BATCH
"""Frames one :meth:`BoardHost.read` decodes in one compiled call (the touch decoder's
batch limit); more arrive only when the host fell behind, and take the general path."""

_KERNELS = "safetouch.skin.host_kernels"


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
        geometry = layout.kernels().geometry
        ids = (
            np.array(layout.cuff_of_pad, dtype=np.int64),
            np.array(layout.local_pad, dtype=np.int64),
        )
        example = k.decode_contacts_example(
            HOST_FRAMES, touch._packed, tuple(touch._state), ids, geometry
        )
        self._decode = jit.entry_point(k.decode_contacts, *example)
        # the scratch the calls reuse: the example's own arrays
        _, _, _, ch_f, ch_i, _, *outs, _, _, cuff_of, local, order, points, normals, _ = example
        self._ch = (ch_f, ch_i)
        self._out: tuple[Any, ...] = tuple(outs)  # touched, u, v, force, fault, ready
        self._layout_args = (cuff_of, local, order, points, normals, geometry)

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
        frame."""
        frames = self.decoder.feed_batch(data)  # one batch: the pad count is fixed
        if not frames:
            return None
        batch = frames[0]
        m = len(batch)
        touch = self.touch
        if m > HOST_FRAMES:  # the touch decoder splits them into batches
            row = touch.update_frame_batch(batch).row(-1)
            stamp = int(batch.stamp_us[-1]) * 1e-6
            contacts = self.layout.contacts(row, stamp) if row.ready else []
            return stamp, contacts, row.fault, int(np.count_nonzero(row.fault))
        stamps = batch.stamp_us.tolist()
        head, state = touch._begin(m, touch._frame_step(stamps))
        n, faulty = self._decode(
            batch.channels, batch.pad_status, m, *self._ch, head, *self._out, touch._packed,
            tuple(state), *self._layout_args,
        )  # fmt: skip
        force, fault, ready = self._out[3:]
        last = m - 1
        stamp = stamps[-1] * 1e-6
        if n == 0 or not ready[last]:
            return stamp, [], fault[last], faulty
        _, _, order, points, normals, _ = self._layout_args
        contacts = self.layout.contacts_at(
            n, order, points[:n].copy(), normals[:n].copy(), force[last], stamp
        )
        return stamp, contacts, fault[last], faulty
