"""Compiled (numba): the simulated board's samples straight to their frames, in one call
(:meth:`~safetouch.skin.simulated_skin.SimulatedSkin.sample_frames`).

A simulation gathers, per sample and pad, the force-weighted sums of its contacts
(Σ N, Σ N·u, Σ N·v). :func:`sample_frames` turns k such samples into the bytes the board
sends: each pad's touch position is the force-weighted mean ``u = Σ N·u / Σ N`` (the pad
centre 0.5 where Σ N = 0), the pad model samples the board
(:func:`~safetouch.skin.pad_model_kernels.step`) and the frame encoder writes their
frames (:func:`~safetouch.skin.protocol_kernels.encode_many`, frame status and pad
status 0) — the same counts and bytes as
:meth:`~safetouch.skin.simulated_skin.SimulatedSkin.step_many` followed by
:func:`~safetouch.skin.protocol.encode_frames`, without the Python between them. Loaded
through :func:`safetouch.jit.kernels`; ``SimulatedSkin.sample_frames`` runs
the warm-up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.pad_model import N_CHANNELS
from safetouch.skin.pad_model_kernels import BAD_FORCE, step, warm_up_arguments
from safetouch.skin.protocol import MAX_PADS, frame_size
from safetouch.skin.protocol_kernels import encode_many


@kernel
def sample_frames(
    force: np.ndarray,
    force_u: np.ndarray,
    force_v: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    j0: int,
    n: int,
    noise_block: np.ndarray,
    noise_row: int,
    noise: bool,
    t: float,
    dt: float,
    seq: int,
    stamps: np.ndarray,
    pad_status: np.ndarray,
    counts: np.ndarray,
    out: np.ndarray,
    pad_fields: Any,
    board_fields: Any,
    state_fields: Any,
) -> tuple[int, int, float, bool]:
    """Samples j0 … j0 + n − 1 of the sums ``force``, ``force_u``, ``force_v`` (K, P) into
    ``counts`` (K, P, 6) uint16 and their frames into ``out`` (uint8, K frames of P pads).

    Per sample j and pad p: ``u[j, p] = force_u[j, p] / force[j, p]`` and
    ``v[j, p] = force_v[j, p] / force[j, p]`` where ``force[j, p] > 0``, else 0.5 (``u``,
    ``v`` (K, P) scratch); then :func:`~safetouch.skin.pad_model_kernels.step` of those
    rows (``noise_block``, ``noise_row``, ``noise``, ``t``, ``dt`` and the three tuples as
    it takes them) and, unless a force was NaN or inf, frame j encoded with sequence
    number ``seq + j`` and board time ``stamps[j]`` (µs) at byte ``j·frame_size(P)`` of
    ``out`` (``pad_status`` (≥ P,) uint8). The sums of the rows sampled are set to 0.

    Returns:
        ``(done, status, t, ok)``: :func:`step`'s samples taken, status and clock, and
        whether the frames were encoded (False if a count exceeds 12 bits or a force
        was NaN or inf).
    """
    stop = j0 + n
    for j in range(j0, stop):
        for p in range(force.shape[1]):
            f = force[j, p]
            if f > 0.0:
                u[j, p] = force_u[j, p] / f
                v[j, p] = force_v[j, p] / f
            else:
                u[j, p] = 0.5
                v[j, p] = 0.5
    done, status, t = step(
        u[j0:stop],
        v[j0:stop],
        force[j0:stop],
        noise_block,
        noise_row,
        noise,
        t,
        dt,
        counts[j0:stop],
        pad_fields,
        board_fields,
        state_fields,
    )
    if status == BAD_FORCE:
        return done, status, t, False
    for j in range(j0, stop):
        for p in range(force.shape[1]):
            force[j, p] = 0.0
            force_u[j, p] = 0.0
            force_v[j, p] = 0.0
    size = out.shape[0] // counts.shape[0]
    ok = encode_many(
        seq + j0, stamps[j0:stop], 0, counts[j0:stop], pad_status, out[j0 * size : stop * size]
    )
    return done, status, t, ok


def sample_frames_example(
    packed: tuple[tuple[Any, ...], ...], rows: int, dt: float
) -> tuple[object, ...]:
    """Arguments of :func:`sample_frames` of the types a board of ``packed`` (its pad
    constants, board constants and state fields) passes, for ``rows`` samples (on copies
    of the state: calling it samples nothing)."""
    pad, board, state = packed
    p = state[0].shape[0]
    z = np.zeros((rows, p))
    return (
        *(z.copy() for _ in range(5)),
        0,
        1,
        np.zeros((1, 1, 1)),
        0,
        False,
        0.0,
        dt,
        0,
        np.zeros(rows, dtype=np.int64),
        np.zeros(MAX_PADS, dtype=np.uint8),
        np.zeros((rows, p, N_CHANNELS), dtype=np.uint16),
        np.zeros(rows * frame_size(p), dtype=np.uint8),
        pad,
        board,
        tuple(a.copy() for a in state),
    )


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) :func:`sample_frames` for the argument types
    :meth:`~safetouch.skin.simulated_skin.SimulatedSkin.sample_frames` passes."""
    pad, board, state = warm_up_arguments()
    sample_frames(*sample_frames_example((tuple(pad), tuple(board), tuple(state)), 1, 0.001))
