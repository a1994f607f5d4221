"""Compiled (numba) touch decoding: :meth:`TouchDecoder.update_batch` as loops over pads.

Every state of the decoder is per pad, so the kernel runs pad after pad and, for each,
frame after frame: features (:func:`~safetouch.skin.calibration.raw_features`), the
low-pass, the start baseline, the force map with the batch-start baseline, hysteresis
branch tracking, debounce, position filter, drift compensation, plausibility checks and
fault confirmation. The arithmetic is the numpy formulation's, term for term in the same
order (``tests/skin/reference_touch.py`` keeps that formulation as the oracle); only
``exp`` of the filter constants stays on the Python side. NaN propagates as in numpy
(``np.maximum``/``np.minimum`` semantics, comparisons false).

The pad-major loop keeps the state of one pad in registers; the numpy version spent its
time in per-call overhead on (k, P) arrays. Imported on first use; ``cache=True``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# float parameters (TouchDecoder._params_f)
(
    PRESS_N,
    RELEASE_N,
    NOISE_SIGMAS,
    H,
    ALPHA_BRANCH,
    R_LEAD,
    R_X,
    R_Y,
    R_IN,
) = range(9)
N_PARAMS_F = 9
# int parameters (TouchDecoder._params_i)
(
    PRESS_FRAMES,
    RELEASE_FRAMES,
    RELEASE_HOLDOFF,
    FREEZE,
    HYSTERESIS_ON,
    CONFIRM_FRAMES,
    STUCK_FRAMES,
    CLEAR_FRAMES,
) = range(8)
N_PARAMS_I = 8
# rows of the other float state (P columns each)
G_SUM, G_SQ, GF, XIF, ETAF, PEAK, TROUGH, YS = range(8)
N_STATE_F = 8
# rows of the other int state
UNLOADING, ABOVE, BELOW, SINCE_RELEASE, COND_COUNT, COND_CODE, GOOD = range(7)
N_STATE_I = 7

_SAT0 = 5
_STUCK0 = 11
_BOARD_OC = 17
_BOARD_ADC = 18
_RAIL_BAND = 12
_ADC_MAX = 4095
_ADC_SCALE = 4096.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _max(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    return a if (a >= b or a != a) else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _min(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    return a if (a <= b or a != a) else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pwl(q: float, kx: np.ndarray, ky: np.ndarray, p: int) -> float:
    """Map ``p`` of stacked piecewise-linear maps at ``q`` (``eval_piecewise_linear``)."""
    k = kx.shape[1]
    seg = 0
    for m in range(1, k - 1):
        if q >= kx[p, m]:
            seg += 1
    x0 = kx[p, seg]
    x1 = kx[p, seg + 1]
    y0 = ky[p, seg]
    y1 = ky[p, seg + 1]
    return y0 + (q - x0) * (y1 - y0) / (x1 - x0)


@njit(cache=True, nogil=True, error_model="numpy")
def decode(
    ch_f: np.ndarray,
    ch_i: np.ndarray,
    pad_status: np.ndarray,
    has_status: bool,
    u_map: np.ndarray,
    v_map: np.ndarray,
    f_map: np.ndarray,
    nominal: np.ndarray,
    params_f: np.ndarray,
    params_i: np.ndarray,
    baseline_arr: np.ndarray,
    noise_g: np.ndarray,
    g_press_arr: np.ndarray,
    touched_arr: np.ndarray,
    fault_arr: np.ndarray,
    sf: np.ndarray,
    si: np.ndarray,
    prev: np.ndarray,
    run: np.ndarray,
    j0: int,
    n_start: int,
    finish_start: bool,
    first_frame: bool,
    alpha: float,
    alpha_b: float,
    touched_out: np.ndarray,
    u_out: np.ndarray,
    v_out: np.ndarray,
    force_out: np.ndarray,
    fault_out: np.ndarray,
    ready_out: np.ndarray,
) -> None:
    """Decode k frames of P pads; the state arrays are updated in place.

    Args:
        ch_f: (k, P, 6) channels as read for the features (any numeric dtype).
        ch_i: (k, P, 6) the same channels as integers for the fault checks.
        pad_status: (k, P) uint8 board pad status, read if ``has_status``.
        u_map, v_map, f_map: (2, P, K) knots x and y of the stacked calibration maps.
        nominal: (2, P) untouched drive currents ix, iy.
        params_f, params_i: thresholds and constants (index names above).
        baseline_arr, noise_g, g_press_arr: (P,) float state; touched_arr (P,) bool and
            fault_arr (P,) int64: the decoder's state of the same names.
        sf: (N_STATE_F, P) other float state; si: (N_STATE_I, P) other int state;
            prev, run: (P, 6) the last channel values and their run lengths.
        j0: frames at the start of the batch that belong to the start baseline.
        n_start: frames in the start baseline after this batch's share.
        finish_start: the start baseline completes with frame j0 − 1.
        first_frame: no frame was decoded before (the low-pass starts at the first g).
        alpha: position/feature low-pass coefficient; alpha_b: drift compensation.
        touched_out … fault_out: (k, P) outputs; ready_out: (k,) False for the frames
            of the start baseline.
    """
    u_x = u_map[0]
    u_y = u_map[1]
    v_x = v_map[0]
    v_y = v_map[1]
    f_x = f_map[0]
    f_y = f_map[1]
    k = ch_f.shape[0]
    p_count = ch_f.shape[1]
    press_n = params_f[PRESS_N]
    release_n = params_f[RELEASE_N]
    release_cap = release_n * 0.999
    h = params_f[H]
    h1 = 1.0 + h
    a_branch = params_f[ALPHA_BRANCH]
    r_lead = params_f[R_LEAD]
    r_in = params_f[R_IN]
    rx_tot = 2 * r_lead + params_f[R_X]
    ry_tot = 2 * r_lead + params_f[R_Y]
    press_frames = params_i[PRESS_FRAMES]
    release_frames = params_i[RELEASE_FRAMES]
    holdoff = params_i[RELEASE_HOLDOFF]
    freeze = params_i[FREEZE] != 0
    hyst_on = params_i[HYSTERESIS_ON] != 0
    confirm = params_i[CONFIRM_FRAMES]
    stuck_frames = params_i[STUCK_FRAMES]
    clear = params_i[CLEAR_FRAMES]
    for j in range(k):
        ready_out[j] = j >= j0
    for p in range(p_count):
        ixn = nominal[0, p]
        iyn = nominal[1, p]
        baseline = baseline_arr[p]
        gf = sf[GF, p]
        xif = sf[XIF, p]
        etaf = sf[ETAF, p]
        peak = sf[PEAK, p]
        trough = sf[TROUGH, p]
        ys = sf[YS, p]
        touched = touched_arr[p]
        unloading = si[UNLOADING, p] != 0
        above_n = si[ABOVE, p]
        below_n = si[BELOW, p]
        since = si[SINCE_RELEASE, p]
        cond_count = si[COND_COUNT, p]
        cond_code = si[COND_CODE, p]
        fault = fault_arr[p]
        good = si[GOOD, p]
        g_press = g_press_arr[p]
        part_sum = 0.0
        part_sq = 0.0
        b0 = baseline  # the force of the batch uses the baseline of its start
        for j in range(k):
            # -- features (raw_features) and the low-pass
            x = np.float64(ch_f[j, p, 0])
            y = np.float64(ch_f[j, p, 1])
            z1 = np.float64(ch_f[j, p, 2])
            z2 = np.float64(ch_f[j, p, 3])
            num = _max(_ADC_SCALE - z2 + z1, 0.0)
            d = _max(z2 - z1, 1.0)
            xr = x / _ADC_SCALE
            yr = y / _ADC_SCALE
            g = num / (d * _max(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
            for _ in range(2):
                r_t = 1.0 / _max(g, 1e-9)
                r_xb = _min(_max(xr, 0.0), 1.0) * rx_tot
                r_yb = _min(_max(yr, 0.0), 1.0) * ry_tot
                r_xt = rx_tot - r_xb
                r_yt = ry_tot - r_yb
                load_x = (r_in + r_xb * r_xt / rx_tot + r_t + r_yt) / r_in
                load_y = (r_in + r_yb * r_yt / ry_tot + r_t + r_xt) / r_in
                xr = x / _ADC_SCALE * load_x
                yr = y / _ADC_SCALE * load_y
                g = num / (d * _max(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
            if j == 0 and first_frame:
                gf = g
            gf = gf + alpha * (g - gf)

            # -- plausibility checks → condition code (first match wins)
            ix = ch_i[j, p, 4]
            iy = ch_i[j, p, 5]
            code = 0
            if ix < 0.1 * ixn:
                code = 1
            elif iy < 0.1 * iyn:
                code = 2
            elif ix > 1.8 * ixn and ix < _ADC_MAX:
                code = 3
            elif iy > 1.8 * iyn and iy < _ADC_MAX:
                code = 4
            stuck_c = -1
            for c in range(6):
                v = ch_i[j, p, c]
                # runs of identical values away from the rails (a stuck channel)
                if v == prev[p, c] and v > _RAIL_BAND and v < _ADC_MAX - _RAIL_BAND:
                    run[p, c] += 1
                else:
                    run[p, c] = 1
                prev[p, c] = v
                if stuck_c < 0 and run[p, c] >= stuck_frames:
                    stuck_c = c
            if code == 0:
                for c in range(6):
                    v = ch_i[j, p, c]
                    sat = v >= _ADC_MAX
                    if c == 3:  # z2 sits at full scale whenever nobody touches
                        sat = sat and ch_i[j, p, 2] >= 40
                    elif c < 2:
                        sat = sat or v <= 0
                    if sat:
                        code = _SAT0 + c
                        break
            if code == 0 and stuck_c >= 0:
                code = _STUCK0 + stuck_c
            if code == 0 and has_status:
                ps = pad_status[j, p]
                if ps & 1:
                    code = _BOARD_OC
                elif ps & 2:
                    code = _BOARD_ADC
            # confirmation (stuck is already a run) and clearing
            if code != 0 and code == cond_code:
                cond_count += 1
            else:
                cond_count = 1 if code != 0 else 0
            cond_code = code
            instant = code >= _STUCK0 and code < _BOARD_OC
            if code != 0 and (cond_count >= confirm or instant) and fault == 0:
                fault = code
            good = good + 1 if code == 0 else 0
            if good >= clear:
                fault = 0
            fault_out[j, p] = fault

            # -- the start baseline
            if j < j0:
                part_sum += g
                part_sq += g**2
                touched_out[j, p] = False
                u_out[j, p] = 0.0
                v_out[j, p] = 0.0
                force_out[j, p] = 0.0
                if j == j0 - 1:
                    g_sum = sf[G_SUM, p] + part_sum
                    g_sq = sf[G_SQ, p] + part_sq
                    sf[G_SUM, p] = g_sum
                    sf[G_SQ, p] = g_sq
                    if finish_start:
                        baseline = g_sum / n_start
                        noise = math.sqrt(_max(g_sq / n_start - baseline**2, 0.0))
                        noise_g[p] = noise
                        # inverse force map (N → g; the knot values increase strictly)
                        press_g = _pwl(press_n, f_y, f_x, p)
                        g_press = _max(press_g, params_f[NOISE_SIGMAS] * noise)
                        b0 = baseline
                continue

            # -- force from the calibration (baseline of the batch start)
            g_rel = gf - b0
            fl = _max(_pwl(g_rel, f_x, f_y, p), 0.0)
            # noise floor: below the σ-based threshold the force counts as zero
            if not g_rel >= g_press:
                fl = _min(fl, release_cap)
            # -- hysteresis: loading/unloading branch on a slower low-pass
            force = fl
            if hyst_on:
                ys = ys + a_branch * (fl - ys) if touched else fl
                margin = 0.05 * ys + 0.1
                load = not unloading
                if load:
                    peak = _max(peak, ys)
                to_unload = load and ys < peak - margin
                trough = ys if to_unload else _min(trough, ys)
                to_load = unloading and ys > trough + margin
                unloading = (unloading or to_unload) and not to_load
                if to_load:
                    peak = ys
                if unloading:
                    force = fl / h1
            # -- debounce, press/release, the position filter
            xi = xr
            eta = yr
            above = force >= press_n
            above_n = above_n + 1 if above else 0
            below_n = below_n + 1 if force < release_n else 0
            if above and above_n == 1 and not touched:  # a press begins: restart
                xif = xi
                etaf = eta
            else:
                xif = xif + alpha * (xi - xif)
                etaf = etaf + alpha * (eta - etaf)
            press = not touched and above_n >= press_frames
            release = touched and below_n >= release_frames
            touched = (touched or press) and not release and fault == 0
            since = 0 if touched else since + 1
            if not touched:
                peak = 0.0
            unloading = unloading and touched
            # -- drift compensation, frozen while touched and shortly after a release
            if freeze:
                if below_n > 0 and above_n == 0 and not touched and since > holdoff:
                    baseline = baseline + alpha_b * (gf - baseline)
            else:
                baseline = baseline + alpha_b * (gf - baseline)
            touched_out[j, p] = touched
            if touched:
                force_out[j, p] = force
                u_out[j, p] = _min(_max(_pwl(xif, u_x, u_y, p), 0.0), 1.0)
                v_out[j, p] = _min(_max(_pwl(etaf, v_x, v_y, p), 0.0), 1.0)
            else:
                force_out[j, p] = 0.0
                u_out[j, p] = 0.0
                v_out[j, p] = 0.0
        baseline_arr[p] = baseline
        g_press_arr[p] = g_press
        sf[GF, p] = gf
        sf[XIF, p] = xif
        sf[ETAF, p] = etaf
        sf[PEAK, p] = peak
        sf[TROUGH, p] = trough
        sf[YS, p] = ys
        touched_arr[p] = touched
        si[UNLOADING, p] = unloading
        si[ABOVE, p] = above_n
        si[BELOW, p] = below_n
        si[SINCE_RELEASE, p] = since
        si[COND_COUNT, p] = cond_count
        si[COND_CODE, p] = cond_code
        fault_arr[p] = fault
        si[GOOD, p] = good


def _warm_up() -> None:
    """Compile (or load from the cache) :func:`decode` for the argument types of frames
    from the board (uint16 counts, uint8 status), at import rather than at the first frame."""
    ch = np.zeros((1, 1, 6), dtype=np.uint16)
    m = np.array([[[0.0, 1.0]], [[0.0, 1.0]]])
    f = np.zeros(1)
    decode(
        ch,
        ch,
        np.zeros((1, 1), dtype=np.uint8),
        True,
        m,
        m.copy(),
        m.copy(),
        np.ones((2, 1)),
        np.ones(N_PARAMS_F),
        np.ones(N_PARAMS_I, dtype=np.int64),
        f,
        f.copy(),
        f.copy(),
        np.zeros(1, dtype=np.bool_),
        np.zeros(1, dtype=np.int64),
        np.zeros((N_STATE_F, 1)),
        np.zeros((N_STATE_I, 1), dtype=np.int64),
        np.zeros((1, 6), dtype=np.int64),
        np.zeros((1, 6), dtype=np.int64),
        0,
        0,
        False,
        True,
        0.5,
        0.5,
        np.empty((1, 1), dtype=np.bool_),
        np.empty((1, 1)),
        np.empty((1, 1)),
        np.empty((1, 1)),
        np.empty((1, 1), dtype=np.int64),
        np.empty(1, dtype=np.bool_),
    )


_warm_up()
