"""Compiled (numba) samples of every pad: :meth:`SimulatedSkin.step` (and
:meth:`~SimulatedSkin.step_many`, k samples in one call) as one loop over samples and pads.

The arithmetic is that of :mod:`safetouch.skin.pad_model` (hysteresis and creep, the foam
curve, leakage drift, the loaded dividers of :func:`~safetouch.skin.pad_model.ideal_channels`,
electrode faults, offset drift, noise, 12-bit rounding, stuck and saturated channels), term
for term in the same order, so the counts equal the numpy formulation's; ``pow`` and
``log10`` may differ from numpy's SIMD versions in the last bit, which moves a count only
if it lies within ~1e-12 of a rounding boundary. The Gaussian noise comes in as a
pre-drawn array (the kernel has no random generator). Plain loops over P ≤ 64 pads: the
numpy version's cost was per-call overhead on (P, 6) arrays, not arithmetic.

Parameters are the NamedTuples of :mod:`safetouch.skin.pad_model`
(:class:`~safetouch.skin.pad_model.PadConstants`,
:class:`~safetouch.skin.pad_model.BoardConstants`,
:class:`~safetouch.skin.pad_model.SkinState`), passed as plain tuples of their fields
and rebuilt inside the kernels. The helpers for hysteresis and creep, the
foam curve and the dividers also serve the public
:meth:`~safetouch.skin.simulated_skin.SimulatedSkin.effective_force`,
:func:`~safetouch.skin.pad_model.contact_resistance` and
:func:`~safetouch.skin.pad_model.ideal_channels` (the numpy formulation is the test oracle
in ``tests/skin/reference_pad_model.py``). Loaded through :func:`safetouch.jit.kernels`;
the constructor of :class:`~safetouch.skin.simulated_skin.SimulatedSkin` runs the warm-up.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.kernel_records import BoardConstants, PadConstants, SkinState
from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE, N_CHANNELS

OK = 0
"""Status: the sample was taken."""
BAD_FORCE = 1
"""Status: a force is NaN or inf; nothing was changed."""
NAN_COUNT = 2
"""Status: a count was NaN (a NaN position on a touched pad); it was cast to 0."""

_SIN_HALF_PI = math.sin(np.pi * 0.5)


@kernel
def _hysteresis_creep(
    force: float,
    f_hyst: np.ndarray,
    t_load: np.ndarray,
    p: int,
    hysteresis: float,
    creep: float,
    creep_tau: float,
    noise: bool,
    dt: float,
) -> float:
    """Advance pad p's play operator ``f_hyst[p]`` and load time ``t_load[p]`` (the
    :class:`SkinState` arrays) by one sample; return F_eff (N).

    ``F = max(force, 0)``, ``F_h = clip(F_h, F, F·(1 + h))``, ``t_load`` grows while
    ``F > 0`` and resets otherwise, ``F_eff = F_h·(1 + c·log10(1 + t_load/τ_c))`` (no
    creep without noise); ``h``, ``c``, ``τ_c`` are the :class:`BoardConstants` fields
    ``hysteresis``, ``creep``, ``creep_tau``. NaN propagates as in numpy
    (``np.maximum``/``np.clip``).
    """
    f = 0.0 if force < 0.0 else force
    fh = f_hyst[p]
    if f != f or fh < f:
        fh = f
    hi = f * (1.0 + hysteresis)
    if hi != hi or fh > hi:
        fh = hi
    f_hyst[p] = fh
    if f > 0:
        t_load[p] = t_load[p] + dt
    else:
        t_load[p] = 0.0
    if noise:
        return fh * (1.0 + creep * math.log10(1.0 + t_load[p] / creep_tau))
    return fh * 1.0


@kernel
def all_finite(x: np.ndarray) -> bool:
    """Whether every value of the 1-D array ``x`` is finite (no NaN, no inf)."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@kernel
def frame_state(
    pad_fields: tuple[Any, ...],
    board_fields: tuple[Any, ...],
    state_fields: tuple[Any, ...],
    force: np.ndarray,
) -> tuple[PadConstants, BoardConstants, SkinState, bool]:
    """A frame kernel's start: :class:`PadConstants`, :class:`BoardConstants` and
    :class:`SkinState` rebuilt from their plain tuples, and whether ``force`` is finite."""
    return (
        PadConstants(*pad_fields),
        BoardConstants(*board_fields),
        SkinState(*state_fields),
        all_finite(force),
    )


