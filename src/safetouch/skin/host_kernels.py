"""Compiled (numba): the host's frames of one board to its newest contacts, in one call
(:class:`~safetouch.skin.host.BoardHost`).

:func:`decode_contacts` takes the k frames the frame decoder unpacked (uint16 counts and
pad status), converts the counts as :meth:`~safetouch.skin.touch.TouchDecoder.update_batch`
does (float64 for the features, int64 for the fault checks), decodes them
(:func:`~safetouch.skin.touch_kernels.decode_frames`, the decoder's state updated in
place) and finds the contact points of the newest frame's touched, fault-free pads
(:func:`~safetouch.skin.cuff_kernels.hits`, :func:`~safetouch.skin.cuff_kernels.contact_points`,
as :meth:`~safetouch.skin.cuff.SkinLayout.contacts` calls them) — the same readings,
state and contacts without the Python between the kernels. Loaded through
:func:`safetouch.jit.kernels`; ``BoardHost`` runs the warm-up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.cuff_kernels import contact_points, hits, warm_up_geometry
from safetouch.skin.pad_model import N_CHANNELS
from safetouch.skin.touch_kernels import decode_frames


@kernel
def decode_contacts(
    channels: np.ndarray,
    pad_status: np.ndarray,
    k: int,
    ch_f: np.ndarray,
    ch_i: np.ndarray,
    head: Any,
    touched: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    force: np.ndarray,
    fault: np.ndarray,
    ready: np.ndarray,
    packed: Any,
    state: Any,
    cuff_of_pad: np.ndarray,
    local_pad: np.ndarray,
    order: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    geometry: Any,
) -> tuple[int, int]:
    """Frames 0 … k − 1 of ``channels`` (K, P, 6) uint16 and ``pad_status`` (K, P) uint8
    decoded, and the contacts of frame k − 1.

    ``ch_f``, ``ch_i`` (K, P, 6) float64 / int64 scratch for the counts; ``head`` the
    tuple ``(j0, n_start, finish_start, first_frame, alpha, alpha_b)`` of
    :func:`~safetouch.skin.touch_kernels.decode_frames`' arguments of those names;
    ``touched`` … ``ready`` its (K, P) and (K,) outputs (rows 0 … k − 1 written);
    ``packed`` the decoder's calibration and parameters (``*cal, *params``) and ``state``
    its :class:`~safetouch.skin.touch.TouchState` fields, as tuples. Then, for frame
    k − 1, :func:`~safetouch.skin.cuff_kernels.contact_points` with the layout's
    ``cuff_of_pad``, ``local_pad`` (P,) int64, into ``order`` (P,), ``points`` and
    ``normals`` (P, 3), and the cuffs' ``geometry``.

    Returns:
        ``(m, faults)``: ``contact_points``' count m (0 when no pad is touched and fault
        free; negative: its error codes) and the faulty pads of frame k − 1.
    """
    for j in range(k):
        for p in range(channels.shape[1]):
            for c in range(N_CHANNELS):
                x = channels[j, p, c]
                ch_f[j, p, c] = np.float64(x)
                ch_i[j, p, c] = np.int64(x)
    decode_frames(
        ch_f[:k],
        ch_i[:k],
        pad_status[:k],
        True,
        *head,
        touched[:k],
        u[:k],
        v[:k],
        force[:k],
        fault[:k],
        ready[:k],
        *packed,
        *state,
    )
    last = k - 1
    faults = 0
    for p in range(fault.shape[1]):
        if fault[last, p] != 0:
            faults += 1
    if not hits(touched[last], fault[last]):
        return 0, faults
    m = contact_points(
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
    return m, faults


def decode_contacts_example(
    rows: int,
    packed: tuple[object, ...],
    state: tuple[np.ndarray, ...],
    ids: tuple[np.ndarray, np.ndarray],
    geometry: tuple[object, ...],
) -> tuple[object, ...]:
    """Arguments of :func:`decode_contacts` of the types :class:`~safetouch.skin.host.BoardHost`
    passes, with scratch for ``rows`` frames: a decoder's ``packed`` calibration and
    parameters and its ``state`` (copied: calling it decodes nothing), the layout's
    ``ids`` (cuff of each pad, pad on its cuff) and cuff ``geometry``."""
    p = state[0].shape[0]
    kp = (rows, p)
    return (
        np.zeros((rows, p, N_CHANNELS), dtype=np.uint16),
        np.zeros(kp, dtype=np.uint8),
        1,
        np.zeros((rows, p, N_CHANNELS)),
        np.zeros((rows, p, N_CHANNELS), dtype=np.int64),
        (0, 0, False, True, 0.5, 0.5),
        np.zeros(kp, dtype=np.bool_),
        np.zeros(kp),
        np.zeros(kp),
        np.zeros(kp),
        np.zeros(kp, dtype=np.int64),
        np.zeros(rows, dtype=np.bool_),
        packed,
        tuple(np.array(a) for a in state),
        *ids,
        np.zeros(p, dtype=np.int64),
        np.zeros((p, 3)),
        np.zeros((p, 3)),
        geometry,
    )


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) :func:`decode_contacts` for the argument types
    :class:`~safetouch.skin.host.BoardHost` passes (one pad on one cuff)."""
    from safetouch.skin.calibration import StackedCalibration
    from safetouch.skin.pad_model import ElectricalParameters
    from safetouch.skin.touch import TouchConfig, new_touch_state, touch_params

    m = np.array([[0.0, 1.0]])
    cal = StackedCalibration(m, m, m, m, m, m, np.ones(1), np.ones(1))
    params = touch_params(TouchConfig(), ElectricalParameters(), 0.1, 0.5)
    ids = (np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64))
    state = tuple(new_touch_state(np.zeros(1)))
    example = decode_contacts_example(1, (*cal, *params), state, ids, warm_up_geometry())
    decode_contacts(*example)
