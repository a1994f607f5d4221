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
time in per-call overhead on (k, P) arrays. Parameters come as the NamedTuples of
:mod:`safetouch.skin.touch` (:class:`~safetouch.skin.touch.TouchParams`,
:class:`~safetouch.skin.touch.TouchState`) and :mod:`safetouch.skin.calibration`
(:class:`~safetouch.skin.calibration.StackedCalibration`,
:class:`~safetouch.skin.calibration.FeatureParams`). The same feature and map helpers also
serve :func:`~safetouch.skin.calibration.raw_features` and
:func:`~safetouch.skin.calibration.eval_piecewise_linear` (:func:`features`,
:func:`piecewise_linear`). Loaded through :func:`safetouch.jit.kernels`.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np

from safetouch.errors import SkinError
from safetouch.jit import kernel, warm_up_hook
from safetouch.skin.calibration import FeatureParams, StackedCalibration
from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE, N_CHANNELS
from safetouch.skin.protocol import PAD_ADC_ERROR, PAD_OVERCURRENT
from safetouch.skin.readings import (
    FAULT_BOARD_ADC,
    FAULT_BOARD_OVERCURRENT,
    FAULT_SATURATED,
    FAULT_STUCK,
)
from safetouch.skin.touch import RAIL_BAND, TouchParams, TouchState