@kernel
def foam_drive(
    force: float,
    p: int,
    pad: PadConstants,
    board: BoardConstants,
    state: SkinState,
    noise: bool,
    dt: float,
    two_pi_t: float,
) -> tuple[float, float]:
    """Pad p's foam for one sample: ``(F_eff, g_leak)``.

    F_eff (N) from :func:`_hysteresis_creep` (``state.f_hyst[p]``, ``state.t_load[p]``
    advanced), and the leak conductance (S) ``g_leak·(1 + d·sin(2πt/T_d + φ_p))`` with
    noise, ``g_leak`` without (``two_pi_t`` = 2πt; the :class:`BoardConstants` fields
    ``g_leak``, ``leak_drift``, ``drift_period``, the pad's ``leak_phase``).
    """
    f_eff = _hysteresis_creep(
        force,
        state.f_hyst,
        state.t_load,
        p,
        board.hysteresis,
        board.creep,
        board.creep_tau,
        noise,
        dt,
    )
    if noise:
        return f_eff, board.g_leak * (
            1.0 + board.leak_drift * math.sin(two_pi_t / board.drift_period + pad.leak_phase[p])
        )
    return f_eff, board.g_leak


@kernel
def _contact_resistance(f_eff: float, r_series: float, r_c: float, beta: float) -> float:
    """Foam contact resistance ``r_series + r_c·F^(−β)`` (Ω); inf for F ≤ 0 or NaN."""
    if f_eff > 0:
        return r_series + r_c * f_eff ** (-beta)
    return math.inf


@kernel
def _dividers(
    fx: float, fy: float, g: float, rx: float, ry: float, rl: float, r_in: float, raw: np.ndarray
) -> None:
    """Channels x, y, z1, z2 (counts, unclipped) into ``raw[0:4]`` for layer coordinates
    ``fx = f_x(u)``, ``fy = f_y(v)`` and conductance ``g`` (S, floored at 1e-15)."""
    if not g >= 1e-15:
        g = 1e-15 if g == g else g
    rt = 1.0 / g
    r_xb = rl + rx * fx
    r_xt = rl + rx * (1.0 - fx)
    r_yb = rl + ry * fy
    r_yt = rl + ry * (1.0 - fy)
    raw[0] = (
        ADC_SCALE * r_xb / (r_xb + r_xt) * r_in / (r_in + r_xb * r_xt / (r_xb + r_xt) + rt + r_yt)
    )
    raw[1] = (
        ADC_SCALE * r_yb / (r_yb + r_yt) * r_in / (r_in + r_yb * r_yt / (r_yb + r_yt) + rt + r_xt)
    )
    total = r_yt + rt + r_xb
    raw[2] = ADC_SCALE * r_xb / total
    raw[3] = ADC_SCALE * (rt + r_xb) / total


# The per-sample entries take each NamedTuple as a plain ``tuple`` of its fields and
# rebuild it inside (``BoardConstants(*board)``): numba's dispatcher types a plain tuple
# of arrays and numbers on its fast path, but a NamedTuple argument on the slow Python
# one (measured, numba 0.68: ~5 µs a call against ~10 µs). The callers keep the tuples.


@kernel
def effective_force(
    force: np.ndarray,
    noise: bool,
    dt: float,
    out: np.ndarray,
    board_fields: Any,
    state_fields: Any,
) -> None:
    """F_eff (P,) of forces ``force`` (P,) into ``out``, advancing the state by one
    sample; then the fields of :class:`BoardConstants` and of :class:`SkinState` as plain
    tuples."""
    b = BoardConstants(*board_fields)
    s = SkinState(*state_fields)
    for p in range(force.shape[0]):
        out[p] = _hysteresis_creep(
            force[p], s.f_hyst, s.t_load, p, b.hysteresis, b.creep, b.creep_tau, noise, dt
        )


@kernel
def contact_resistance(
    force: np.ndarray, r_series: float, r_c: float, beta: float, out: np.ndarray
) -> None:
    """Contact resistance (Ω) of each effective force (N) of ``force`` (N,) into ``out``."""
    for i in range(force.shape[0]):
        out[i] = _contact_resistance(force[i], r_series, r_c, beta)


