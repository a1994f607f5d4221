"""Compiled (numba): the scanned frames of one board to its newest contacts, in one call
(:class:`~safetouch.skin.host.BoardHost`).

:func:`read_newest` takes the frames the frame decoder's scan found
(:meth:`~safetouch.skin.protocol.FrameDecoder.scan`), unpacks them
(:func:`~safetouch.skin.protocol_kernels.unpack`) into buffers kept from call to call,
takes their time step from the stamps, converts the counts as
:meth:`~safetouch.skin.touch.TouchDecoder.update_batch` does (float64 for the features,
int64 for the fault checks), decodes them (:func:`~safetouch.skin.touch_kernels.decode_frames`,
the decoder's state updated in place) and finds the contact points of the newest
frame's touched, fault-free pads (:func:`~safetouch.skin.cuff_kernels.hits`,
:func:`~safetouch.skin.cuff_kernels.contact_points`, as
:meth:`~safetouch.skin.cuff.SkinLayout.contacts` calls them) — the same readings, state
and contacts as ``FrameDecoder.feed_batch`` → ``TouchDecoder.update_frame_batch`` →
``SkinLayout.contacts``, without the Python and the arrays between the kernels. The scan
stays the decoder's own compiled call: each kernel compiled into another one is compiled
again with it (~1 s of cold compile for the scan). Loaded through
:func:`safetouch.jit.kernels`; ``BoardHost`` runs the warm-up.

Not tracked by numba's cache: ``unpack``, ``decode_frames``, ``hits`` and
``contact_points`` are compiled into this kernel; touch this file after changing them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.cuff_kernels import contact_points, hits, warm_up_geometry
from safetouch.skin.pad_model import N_CHANNELS
from safetouch.skin.protocol import _MIN_FRAME
from safetouch.skin.protocol_kernels import unpack
from safetouch.skin.touch_kernels import decode_frames

_FIRST = np.int64(0)
"""``unpack``'s first frame, typed (a literal 0 would compile it once more)."""


@kernel
def read_newest(
    raw: np.ndarray,
    starts: np.ndarray,
    m: int,
    frames: Any,
    unpacked: bool,
    steady: Any,
    head: Any,
    scratch: Any,
    outs: Any,
    packed: Any,
    state: Any,
    layout: Any,
) -> tuple[int, int, bool]:
    """The m frames a scan found in ``raw`` unpacked and decoded, and the contacts of the
    newest one, in one call.

    Args:
        raw: the scanned bytes (uint8), with the m ≥ 1 frames at ``starts[:m]``
            (:meth:`~safetouch.skin.protocol.FrameDecoder.scan`).
        frames: ``(channels, pad_status, seq, stamp, status)``: (K, P, 6) uint16, (K, P)
            uint8, (K,) uint16, uint32, uint16, the unpacked frames (rows 0 … m − 1;
            m ≤ K).
        unpacked: the frames are in ``frames`` already (an earlier call returned
            without decoding them).
        steady: ``(last_stamp, rate_step, alpha_step)``: the touch decoder's last frame
            stamp (µs, −1: none), 1/rate_hz (s) and the time step its filter constants
            in ``head`` were computed for (s; NaN: recompute them first).
        head: :func:`~safetouch.skin.touch_kernels.decode_frames`' ``(j0, n_start,
            finish_start, first_frame, alpha, alpha_b)``.
        scratch: ``(ch_f, ch_i)`` (K, P, 6) float64 / int64 for the counts.
        outs: ``(touched, u, v, force, fault, ready)``, its (K, P) and (K,) outputs.
        packed: the touch decoder's calibration and parameters (``*cal, *params``).
        state: its :class:`~safetouch.skin.touch.TouchState` fields (updated).
        layout: ``(cuff_of_pad, local_pad, order, points, normals, geometry)`` for
            :func:`~safetouch.skin.cuff_kernels.contact_points` of the newest frame.

    Unless ``unpacked``, it unpacks the frames
    (:func:`~safetouch.skin.protocol_kernels.unpack`) and takes their time step as
    :meth:`~safetouch.skin.touch.TouchDecoder._frame_step` does, Δt = (Σⱼ (sⱼ − sⱼ₋₁)
    mod 2³²)/m · 10⁻⁶ s from the last stamp s₋₁ (1/rate_hz where that mean is not in
    (0, 1 s)), and decodes them only where ``head`` holds for that step (a last stamp,
    Δt = ``alpha_step``: the caller's steady state, the start baseline measured); else
    it returns undecoded, and the caller does the touch decoder's bookkeeping and calls
    again with ``unpacked``. Decoding converts the counts as
    :meth:`~safetouch.skin.touch.TouchDecoder.update_batch` does (float64 for the
    features, int64 for the fault checks), runs
    :func:`~safetouch.skin.touch_kernels.decode_frames` and, for the newest frame,
    :func:`~safetouch.skin.cuff_kernels.hits` and
    :func:`~safetouch.skin.cuff_kernels.contact_points`.

    Returns:
        ``(n, faults, decoded)``: ``contact_points``' count n (0 when no pad is touched
        and fault free; negative: its error codes), the faulty pads of the newest frame
        and whether the frames were decoded.
    """
    channels, pad_status, seq, stamp, status = frames
    if not unpacked:
        unpack(raw, starts, _FIRST, m, channels, pad_status, seq, stamp, status)
        last_stamp, rate_step, alpha_step = steady
        if last_stamp < 0:
            return 0, 0, False
        total = 0
        prev = last_stamp
        for j in range(m):
            s = np.int64(stamp[j])
            total += (s - prev) % 4294967296
            prev = s
        mean = total / m
        dt = rate_step
        if 0 < mean < 1_000_000:
            dt = mean * 1e-6
        if dt != alpha_step:
            return 0, 0, False
    ch_f, ch_i = scratch
    touched, u, v, force, fault, ready = outs
    for j in range(m):
        for p in range(channels.shape[1]):
            for c in range(N_CHANNELS):
                x = channels[j, p, c]
                ch_f[j, p, c] = np.float64(x)
                ch_i[j, p, c] = np.int64(x)
    decode_frames(
        ch_f[:m],
        ch_i[:m],
        pad_status[:m],
        True,
        *head,
        touched[:m],
        u[:m],
        v[:m],
        force[:m],
        fault[:m],
        ready[:m],
        *packed,
        *state,
    )
    last = m - 1
    faults = 0
    for p in range(fault.shape[1]):
        if fault[last, p] != 0:
            faults += 1
    if not hits(touched[last], fault[last]):
        return 0, faults, True
    cuff_of_pad, local_pad, order, points, normals, geometry = layout
    n = contact_points(
        touched[last],
        fault[last],
        u[last],
        v[last],
        cuff_of_pad,
        local_pad,
        order,
        points,
        normals,
        geometry,
    )
    return n, faults, True


