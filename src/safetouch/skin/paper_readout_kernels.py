"""Compiled (numba) sweep read-out of every pad: :meth:`PaperSkin.step` as one loop over pads.

The circuit and the firmware's report are those of :mod:`safetouch.skin.paper_readout`
(equations there, on the public wrappers); the foam (hysteresis, creep, contact
resistance) is the pad model's, through the same helpers of
:mod:`safetouch.skin.pad_model_kernels`. The readable numpy formulation is the test
oracle in ``tests/skin/reference_paper_readout.py``. Loaded through
:func:`safetouch.jit.kernels`; the :class:`~safetouch.skin.paper_readout.PaperSkin`
constructor runs the warm-up.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.kernel_records import BoardConstants
from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE, N_CHANNELS
from safetouch.skin.pad_model_kernels import (
    BAD_FORCE,
    OK,
    _contact_resistance,
    final_count,
    foam_drive,
    frame_state,
    warm_up_arguments,
)
from safetouch.skin.paper_readout import PIN_N_MINUS, PIN_N_PLUS, PIN_X_PLUS, SweepConstants

R_T_MAX = 1.0e9
"""Contact resistance (Ω) the report gives when the sweep sees no current (untouched)."""
NO_CURRENT = 8.0
"""Counts over the sense resistor below which the differential step saw no current."""
M_IDLE = 2.0e-6
"""Sweep slope (S) below which a pad counts as untouched for the auto-zero (r_t ≳ 500 kΩ,
about 0.03 N; the slope's noise is ≈ 1e-6 S at 3 LSB)."""
ZERO_ALPHA = 1.0 / 64.0
"""Auto-zero low-pass coefficient per idle frame (64 frames: 64 ms at 1 kHz)."""

__all__ = ["BAD_FORCE", "OK", "nodes", "report", "sample"]


@kernel
def _contact_node(
    g: float, fx: float, rx: float, rl: float, open_x: bool, short_x: bool
) -> tuple[float, float, float]:
    """The X layer at the pressure point: (V_c counts, contact branch conductance G, X
    terminal resistance R_x). ``g`` is the foam's conductance (S, floored at 1e-15)."""
    if not g >= 1e-15:
        g = 1e-15 if g == g else g
    if short_x:
        rx = 0.0
    r_xb = rl + rx * fx
    r_xt = rl + rx * (1.0 - fx)
    if open_x:  # X+ cut from the foam: the layer floats at X− (0 V)
        v_c = 0.0
        r_c = r_xb
    else:
        v_c = ADC_SCALE * r_xb / (r_xb + r_xt)
        r_c = r_xb * r_xt / (r_xb + r_xt)
    return v_c, g / (1.0 + g * r_c), 2.0 * rl + rx


@kernel
def _y_node(
    d_minus: float,
    d_plus: float,
    v_c: float,
    g_c: float,
    inv_a: float,
    inv_b: float,
    r_s: float,
) -> tuple[float, float]:
    """ADC voltages (counts) at the Y− and Y+ nodes for DAC outputs ``d₋``, ``d₊``:
    ``V_y = (d₋/a + d₊/b + V_c·G)/(1/a + 1/b + G)``, ``N± = d± − r_s·(d± − V_y)/(a|b)``."""
    v_y = (d_minus * inv_a + d_plus * inv_b + v_c * g_c) / (inv_a + inv_b + g_c)
    return d_minus - r_s * (d_minus - v_y) * inv_a, d_plus - r_s * (d_plus - v_y) * inv_b


@kernel
def _y_branches(
    fy: float, ry: float, rl: float, r_s: float, open_y: bool, short_y: bool
) -> tuple[float, float]:
    """``1/a``, ``1/b`` of the Y electrodes' branches (0 for Y+ cut from the foam)."""
    if short_y:
        ry = 0.0
    inv_a = 1.0 / (r_s + rl + ry * fy)
    inv_b = 0.0 if open_y else 1.0 / (r_s + rl + ry * (1.0 - fy))
    return inv_a, inv_b


@kernel
def _fold(x: float, lo: float, hi: float) -> float:
    """``x`` reflected into ``[lo, hi]`` at its ends (a triangle wave; identity inside)."""
    w = hi - lo
    t = (x - lo) % (2.0 * w)
    return lo + (t if t <= w else 2.0 * w - t)


@kernel
def _report_pad(
    a: np.ndarray, sw: SweepConstants, zero: np.ndarray, update: bool, out: np.ndarray
) -> None:
    """The six channels (unrounded) of one pad's conversions ``a`` (2K + 3,) into ``out``
    (:func:`~safetouch.skin.paper_readout.report_channels`), with the Y nodes' ADC
    offsets ``zero`` (2,) subtracted; if ``update`` and the sweep sees no current
    (``m < M_IDLE``), ``zero`` follows the idle offsets (auto-zero)."""
    levels = sw.levels
    k_count = levels.shape[0]
    r_s = sw.r_sense
    r_xtot = 2.0 * sw.r_lead + sw.r_x
    r_ytot = 2.0 * sw.r_lead + sw.r_y
    z_minus = zero[0]
    z_plus = zero[1]
    # the line I = m·(s − s*) through the sweep (least squares), and ρ = Σ i₊I / Σ I²
    ms = 0.0
    mi = 0.0
    for k in range(k_count):
        ms += levels[k]
        mi += (levels[k] - a[2 * k] + z_minus) / r_s + (levels[k] - a[2 * k + 1] + z_plus) / r_s
    ms /= k_count
    mi /= k_count
    sxx = 0.0
    sxy = 0.0
    spi = 0.0
    sii = 0.0
    for k in range(k_count):
        i_minus = (levels[k] - a[2 * k] + z_minus) / r_s
        i_plus = (levels[k] - a[2 * k + 1] + z_plus) / r_s
        i_tot = i_minus + i_plus
        sxx += (levels[k] - ms) ** 2
        sxy += (levels[k] - ms) * (i_tot - mi)
        spi += i_plus * i_tot
        sii += i_tot * i_tot
    m = sxy / sxx
    lo_x = sw.r_lead / r_xtot
    xi = _fold((ms - mi / m) / ADC_SCALE if m != 0.0 else 0.5, lo_x, 1.0 - lo_x)
    rho = spi / sii if sii > 0.0 else 0.5
    r_yb = _fold(rho * (2.0 * r_s + r_ytot) - r_s, sw.r_lead, r_ytot - sw.r_lead)
    r_xb = xi * r_xtot
    r_xt = r_xtot - r_xb
    r_yt = r_ytot - r_yb
    ya = r_s + r_yb
    yb = r_s + r_yt
    r_t = R_T_MAX
    if m > 1.0 / R_T_MAX:
        r_t = 1.0 / m - r_xb * r_xt / r_xtot - ya * yb / (ya + yb)
        r_t = min(max(r_t, 1.0), R_T_MAX)
    total = r_yt + r_t + r_xb
    out[0] = ADC_SCALE * xi
    out[1] = ADC_SCALE * r_yb / r_ytot
    out[2] = ADC_SCALE * r_xb / total
    out[3] = ADC_SCALE * (r_t + r_xb) / total
    out[4] = ADC_SCALE - a[2 * k_count]
    # the differential step: Y layer resistance from the current through Y+'s sense resistor
    n_minus = a[2 * k_count + 1] - z_minus
    n_plus = a[2 * k_count + 2] - z_plus
    drop = ADC_SCALE - n_plus
    if drop < NO_CURRENT:
        out[5] = 0.0
    else:
        r_y_meas = max((n_plus - n_minus) * r_s / drop, 0.0)
        out[5] = ADC_SCALE * r_s / (r_s + r_y_meas)
    if update and m < M_IDLE:
        d_minus = 0.0
        d_plus = 0.0
        for k in range(k_count):
            d_minus += a[2 * k] - levels[k]
            d_plus += a[2 * k + 1] - levels[k]
        zero[0] = z_minus + ZERO_ALPHA * (d_minus / k_count - z_minus)
        zero[1] = z_plus + ZERO_ALPHA * (d_plus / k_count - z_plus)


@kernel
def report(
    a: np.ndarray, sweep_fields: Any, zero: np.ndarray, update: bool, out: np.ndarray
) -> None:
    """The channels (P, 6) of conversions ``a`` (P, 2K + 3) into ``out``; the
    :class:`SweepConstants` as a plain tuple of its fields, then the offsets ``zero``
    (P, 2) and whether to update them (not a per-frame entry: :func:`sample` reports)."""
    sw = SweepConstants(*sweep_fields)
    for p in range(a.shape[0]):
        _report_pad(a[p], sw, zero[p], update, out[p])


@kernel
def nodes(
    d_minus: float,
    d_plus: float,
    u: float,
    v: float,
    force: float,
    r_c: float,
    rx: float,
    ry: float,
    rl: float,
    a_x: float,
    a_y: float,
    open_x: bool,
    open_y: bool,
    short_x: bool,
    short_y: bool,
    board_fields: Any,
    sweep_fields: Any,
    out: np.ndarray,
) -> None:
    """Noise-free N₋, N₊, X+ (counts) of one pad under a static touch into ``out`` (3,);
    the pad's truth, its faults, then ``BoardConstants`` and ``SweepConstants`` as plain
    tuples of their fields (a stand-in ADC's helper, not a per-frame entry)."""
    board = BoardConstants(*board_fields)
    sw = SweepConstants(*sweep_fields)
    g = board.g_leak
    if force > 0.0:
        g = 1.0 / _contact_resistance(force, board.r_series, r_c, board.beta) + board.g_leak
    fx = u + a_x * math.sin(np.pi * u)
    fy = v + a_y * math.sin(np.pi * v)
    v_c, g_c, r_x_tot = _contact_node(g, fx, rx, rl, open_x, short_x)
    inv_a, inv_b = _y_branches(fy, ry, rl, sw.r_sense, open_y, short_y)
    out[0], out[1] = _y_node(d_minus, d_plus, v_c, g_c, inv_a, inv_b, sw.r_sense)
    out[2] = ADC_SCALE if open_x else ADC_SCALE * r_x_tot / (sw.r_shunt + r_x_tot)


@kernel
def _convert(
    volts: float,
    offset: float,
    p: int,
    r: int,
    noise_block: np.ndarray,
    noise_row: int,
    noise: bool,
) -> float:
    """One ADC conversion ``r`` of pad ``p``: its pin's offset drift (counts) and noise,
    rounding, 12-bit clipping."""
    if noise:
        volts = volts + offset
        volts = volts + noise_block[noise_row, p, r]
    c = np.rint(volts)
    if c < 0.0:
        c = 0.0
    elif c > ADC_MAX:
        c = float(ADC_MAX)
    return c


@kernel
def sample(
    u: np.ndarray,
    v: np.ndarray,
    force: np.ndarray,
    pad_fields: Any,
    board_fields: Any,
    state_fields: Any,
    sweep_fields: Any,
    zero: np.ndarray,
    noise_block: np.ndarray,
    noise_row: int,
    noise: bool,
    t: float,
    dt: float,
    reads: np.ndarray,
    out: np.ndarray,
) -> int:
    """One swept frame of P pads: conversions into ``reads`` (P, 2K + 3), channels into
    ``out`` (P, 6) uint16, the auto-zero offsets ``zero`` (P, 2) updated; returns ``OK``
    or ``BAD_FORCE`` (nothing changed). ``PadConstants``, ``BoardConstants``, ``SkinState``
    and ``SweepConstants`` come as plain tuples of their fields (see
    :mod:`~safetouch.skin.pad_model_kernels`: numba types a plain tuple on its fast path)."""
    pad, board, state, finite = frame_state(pad_fields, board_fields, state_fields, force)
    if not finite:
        return BAD_FORCE
    sweep = SweepConstants(*sweep_fields)
    p_count = u.shape[0]
    levels = sweep.levels
    k_count = levels.shape[0]
    r_s = sweep.r_sense
    two_pi_t = 2.0 * np.pi * t
    raw = np.empty(N_CHANNELS)
    drift = np.zeros(3)  # each ADC pin's offset drift (counts), once per pad and frame
    for p in range(p_count):
        if noise:
            for pin in range(3):
                drift[pin] = board.offset_drift_lsb * math.sin(
                    two_pi_t / pad.offset_period[p, pin] + pad.offset_phase[p, pin]
                )
        f_eff, g_leak = foam_drive(force[p], p, pad, board, state, noise, dt, two_pi_t)
        uu = min(max(u[p], 0.0), 1.0)
        vv = min(max(v[p], 0.0), 1.0)
        g = g_leak
        if f_eff > 0:
            g = 1.0 / _contact_resistance(f_eff, board.r_series, pad.r_c[p], board.beta) + g_leak
        else:
            uu = 0.5
            vv = 0.5
        fx = uu + pad.a_x[p] * math.sin(np.pi * uu)
        fy = vv + pad.a_y[p] * math.sin(np.pi * vv)
        v_c, g_c, r_x_tot = _contact_node(
            g, fx, pad.r_x[p], pad.r_lead[p], state.open_x[p], state.short_x[p]
        )
        inv_a, inv_b = _y_branches(
            fy, pad.r_y[p], pad.r_lead[p], r_s, state.open_y[p], state.short_y[p]
        )
        row = reads[p]
        for k in range(k_count):
            s = levels[k]
            n_m, n_p = _y_node(s, s, v_c, g_c, inv_a, inv_b, r_s)
            row[2 * k] = _convert(n_m, drift[PIN_N_MINUS], p, 2 * k, noise_block, noise_row, noise)
            row[2 * k + 1] = _convert(
                n_p, drift[PIN_N_PLUS], p, 2 * k + 1, noise_block, noise_row, noise
            )
        x_plus = ADC_SCALE
        if not state.open_x[p]:
            x_plus = ADC_SCALE * r_x_tot / (sweep.r_shunt + r_x_tot)
        r = 2 * k_count
        row[r] = _convert(x_plus, drift[PIN_X_PLUS], p, r, noise_block, noise_row, noise)
        n_m, n_p = _y_node(0.0, ADC_SCALE, v_c, g_c, inv_a, inv_b, r_s)
        row[r + 1] = _convert(n_m, drift[PIN_N_MINUS], p, r + 1, noise_block, noise_row, noise)
        row[r + 2] = _convert(n_p, drift[PIN_N_PLUS], p, r + 2, noise_block, noise_row, noise)
        _report_pad(row, sweep, zero[p], True, raw)
        for c in range(N_CHANNELS):
            count = final_count(raw[c], p, c, state.stuck_value, state.saturated, state.last)
            out[p, c] = np.uint16(count)
    return OK


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types
    :mod:`safetouch.skin.paper_readout` passes."""
    from safetouch.skin.pad_model import ElectricalParameters
    from safetouch.skin.paper_readout import SweepParameters, sweep_constants

    sw_p = SweepParameters(levels=3)
    sw = sweep_constants(sw_p, ElectricalParameters())
    pad, board, state = warm_up_arguments()
    z = np.zeros(1)
    o = np.ones(1)
    noise = np.zeros((1, 1, sw_p.reads))
    reads = np.empty((1, sw_p.reads))
    sample(
        z,
        z,
        o,
        tuple(pad),
        tuple(board),
        tuple(state),
        tuple(sw),
        np.zeros((1, 2)),
        noise,
        0,
        True,
        0.0,
        0.001,
        reads,
        np.empty((1, 6), np.uint16),
    )
    report(reads, tuple(sw), np.zeros((1, 2)), False, np.empty((1, N_CHANNELS)))
    nodes(
        0.0,
        1.0,
        0.5,
        0.5,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        0.0,
        0.0,
        False,
        False,
        False,
        False,
        tuple(board),
        tuple(sw),
        np.empty(3),
    )