@kernel
def ideal_channels(
    u: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
    rx: np.ndarray,
    ry: np.ndarray,
    rl: np.ndarray,
    a_x: np.ndarray,
    a_y: np.ndarray,
    r_in: float,
    r_shunt: float,
    out: np.ndarray,
) -> None:
    """Noise-free counts (N, 6) into ``out`` of N positions (all inputs (N,))."""
    for i in range(u.shape[0]):
        fx = u[i] + a_x[i] * math.sin(np.pi * u[i])
        fy = v[i] + a_y[i] * math.sin(np.pi * v[i])
        _dividers(fx, fy, g[i], rx[i], ry[i], rl[i], r_in, out[i])
        out[i, 4] = ADC_SCALE * r_shunt / (r_shunt + 2.0 * rl[i] + rx[i])
        out[i, 5] = ADC_SCALE * r_shunt / (r_shunt + 2.0 * rl[i] + ry[i])


@kernel
def step(
    u: np.ndarray,
    v: np.ndarray,
    force: np.ndarray,
    noise_block: np.ndarray,
    noise_row: int,
    noise: bool,
    t: float,
    dt: float,
    out: np.ndarray,
    pad_fields: Any,
    board_fields: Any,
    state_fields: Any,
) -> tuple[int, int, float]:
    """k consecutive samples of P pads into ``out`` (k, P, 6) uint16.

    ``u``, ``v``, ``force`` (k, P), row j as given to the j-th ``SimulatedSkin.step``
    (not clipped yet); sample j reads the Gaussian noise (LSB) ``noise_block[noise_row +
    j]`` (P, 6) (only when ``noise``); the clock ``t`` advances by ``dt`` after each
    sample, as ``SimulatedSkin.step`` advances it; then the per-pad constants, the
    board's constants and the state as plain tuples of the fields of
    :class:`PadConstants`, :class:`BoardConstants` and :class:`SkinState` (the state's
    arrays are updated in place).

    Returns:
        ``(done, status, t)``: the samples taken (fewer than k only when a force is NaN
        or inf: status ``BAD_FORCE``, and that sample changed nothing), the status
        (``NAN_COUNT`` if any sample had a NaN count, else ``OK``) and the clock after
        the last sample taken.
    """
    status = OK
    raw = np.empty(N_CHANNELS)
    for j in range(u.shape[0]):
        pad, board, state, finite = frame_state(pad_fields, board_fields, state_fields, force[j])
        if not finite:
            return j, BAD_FORCE, t
        r_in = board.r_in
        two_pi_t = 2.0 * np.pi * t
        for p in range(u.shape[1]):
            f_eff, g_leak = foam_drive(force[j, p], p, pad, board, state, noise, dt, two_pi_t)
            touched = f_eff > 0
            if touched:
                g = (
                    1.0 / _contact_resistance(f_eff, board.r_series, pad.r_c[p], board.beta)
                    + g_leak
                )
                uu = u[j, p]
                if uu < 0.0:
                    uu = 0.0
                elif uu > 1.0:
                    uu = 1.0
                vv = v[j, p]
                if vv < 0.0:
                    vv = 0.0
                elif vv > 1.0:
                    vv = 1.0
                fx = uu + pad.a_x[p] * math.sin(np.pi * uu)
                fy = vv + pad.a_y[p] * math.sin(np.pi * vv)
            else:  # the pad centre: sin(π/2) is exactly 1.0
                g = 0.0 + g_leak
                fx = 0.5 + pad.a_x[p] * _SIN_HALF_PI
                fy = 0.5 + pad.a_y[p] * _SIN_HALF_PI
            _dividers(fx, fy, g, pad.r_x[p], pad.r_y[p], pad.r_lead[p], r_in, raw)
            raw[4] = pad.ix0[p]
            raw[5] = pad.iy0[p]
            _electrode_faults(p, pad, state, raw)
            for c in range(N_CHANNELS):
                r = raw[c]
                if noise:
                    r = r + board.offset_drift_lsb * math.sin(
                        two_pi_t / pad.offset_period[p, c] + pad.offset_phase[p, c]
                    )
                    r = r + noise_block[noise_row + j, p, c]
                count = final_count(r, p, c, state.stuck_value, state.saturated, state.last)
                if count == count:
                    out[j, p, c] = np.uint16(count)
                else:
                    out[j, p, c] = 0
                    status = NAN_COUNT
        t += dt
    return u.shape[0], status, t