class HostBuffers(NamedTuple):
    """The arrays one :class:`~safetouch.skin.host.BoardHost` passes to
    :func:`read_newest` every call (allocated once; the kernel writes them)."""

    frames: tuple[np.ndarray, ...]
    """(channels, pad_status, seq, stamp, status) of ``rows`` frames."""
    scratch: tuple[np.ndarray, np.ndarray]
    """(ch_f, ch_i) (rows, P, 6) float64 / int64."""
    outs: tuple[np.ndarray, ...]
    """(touched, u, v, force, fault, ready): (rows, P) and (rows,)."""
    layout: tuple[Any, ...]
    """(cuff_of_pad, local_pad, order, points, normals, geometry)."""


def host_buffers(
    rows: int, p: int, ids: tuple[np.ndarray, np.ndarray], geometry: tuple[object, ...]
) -> HostBuffers:
    """Fresh :class:`HostBuffers` for ``rows`` frames of ``p`` pads, the layout's ``ids``
    (cuff of each pad, pad on its cuff, (P,) int64) and cuff ``geometry``."""
    kp = (rows, p)
    return HostBuffers(
        (
            np.zeros((rows, p, N_CHANNELS), dtype=np.uint16),
            np.zeros(kp, dtype=np.uint8),
            np.zeros(rows, dtype=np.uint16),
            np.zeros(rows, dtype=np.uint32),
            np.zeros(rows, dtype=np.uint16),
        ),
        (np.zeros((rows, p, N_CHANNELS)), np.zeros((rows, p, N_CHANNELS), dtype=np.int64)),
        (
            np.zeros(kp, dtype=np.bool_),
            np.zeros(kp),
            np.zeros(kp),
            np.zeros(kp),
            np.zeros(kp, dtype=np.int64),
            np.zeros(rows, dtype=np.bool_),
        ),
        (*ids, np.zeros(p, dtype=np.int64), np.zeros((p, 3)), np.zeros((p, 3)), geometry),
    )


def read_newest_example(
    bufs: HostBuffers, packed: tuple[object, ...], state: tuple[np.ndarray, ...]
) -> tuple[object, ...]:
    """Arguments of :func:`read_newest` of the types :class:`~safetouch.skin.host.BoardHost`
    passes — the read-only bytes of a frame decoder's scan, ``bufs``, a touch decoder's
    ``packed`` calibration and parameters and its ``state`` — on scratch copies: calling
    it changes nothing of theirs."""

    def copy(a: Any) -> Any:
        return a.copy() if isinstance(a, np.ndarray) else a

    raw = np.frombuffer(bytes(_MIN_FRAME), dtype=np.uint8)
    starts = np.zeros(2, dtype=np.int64)
    return (
        raw, starts, 1, tuple(map(copy, bufs.frames)), False, (-1, 1e-3, np.nan),
        (0, 0, False, True, 0.5, 0.5), tuple(map(copy, bufs.scratch)),
        tuple(map(copy, bufs.outs)), packed, tuple(np.array(a) for a in state),
        tuple(map(copy, bufs.layout)),
    )  # fmt: skip


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) :func:`read_newest` for the argument types
    :class:`~safetouch.skin.host.BoardHost` passes (one pad on one cuff)."""
    from safetouch.skin.calibration import StackedCalibration
    from safetouch.skin.pad_model import ElectricalParameters
    from safetouch.skin.touch import TouchConfig, new_touch_state, touch_params

    m = np.array([[0.0, 1.0]])
    cal = StackedCalibration(m, m, m, m, m, m, np.ones(1), np.ones(1))
    params = touch_params(TouchConfig(), ElectricalParameters(), 0.1, 0.5)
    ids = (np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64))
    state = tuple(new_touch_state(np.zeros(1)))
    bufs = host_buffers(1, 1, ids, warm_up_geometry())
    read_newest(*read_newest_example(bufs, (*cal, *params), state))