@kernel
def _max(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    return a if (a >= b or a != a) else b


@kernel
def _min(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    return a if (a <= b or a != a) else b


@kernel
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


@kernel
def _features(
    x: float, y: float, z1: float, z2: float, el: FeatureParams
) -> tuple[float, float, float]:
    """ξ, η and g of one pad's counts (``raw_features``: two fixed-point passes)."""
    rx_tot = 2 * el.r_lead + el.r_x
    ry_tot = 2 * el.r_lead + el.r_y
    r_in = el.r_in
    num = _max(ADC_SCALE - z2 + z1, 0.0)
    d = _max(z2 - z1, 1.0)
    xr = x / ADC_SCALE
    yr = y / ADC_SCALE
    g = num / (d * _max(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    for _ in range(2):
        r_t = 1.0 / _max(g, 1e-9)
        r_xb = _min(_max(xr, 0.0), 1.0) * rx_tot
        r_yb = _min(_max(yr, 0.0), 1.0) * ry_tot
        r_xt = rx_tot - r_xb
        r_yt = ry_tot - r_yb
        load_x = (r_in + r_xb * r_xt / rx_tot + r_t + r_yt) / r_in
        load_y = (r_in + r_yb * r_yt / ry_tot + r_t + r_xt) / r_in
        xr = x / ADC_SCALE * load_x
        yr = y / ADC_SCALE * load_y
        g = num / (d * _max(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    return xr, yr, g


@kernel
def features(
    ch: np.ndarray, el: FeatureParams, xi: np.ndarray, eta: np.ndarray, g: np.ndarray
) -> None:
    """Features of ``ch`` (N, 6) float64 counts into ``xi``, ``eta``, ``g`` (N,)."""
    for i in range(ch.shape[0]):
        xi[i], eta[i], g[i] = _features(ch[i, 0], ch[i, 1], ch[i, 2], ch[i, 3], el)


@kernel
def piecewise_linear(q: np.ndarray, kx: np.ndarray, ky: np.ndarray, out: np.ndarray) -> None:
    """``out[j, p]`` = map p of the stacked maps ``kx``, ``ky`` (P, K) at ``q[j, p]``."""
    for j in range(q.shape[0]):
        for p in range(q.shape[1]):
            out[j, p] = _pwl(q[j, p], kx, ky, p)


# ``decode_frames`` takes the NamedTuples' fields as plain arguments (``*cal, *params, *state``):
# numba unboxes a NamedTuple argument, or ``*args``, several times slower than the same
# arrays and numbers as named parameters, and this is the per-frame call


def pack_decode_args(
    cal: StackedCalibration, params: TouchParams, state: TouchState
) -> tuple[object, ...]:
    """The flat trailing arguments of :func:`decode` (``TouchDecoder`` builds the same
    tuple, caching the part before the state)."""
    return (*cal, *params, *state)


@kernel
def decode_frames(
    ch_f: np.ndarray,
    ch_i: np.ndarray,
    pad_status: np.ndarray,
    has_status: bool,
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
    cal_u_x: Any,
    cal_u_y: Any,
    cal_v_x: Any,
    cal_v_y: Any,
    cal_f_x: Any,
    cal_f_y: Any,
    cal_ix_nominal: Any,
    cal_iy_nominal: Any,
    p_press_n: Any,
    p_release_n: Any,
    p_noise_sigmas: Any,
    p_h: Any,
    p_alpha_branch: Any,
    p_press_frames: Any,
    p_release_frames: Any,
    p_release_holdoff: Any,
    p_freeze: Any,
    p_hysteresis_on: Any,
    p_confirm_frames: Any,
    p_stuck_frames: Any,
    p_clear_frames: Any,
    p_r_lead: Any,
    p_r_x: Any,
    p_r_y: Any,
    p_r_in: Any,
    s_baseline: Any,
    s_noise_g: Any,
    s_g_press: Any,
    s_touched: Any,
    s_fault: Any,
    s_g_sum: Any,
    s_g_sq: Any,
    s_gf: Any,
    s_xif: Any,
    s_etaf: Any,
    s_peak: Any,
    s_trough: Any,
    s_ys: Any,
    s_unloading: Any,
    s_above: Any,
    s_below: Any,
    s_since_release: Any,
    s_cond_count: Any,
    s_cond_code: Any,
    s_good: Any,
    s_prev: Any,
    s_run: Any,
) -> None:
    """The compiled loop of :func:`decode`, unchecked: the decoder's entry point
    (:func:`decode_entry`) calls it with arguments its boundary made right."""
    el = FeatureParams(p_r_lead, p_r_x, p_r_y, p_r_in)
    k = ch_f.shape[0]
    p_count = ch_f.shape[1]
    release_cap = p_release_n * 0.999
    h1 = 1.0 + p_h
    for j in range(k):
        ready_out[j] = j >= j0
    for p in range(p_count):
        ixn = cal_ix_nominal[p]
        iyn = cal_iy_nominal[p]
        baseline = s_baseline[p]
        gf = s_gf[p]
        xif = s_xif[p]
        etaf = s_etaf[p]
        peak = s_peak[p]
        trough = s_trough[p]
        ys = s_ys[p]
        touched = s_touched[p]
        unloading = s_unloading[p]
        above_n = s_above[p]
        below_n = s_below[p]
        since = s_since_release[p]
        cond_count = s_cond_count[p]
        cond_code = s_cond_code[p]
        fault = s_fault[p]
        good = s_good[p]
        g_press = s_g_press[p]
        part_sum = 0.0
        part_sq = 0.0
        b0 = baseline  # the force of the batch uses the baseline of its start
        for j in range(k):
            # -- features (raw_features) and the low-pass
            xr, yr, g = _features(
                np.float64(ch_f[j, p, 0]),
                np.float64(ch_f[j, p, 1]),
                np.float64(ch_f[j, p, 2]),
                np.float64(ch_f[j, p, 3]),
                el,
            )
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
            elif ix > 1.8 * ixn and ix < ADC_MAX:
                code = 3
            elif iy > 1.8 * iyn and iy < ADC_MAX:
                code = 4
            stuck_c = -1
            for c in range(N_CHANNELS):
                v = ch_i[j, p, c]
                # runs of identical values away from the rails (a stuck channel)
                if v == s_prev[p, c] and v > RAIL_BAND and v < ADC_MAX - RAIL_BAND:
                    s_run[p, c] += 1
                else:
                    s_run[p, c] = 1
                s_prev[p, c] = v
                if stuck_c < 0 and s_run[p, c] >= p_stuck_frames:
                    stuck_c = c
            if code == 0:
                for c in range(N_CHANNELS):
                    v = ch_i[j, p, c]
                    sat = v >= ADC_MAX
                    if c == 3:  # z2 sits at full scale whenever nobody touches
                        sat = sat and ch_i[j, p, 2] >= 40
                    elif c < 2:
                        sat = sat or v <= 0
                    if sat:
                        code = FAULT_SATURATED + c
                        break
            if code == 0 and stuck_c >= 0:
                code = FAULT_STUCK + stuck_c
            if code == 0 and has_status:
                ps = pad_status[j, p]
                if ps & PAD_OVERCURRENT:
                    code = FAULT_BOARD_OVERCURRENT
                elif ps & PAD_ADC_ERROR:
                    code = FAULT_BOARD_ADC
            # confirmation (stuck is already a s_run) and clearing
            if code != 0 and code == cond_code:
                cond_count += 1
            else:
                cond_count = 1 if code != 0 else 0
            cond_code = code
            instant = code >= FAULT_STUCK and code < FAULT_BOARD_OVERCURRENT
            if code != 0 and (cond_count >= p_confirm_frames or instant) and fault == 0:
                fault = code
            good = good + 1 if code == 0 else 0
            if good >= p_clear_frames:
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
                    g_sum = s_g_sum[p] + part_sum
                    g_sq = s_g_sq[p] + part_sq
                    s_g_sum[p] = g_sum
                    s_g_sq[p] = g_sq
                    if finish_start:
                        baseline = g_sum / n_start
                        noise = math.sqrt(_max(g_sq / n_start - baseline**2, 0.0))
                        s_noise_g[p] = noise
                        # inverse force map (N → g; the knot values increase strictly)
                        press_g = _pwl(p_press_n, cal_f_y, cal_f_x, p)
                        g_press = _max(press_g, p_noise_sigmas * noise)
                        b0 = baseline
                continue

            # -- force from the calibration (baseline of the batch start)
            g_rel = gf - b0
            fl = _max(_pwl(g_rel, cal_f_x, cal_f_y, p), 0.0)
            # noise floor: below the σ-based threshold the force counts as zero
            if not g_rel >= g_press:
                fl = _min(fl, release_cap)
            # -- hysteresis: loading/unloading branch on a slower low-pass
            force = fl
            if p_hysteresis_on:
                ys = ys + p_alpha_branch * (fl - ys) if touched else fl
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
            above = force >= p_press_n
            above_n = above_n + 1 if above else 0
            below_n = below_n + 1 if force < p_release_n else 0
            if above and above_n == 1 and not touched:  # a press begins: restart
                xif = xi
                etaf = eta
            else:
                xif = xif + alpha * (xi - xif)
                etaf = etaf + alpha * (eta - etaf)
            press = not touched and above_n >= p_press_frames
            release = touched and below_n >= p_release_frames
            touched = (touched or press) and not release and fault == 0
            since = 0 if touched else since + 1
            if not touched:
                peak = 0.0
            unloading = unloading and touched
            # -- drift compensation, frozen while touched and shortly after a release
            if p_freeze:
                if below_n > 0 and above_n == 0 and not touched and since > p_release_holdoff:
                    baseline = baseline + alpha_b * (gf - baseline)
            else:
                baseline = baseline + alpha_b * (gf - baseline)
            touched_out[j, p] = touched
            if touched:
                force_out[j, p] = force
                u_out[j, p] = _min(_max(_pwl(xif, cal_u_x, cal_u_y, p), 0.0), 1.0)
                v_out[j, p] = _min(_max(_pwl(etaf, cal_v_x, cal_v_y, p), 0.0), 1.0)
            else:
                force_out[j, p] = 0.0
                u_out[j, p] = 0.0
                v_out[j, p] = 0.0
        s_baseline[p] = baseline
        s_g_press[p] = g_press
        s_gf[p] = gf
        s_xif[p] = xif
        s_etaf[p] = etaf
        s_peak[p] = peak
        s_trough[p] = trough
        s_ys[p] = ys
        s_touched[p] = touched
        s_unloading[p] = unloading
        s_above[p] = above_n
        s_below[p] = below_n
        s_since_release[p] = since
        s_cond_count[p] = cond_count
        s_cond_code[p] = cond_code
        s_fault[p] = fault
        s_good[p] = good


def decode(*args: Any) -> None:
    """Decode k frames of P pads; the arrays of the state are updated in place.

    The calibration, parameters and state come as their NamedTuples' fields, flattened
    into plain arguments in order (:func:`pack_decode_args`).

    Args:
        ch_f: (k, P, 6) float64 channels as read for the features.
        ch_i: (k, P, 6) int64, the same channels as integers for the fault checks.
        pad_status: (k, P) uint8 board pad status, read if ``has_status``.
        j0: frames at the start of the batch that belong to the start baseline.
        n_start: frames in the start baseline after this batch's share.
        finish_start: the start baseline completes with frame j0 − 1.
        first_frame: no frame was decoded before (the low-pass starts at the first g).
        alpha: position/feature low-pass coefficient; alpha_b: drift compensation.
        touched_out … fault_out: (k, P) outputs; ready_out: (k,) False for the frames
            of the start baseline.
        cal_*: the stacked calibration maps (P, K) and nominal drive currents (P,)
            (:class:`~safetouch.skin.calibration.StackedCalibration`).
        p_*: thresholds and constants (:class:`~safetouch.skin.touch.TouchParams`).
        s_*: the decoder's per-pad state (:class:`~safetouch.skin.touch.TouchState`).

    Raises:
        SkinError: arguments the loop would read or write out of bounds — channels,
            status, outputs, calibration or state of other shapes than (k, P, 6), (k, P),
            (k,) and P pads — or ``j0``/``n_start`` outside ``0 ≤ j0 ≤ n_start`` (and
            ``n_start ≥ 1`` where the start baseline completes).
    """
    _check_decode(args)
    decode_frames(*args)


def _shape_kind(name: str) -> str | None:
    """The shape an argument of :func:`decode_frames` named ``name`` must have: "kp"
    (k, P), "k" (k,), "p" (P,), "p6" (P, 6), "map" (P, K ≥ 2; a map's y as its x), or
    None (a scalar or a parameter)."""
    if name == "ready_out":
        return "k"
    if name.endswith("_out"):
        return "kp"
    if name.startswith("cal_"):
        return "map" if name[-2:] in ("_x", "_y") else "p"
    if name.startswith("s_"):
        return "p6" if name in ("s_prev", "s_run") else "p"
    return None


_DECODE_PARAMS = tuple(inspect.signature(decode_frames.py_func).parameters)
_DECODE_SHAPES = tuple(
    (i, name, kind) for i, name in enumerate(_DECODE_PARAMS) if (kind := _shape_kind(name))
)
"""(argument index, name, shape kind) of every array :func:`decode` takes, in order (from
the loop's own parameter names: no offsets to keep in step with its signature)."""
_N_ARGS = len(_DECODE_PARAMS)


def _check_decode(args: tuple[Any, ...]) -> None:
    """What :func:`decode` checks before the loop (~20 µs; the decoder's own path calls
    :func:`decode_frames` through its entry point and never pays it)."""
    if len(args) != _N_ARGS:
        raise SkinError(f"decode: {len(args)} arguments, expected {_N_ARGS}")
    ch_f, ch_i, status, has_status, j0, n_start, finish = args[:7]
    shape = getattr(ch_f, "shape", None)
    if shape is None or len(shape) != 3 or shape[2] != N_CHANNELS or ch_i.shape != shape:
        raise SkinError(
            f"decode: ch_f {np.shape(ch_f)}, ch_i {np.shape(ch_i)}: expected both "
            f"(k, P, {N_CHANNELS})"
        )
    k, p = shape[0], shape[1]
    if has_status and getattr(status, "shape", None) != (k, p):
        raise SkinError(f"decode: pad_status has shape {np.shape(status)}, expected {(k, p)}")
    wants = {"kp": (k, p), "k": (k,), "p": (p,), "p6": (p, N_CHANNELS)}
    x_shape: tuple[int, ...] = ()
    for i, name, kind in _DECODE_SHAPES:
        got = getattr(args[i], "shape", None)
        if kind == "map":  # an x (P, K ≥ 2), then its y of the same shape
            if name.endswith("_x"):
                x_shape = got if got is not None and len(got) == 2 and got[1] >= 2 else (p, 2)
            want = (p, x_shape[1])
        else:
            want = wants[kind]
        if got != want:
            raise SkinError(
                f"decode: {name} has shape {np.shape(args[i])}, expected {want} (k = {k}, P = {p})"
            )
    if not (0 <= j0 <= n_start and (n_start >= 1 or not finish)):
        raise SkinError(
            f"decode: j0 = {j0}, n_start = {n_start}: expected 0 ≤ j0 ≤ n_start"
            + (" and n_start ≥ 1 (the start baseline completes)" if finish else "")
        )


def decode_entry(packed: tuple[object, ...], state: tuple[np.ndarray, ...]) -> Any:
    """The compiled entry point of :func:`decode_frames` for a decoder's argument types
    (``jit.entry_point``: numba's dispatch of its 63 arguments costs more than decoding
    a frame): ``packed`` its calibration and parameters (``*cal, *params``), ``state``
    its :class:`~safetouch.skin.touch.TouchState`. Built on a copy of the state, so
    building it decodes nothing."""
    from safetouch.jit import entry_point

    p = state[0].shape[0]
    ch = np.zeros((1, p, N_CHANNELS))
    out = np.empty((1, p))
    flags = np.empty((1, p), dtype=np.bool_)
    codes = np.empty((1, p), dtype=np.int64)
    no_status = np.zeros((1, 1), dtype=np.uint8)
    head = (ch, ch.astype(np.int64), no_status, False, 0, 0, False, True, 0.5, 0.5)
    outs = (flags, out, out.copy(), out.copy(), codes, np.empty(1, dtype=np.bool_))
    scratch = tuple(np.array(a) for a in state)
    return entry_point(decode_frames, *head, *outs, *packed, *scratch)


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) the kernels for the argument types the public code
    passes: :func:`decode` (float64 and int64 counts, uint8 status; ``TouchDecoder``
    converts board frames, so one variant serves both), :func:`features` and
    :func:`piecewise_linear` (float64)."""
    from safetouch.skin.pad_model import ElectricalParameters
    from safetouch.skin.touch import TouchConfig, new_touch_state, touch_params

    m = np.array([[0.0, 1.0]])
    cal = StackedCalibration(m, m, m, m, m, m, np.ones(1), np.ones(1))
    params = touch_params(TouchConfig(), ElectricalParameters(), 0.1, 0.5)
    out = np.empty((1, 1))
    decode(
        np.zeros((1, 1, N_CHANNELS)),
        np.zeros((1, 1, N_CHANNELS), dtype=np.int64),
        np.zeros((1, 1), dtype=np.uint8),
        True,
        0,
        0,
        False,
        True,
        0.5,
        0.5,
        np.empty((1, 1), dtype=np.bool_),
        out,
        out.copy(),
        out.copy(),
        np.empty((1, 1), dtype=np.int64),
        np.empty(1, dtype=np.bool_),
        *pack_decode_args(cal, params, new_touch_state(np.zeros(1))),
    )
    f = np.zeros(1)
    el = FeatureParams(params.r_lead, params.r_x, params.r_y, params.r_in)
    features(np.zeros((1, N_CHANNELS)), el, f, f.copy(), f.copy())
    piecewise_linear(np.zeros((1, 1)), m, m, np.empty((1, 1)))