@kernel
def _electrode_faults(p: int, pad: PadConstants, state: SkinState, raw: np.ndarray) -> None:
    """Pad p's electrode faults on its channels ``raw`` (6,), in this order."""
    if state.open_x[p]:  # X+ disconnected: the X layer floats at X− (0 V); Z1 (at X+) → 0
        raw[0] = 0.0
        raw[2] = 0.0
        raw[4] = 0.0
    if state.open_y[p]:  # Y+ disconnected: no Y drive, no Z drive
        raw[1] = 0.0
        raw[2] = 0.0
        raw[3] = 0.0
        raw[5] = 0.0
    # electrodes shorted together: the layer sits at mid-supply, the current rises
    if state.short_x[p]:
        raw[0] = ADC_SCALE / 2
        raw[4] = pad.i_short[p]
    if state.short_y[p]:
        raw[1] = ADC_SCALE / 2
        raw[5] = pad.i_short[p]


@kernel
def final_count(
    raw: float,
    p: int,
    c: int,
    stuck_value: np.ndarray,
    saturated: np.ndarray,
    last: np.ndarray,
) -> float:
    """Channel c of pad p as the ADC reports it: ``raw`` rounded and clipped to
    [0, ADC_MAX], or the value of a stuck channel, or full scale if saturated; kept in
    ``last`` (the ``SkinState`` arrays) for a channel that gets stuck. NaN stays NaN."""
    count = np.rint(raw)
    if count < 0.0:
        count = 0.0
    elif count > ADC_MAX:
        count = float(ADC_MAX)
    sv = stuck_value[p, c]
    if sv == sv:  # not NaN: the channel is stuck
        count = sv
    if saturated[p, c]:
        count = float(ADC_MAX)
    last[p, c] = count
    return float(count)


def warm_up_arguments() -> tuple[PadConstants, BoardConstants, SkinState]:
    """One pad's placeholder constants, the nominal board's and a fresh state: the
    argument types the pad-model kernels (this module's and
    :mod:`~safetouch.skin.paper_readout_kernels`) are warmed up with."""
    from safetouch.skin.pad_model import (
        ElectricalParameters,
        FoamParameters,
        board_constants,
        new_skin_state,
    )

    z = np.zeros(1)
    o = np.ones(1)
    o6 = np.ones((1, N_CHANNELS))
    pad = PadConstants(o, o, o, o, z, z, z, o, o, o, z[:, None] * o6, o6)
    return pad, board_constants(FoamParameters(), ElectricalParameters()), new_skin_state(1)


def step_entry(packed: tuple[tuple[Any, ...], ...], dt: float) -> Any:
    """The compiled entry point of :func:`step` for a board's argument types
    (``jit.entry_point``: numba's dispatch would type the three tuples of constants and
    state in Python on every call, ~30 µs): ``packed`` its (pad constants, board
    constants, state) fields, ``dt`` its sample period. Built on a copy of the state, so
    building it samples nothing."""
    from safetouch.jit import entry_point

    pad, board, state = packed
    p = state[0].shape[0]
    z = np.zeros((1, p))
    counts = np.empty((1, p, N_CHANNELS), dtype=np.uint16)
    block = np.zeros((1, p, N_CHANNELS))
    scratch = tuple(a.copy() for a in state)
    return entry_point(step, z, z, z, block, 0, False, 0.0, dt, counts, pad, board, scratch)


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types
    :mod:`safetouch.skin.pad_model` passes."""
    pad, board, state = warm_up_arguments()
    z = np.zeros(1)
    o = np.ones(1)
    noise = np.zeros((1, 1, N_CHANNELS))
    z2 = np.zeros((1, 1))
    out2 = np.empty((1, 1, 6), np.uint16)
    fields = (tuple(pad), tuple(board), tuple(state))
    step(z2, z2, z2 + 1.0, noise, 0, True, 0.0, 0.001, out2, *fields)
    effective_force(z, True, 0.001, np.empty(1), tuple(board), tuple(state))
    contact_resistance(o, 1.0, 1.0, 1.0, np.empty(1))
    ideal_channels(z, z, o, o, o, o, z, z, 1.0, 1.0, np.empty((1, N_CHANNELS)))
