"""Compiled (numba) sample of every pad: :meth:`SimulatedSkin.step` as one loop over pads.

The arithmetic is that of :mod:`safetouch.skin.pad_model` (hysteresis and creep, the foam
curve, leakage drift, the loaded dividers of :func:`~safetouch.skin.pad_model.ideal_channels`,
electrode faults, offset drift, noise, 12-bit rounding, stuck and saturated channels), term
for term in the same order, so the counts equal the numpy formulation's; ``pow`` and
``log10`` may differ from numpy's SIMD versions in the last bit, which moves a count only
if it lies within ~1e-12 of a rounding boundary. The Gaussian noise comes in as a
pre-drawn array (the kernel has no random generator). Plain loops over P ≤ 64 pads: the
numpy version's cost was per-call overhead on (P, 6) arrays, not arithmetic.

Imported on the first :meth:`SimulatedSkin.step`; numba caches the machine code on disk
(``cache=True``), so the compile happens once per checkout.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# indices into the per-pad constant rows (``SimulatedSkin._pad_consts``, shape (P, 10))
R_C, R_X, R_Y, R_LEAD, A_X, A_Y, LEAK_PHASE, IX0, IY0, I_SHORT = range(10)
# indices into the board constants (``SimulatedSkin._board_consts``)
(
    HYST,
    CREEP,
    CREEP_TAU,
    R_SERIES,
    BETA,
    G_LEAK,
    LEAK_DRIFT,
    DRIFT_PERIOD,
    OFFSET_LSB,
    R_IN,
) = range(10)
N_BOARD_CONSTS = 10

OK = 0
"""Status: the sample was taken."""
BAD_FORCE = 1
"""Status: a force is NaN or inf; nothing was changed."""
NAN_COUNT = 2
"""Status: a count was NaN (a NaN position on a touched pad); it was cast to 0."""

_ADC_SCALE = 4096.0
_ADC_MAX = 4095.0
_SIN_HALF_PI = math.sin(np.pi * 0.5)


@njit(cache=True, nogil=True, error_model="numpy")
def step(
    u: np.ndarray,
    v: np.ndarray,
    force: np.ndarray,
    pad: np.ndarray,
    board: np.ndarray,
    off_phase: np.ndarray,
    off_period: np.ndarray,
    f_hyst: np.ndarray,
    t_load: np.ndarray,
    stuck_value: np.ndarray,
    saturated: np.ndarray,
    open_x: np.ndarray,
    open_y: np.ndarray,
    short_x: np.ndarray,
    short_y: np.ndarray,
    last: np.ndarray,
    noise_block: np.ndarray,
    noise_row: int,
    noise: bool,
    t: float,
    dt: float,
    out: np.ndarray,
) -> int:
    """One sample of P pads into ``out`` (P, 6) uint16; returns a status (``OK`` …).

    ``u``, ``v``, ``force`` (P,) as given to ``step`` (not clipped yet); ``pad`` (P, 10)
    and ``board`` (10,) constants; the state arrays (``f_hyst``, ``t_load``, ``last``)
    are updated in place; ``noise_block[noise_row]`` (P, 6) is the Gaussian noise in LSB
    (read only when ``noise``).
    """
    p_count = u.shape[0]
    for p in range(p_count):
        if not math.isfinite(force[p]):
            return BAD_FORCE
    hyst1 = 1.0 + board[HYST]
    r_series = board[R_SERIES]
    beta = board[BETA]
    r_in = board[R_IN]
    two_pi_t = 2.0 * np.pi * t
    status = OK
    raw = np.empty(6)
    for p in range(p_count):
        # hysteresis (play operator) and creep: SimulatedSkin.effective_force
        f = force[p]
        if f < 0.0:
            f = 0.0
        fh = f_hyst[p]
        if fh < f:
            fh = f
        hi = f * hyst1
        if fh > hi:
            fh = hi
        f_hyst[p] = fh
        if f > 0:
            t_load[p] = t_load[p] + dt
        else:
            t_load[p] = 0.0
        if noise:
            creep = 1.0 + board[CREEP] * math.log10(1.0 + t_load[p] / board[CREEP_TAU])
            f_eff = fh * creep
        else:
            f_eff = fh * 1.0
        touched = f_eff > 0
        if noise:
            g_leak = board[G_LEAK] * (
                1.0
                + board[LEAK_DRIFT] * math.sin(two_pi_t / board[DRIFT_PERIOD] + pad[p, LEAK_PHASE])
            )
        else:
            g_leak = board[G_LEAK]
        if touched:
            r_t = r_series + pad[p, R_C] * f_eff ** (-beta)
            g = 1.0 / r_t + g_leak
            uu = u[p]
            if uu < 0.0:
                uu = 0.0
            elif uu > 1.0:
                uu = 1.0
            vv = v[p]
            if vv < 0.0:
                vv = 0.0
            elif vv > 1.0:
                vv = 1.0
        else:
            g = 0.0 + g_leak
            uu = 0.5
            vv = 0.5
        # ideal_channels
        if not g >= 1e-15:
            g = 1e-15 if g == g else g
        rx = pad[p, R_X]
        ry = pad[p, R_Y]
        rl = pad[p, R_LEAD]
        if touched:
            fx = uu + pad[p, A_X] * math.sin(np.pi * uu)
            fy = vv + pad[p, A_Y] * math.sin(np.pi * vv)
        else:  # the pad centre: sin(π/2) is exactly 1.0
            fx = uu + pad[p, A_X] * _SIN_HALF_PI
            fy = vv + pad[p, A_Y] * _SIN_HALF_PI
        rt = 1.0 / g
        r_xb = rl + rx * fx
        r_xt = rl + rx * (1.0 - fx)
        r_yb = rl + ry * fy
        r_yt = rl + ry * (1.0 - fy)
        raw[0] = (
            _ADC_SCALE
            * r_xb
            / (r_xb + r_xt)
            * r_in
            / (r_in + r_xb * r_xt / (r_xb + r_xt) + rt + r_yt)
        )
        raw[1] = (
            _ADC_SCALE
            * r_yb
            / (r_yb + r_yt)
            * r_in
            / (r_in + r_yb * r_yt / (r_yb + r_yt) + rt + r_xt)
        )
        total = r_yt + rt + r_xb
        raw[2] = _ADC_SCALE * r_xb / total
        raw[3] = _ADC_SCALE * (rt + r_xb) / total
        raw[4] = pad[p, IX0]
        raw[5] = pad[p, IY0]
        # electrode faults, in this order
        if open_x[p]:  # X+ disconnected: the X layer floats at X− (0 V); Z1 (at X+) → 0
            raw[0] = 0.0
            raw[2] = 0.0
            raw[4] = 0.0
        if open_y[p]:  # Y+ disconnected: no Y drive, no Z drive
            raw[1] = 0.0
            raw[2] = 0.0
            raw[3] = 0.0
            raw[5] = 0.0
        # electrodes shorted together: the layer sits at mid-supply, the current rises
        if short_x[p]:
            raw[0] = _ADC_SCALE / 2
            raw[4] = pad[p, I_SHORT]
        if short_y[p]:
            raw[1] = _ADC_SCALE / 2
            raw[5] = pad[p, I_SHORT]
        for c in range(6):
            r = raw[c]
            if noise:
                r = r + board[OFFSET_LSB] * math.sin(two_pi_t / off_period[p, c] + off_phase[p, c])
                r = r + noise_block[noise_row, p, c]
            count = np.rint(r)
            if count < 0.0:
                count = 0.0
            elif count > _ADC_MAX:
                count = _ADC_MAX
            sv = stuck_value[p, c]
            if sv == sv:  # not NaN: the channel is stuck
                count = sv
            if saturated[p, c]:
                count = _ADC_MAX
            last[p, c] = count
            if count == count:
                out[p, c] = np.uint16(count)
            else:
                out[p, c] = 0
                status = NAN_COUNT
    return status


def _warm_up() -> None:
    """Compile (or load from the cache) :func:`step` for the argument types
    :meth:`SimulatedSkin.step` passes, at import rather than at the first sample."""
    z = np.zeros(1)
    b = np.zeros(1, dtype=np.bool_)
    step(
        z,
        z.copy(),
        z.copy(),
        np.ones((1, 10)),
        np.ones(N_BOARD_CONSTS),
        np.zeros((1, 6)),
        np.ones((1, 6)),
        np.zeros(1),
        np.zeros(1),
        np.full((1, 6), np.nan),
        np.zeros((1, 6), dtype=np.bool_),
        b,
        b.copy(),
        b.copy(),
        b.copy(),
        np.zeros((1, 6)),
        np.zeros((1, 1, 6)),
        0,
        True,
        0.0,
        0.001,
        np.empty((1, 6), dtype=np.uint16),
    )


_warm_up()
