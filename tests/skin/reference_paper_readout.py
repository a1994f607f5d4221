"""Test oracle: the paper's swept read-out written out in numpy, vectorised over pads.

The readable twin of ``safetouch.skin.paper_readout_kernels`` (circuit and report in the
``safetouch.skin.paper_readout`` docstring): the node voltages of the Y layer's two
electrodes for each sweep level, the X+ terminal and the differential step, ADC offset
drift, noise and 12-bit rounding of every conversion, then the firmware's report (the
least-squares line of the current against the sweep, its null, the current split, the
slope). ``test_paper_readout.py`` compares the compiled model with it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE
from safetouch.skin.paper_readout import PaperSkin, SweepParameters
from safetouch.skin.simulated_skin import SimulatedSkin

FloatArray = npt.NDArray[np.float64]
R_T_MAX = 1.0e9
NO_CURRENT = 8.0


def fold(x: FloatArray, lo: float, hi: float) -> FloatArray:
    """``x`` reflected into [lo, hi] at its ends: a triangle wave of period 2(hi − lo)."""
    w = hi - lo
    t = np.mod(x - lo, 2 * w)
    return lo + np.where(t <= w, t, 2 * w - t)


def report(
    reads: FloatArray,
    levels: FloatArray,
    r_s: float,
    r_shunt: float,
    r_x: float,
    r_y: float,
    r_lead: float,
    zero: FloatArray | None = None,
) -> FloatArray:
    """(P, 6) channels from (P, 2K + 3) conversions (the firmware's report, unrounded),
    with the Y nodes' ADC offsets ``zero`` (P, 2) subtracted."""
    k = levels.shape[0]
    z = np.zeros((reads.shape[0], 2)) if zero is None else zero
    reads = np.array(reads, dtype=np.float64)
    reads[:, 0 : 2 * k : 2] -= z[:, :1]
    reads[:, 1 : 2 * k : 2] -= z[:, 1:]
    reads[:, 2 * k + 1] -= z[:, 0]
    reads[:, 2 * k + 2] -= z[:, 1]
    i_minus = (levels - reads[:, 0 : 2 * k : 2]) / r_s  # (P, K)
    i_plus = (levels - reads[:, 1 : 2 * k : 2]) / r_s
    i_tot = i_minus + i_plus
    ds = levels - levels.mean()
    m = (ds * (i_tot - i_tot.mean(axis=1, keepdims=True))).sum(axis=1) / (ds**2).sum()
    r_xtot = 2 * r_lead + r_x
    r_ytot = 2 * r_lead + r_y
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = np.where(m != 0, (levels.mean() - i_tot.mean(axis=1) / m) / ADC_SCALE, 0.5)
        sii = (i_tot**2).sum(axis=1)
        rho = np.where(sii > 0, (i_plus * i_tot).sum(axis=1) / sii, 0.5)
    xi = fold(xi, r_lead / r_xtot, 1 - r_lead / r_xtot)
    r_yb = fold(rho * (2 * r_s + r_ytot) - r_s, r_lead, r_ytot - r_lead)
    r_xb = xi * r_xtot
    r_xt = r_xtot - r_xb
    r_yt = r_ytot - r_yb
    a = r_s + r_yb
    b = r_s + r_yt
    with np.errstate(divide="ignore"):
        r_t = np.where(
            m > 1 / R_T_MAX,
            np.clip(1 / m - r_xb * r_xt / r_xtot - a * b / (a + b), 1.0, R_T_MAX),
            R_T_MAX,
        )
    total = r_yt + r_t + r_xb
    drop = ADC_SCALE - reads[:, 2 * k + 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        r_y_meas = np.maximum((reads[:, 2 * k + 2] - reads[:, 2 * k + 1]) * r_s / drop, 0.0)
        iy = np.where(drop < NO_CURRENT, 0.0, ADC_SCALE * r_s / (r_s + r_y_meas))
    return np.stack(
        [
            ADC_SCALE * xi,
            ADC_SCALE * r_yb / r_ytot,
            ADC_SCALE * r_xb / total,
            ADC_SCALE * (r_t + r_xb) / total,
            ADC_SCALE - reads[:, 2 * k],
            iy,
        ],
        axis=1,
    )


def auto_zero(reads: FloatArray, levels: FloatArray, r_s: float, zero: FloatArray) -> FloatArray:
    """The offsets after one frame: each idle pad's (sweep slope < 2e-6 S) follow
    ``z + (mean_k(N_k − s_k) − z)/64``; the others keep theirs."""
    k = levels.shape[0]
    i_tot = ((levels - reads[:, 0 : 2 * k : 2]) + (levels - reads[:, 1 : 2 * k : 2])) / r_s
    ds = levels - levels.mean()
    m = (ds * (i_tot - i_tot.mean(axis=1, keepdims=True))).sum(axis=1) / (ds**2).sum()
    idle = (
        np.stack([reads[:, 0 : 2 * k : 2], reads[:, 1 : 2 * k : 2]], axis=2) - levels[None, :, None]
    )
    target = idle.mean(axis=1)  # (P, 2)
    return np.where((m < 2e-6)[:, None], zero + (target - zero) / 64, zero)


def node_voltages(
    skin: SimulatedSkin,
    u: FloatArray,
    v: FloatArray,
    g: FloatArray,
    d_minus: float,
    d_plus: float,
    r_s: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(P,) noise-free N₋, N₊ and X+ voltages (counts) of every pad of ``skin`` (its part
    truth and electrode faults) for contact conductances ``g`` (S)."""
    pad, st, el = skin._pad, skin._s, skin.electrical
    rx = np.where(st.short_x, 0.0, pad.r_x)
    ry = np.where(st.short_y, 0.0, pad.r_y)
    rl = pad.r_lead
    fx = u + pad.a_x * np.sin(np.pi * u)
    fy = v + pad.a_y * np.sin(np.pi * v)
    g = np.maximum(g, 1e-15)
    r_xb = rl + rx * fx
    r_xt = rl + rx * (1 - fx)
    v_c = np.where(st.open_x, 0.0, ADC_SCALE * r_xb / (r_xb + r_xt))
    r_c = np.where(st.open_x, r_xb, r_xb * r_xt / (r_xb + r_xt))
    g_c = 1 / (1 / g + r_c)
    inv_a = 1 / (r_s + rl + ry * fy)
    inv_b = np.where(st.open_y, 0.0, 1 / (r_s + rl + ry * (1 - fy)))
    v_y = (d_minus * inv_a + d_plus * inv_b + v_c * g_c) / (inv_a + inv_b + g_c)
    n_minus = d_minus - r_s * (d_minus - v_y) * inv_a
    n_plus = d_plus - r_s * (d_plus - v_y) * inv_b
    r_x_tot = 2 * rl + rx
    x_plus = np.where(st.open_x, ADC_SCALE, ADC_SCALE * r_x_tot / (el.r_shunt + r_x_tot))
    return n_minus, n_plus, x_plus


def sample(
    skin: PaperSkin,
    u: FloatArray,
    v: FloatArray,
    g: FloatArray,
    noise: FloatArray | None,
    t: float,
    zero: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """One frame of ``skin`` for contact conductances ``g`` (S, leakage included, the
    pad centre where untouched is the caller's business): the conversions (P, 2K + 3) and
    the channels (P, 6) before stuck / saturated faults. ``noise`` (P, 2K + 3) LSB or
    None (then no offset drift either); ``zero`` (P, 2) the auto-zero offsets."""
    sw: SweepParameters = skin.sweep
    levels = sw.level_counts()
    r_s = sw.r_sense
    pins = [0, 1] * sw.levels + [2, 0, 1]
    volts = []
    for s in levels:
        n_m, n_p, _ = node_voltages(skin, u, v, g, s, s, r_s)
        volts += [n_m, n_p]
    n_m, n_p, x_plus = node_voltages(skin, u, v, g, 0.0, ADC_SCALE, r_s)
    volts += [x_plus, n_m, n_p]
    a = np.stack(volts, axis=1)
    if noise is not None:
        pad = skin._pad
        drift = skin.foam.offset_drift_lsb * np.sin(
            2 * np.pi * t / pad.offset_period[:, pins] + pad.offset_phase[:, pins]
        )
        a = a + drift + noise
    reads = np.clip(np.rint(a), 0, ADC_MAX)
    el = skin.electrical
    ch = report(reads, levels, r_s, el.r_shunt, el.r_x, el.r_y, el.r_lead, zero)
    return reads, np.clip(np.rint(ch), 0, ADC_MAX)
