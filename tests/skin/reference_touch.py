"""Test oracle: the numpy ``TouchDecoder`` as it was before the compiled kernel.

A frozen copy of ``safetouch.skin.touch.TouchDecoder`` (and of ``raw_features`` /
``eval_piecewise_linear`` from ``calibration.py``) at commit 931ca4b, the vectorised
numpy implementation. It is independent of the code under test: only the unchanged
value types (``SkinCalibration``, ``TouchConfig``, ``PadBatch``, ``Frame``) and constants
are imported. ``test_touch_kernel.py`` checks the compiled decoder against it, and
``benchmarks/bench_skin.py`` times it. Do not "fix" or speed up this file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safetouch.errors import SkinError
from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE, N_CHANNELS, ElectricalParameters
from safetouch.skin.protocol import PAD_ADC_ERROR, PAD_OVERCURRENT, Frame
from safetouch.skin.readings import PadArrays, PadBatch, PadReading
from safetouch.skin.touch import TouchConfig

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_SAT0 = 5
_STUCK0 = 5 + N_CHANNELS
_BOARD_OC = 5 + 2 * N_CHANNELS
_BOARD_ADC = _BOARD_OC + 1
_RAIL_BAND = 12
_MAX_BATCH = 64
_BATCH_FIELDS = ("touched", "u", "v", "force", "fault", "ready")


def eval_piecewise_linear(q: FloatArray, knots_x: FloatArray, knots_y: FloatArray) -> FloatArray:
    """Evaluate piecewise-linear maps, one per row, with linear extrapolation.

    Args:
        q: (P,) or (k, P) query points (row p uses map p), or any shape when the
            knots are 1-D.
        knots_x: (K,) or (P, K) increasing knots.
        knots_y: same shape, values.

    Returns:
        Values, shaped like ``q``.
    """
    if knots_x.ndim == 1:
        seg = np.clip(np.searchsorted(knots_x, q, side="right") - 1, 0, knots_x.shape[0] - 2)
        x0, x1 = knots_x[seg], knots_x[seg + 1]
        y0, y1 = knots_y[seg], knots_y[seg + 1]
    else:
        seg = (q[..., None] >= knots_x[:, 1:-1]).sum(axis=-1)
        rows = np.arange(knots_x.shape[0])
        x0, x1 = knots_x[rows, seg], knots_x[rows, seg + 1]
        y0, y1 = knots_y[rows, seg], knots_y[rows, seg + 1]
    return y0 + (q - x0) * (y1 - y0) / (x1 - x0)


@dataclass(frozen=True, eq=False)
class Features:
    xi: FloatArray
    eta: FloatArray
    g: FloatArray


def raw_features(channels: npt.ArrayLike, electrical: ElectricalParameters) -> Features:
    """Position ratios and contact conductance from raw counts (pure, vectorised).

    ``r_xb = (x/4096)·(2·r_lead + r_x)``, ``r_yt = (1 − y/4096)·(2·r_lead + r_y)``,
    ``g = (4096 − z2 + z1) / ((z2 − z1)·(r_xb + r_yt))`` (= 1/r_t, TSC2046 Z1/Z2 scheme);
    the position ratios are corrected for the ADC load,
    ``ξ = (x/4096)·(R_in + r_xb‖r_xt + r_t + r_yt)/R_in`` (η alike), by two fixed-point
    passes (r_t needs ξ, η and they need r_t).

    Args:
        channels: (..., 6) raw counts (any numeric dtype; averages allowed).
        electrical: nominal electrical values.

    Returns:
        :class:`Features` with arrays of shape ``channels.shape[:-1]``.
    """
    ch = np.asarray(channels, dtype=np.float64)
    x, y, z1, z2 = ch[..., 0], ch[..., 1], ch[..., 2], ch[..., 3]
    el = electrical
    rx_tot = 2 * el.r_lead + el.r_x
    ry_tot = 2 * el.r_lead + el.r_y
    num = np.maximum(ADC_SCALE - z2 + z1, 0.0)
    d = np.maximum(z2 - z1, 1.0)
    xr = x / ADC_SCALE
    yr = y / ADC_SCALE
    g = num / (d * np.maximum(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    for _ in range(2):  # fixed point: the load correction needs r_t, r_t needs x and y
        r_t = 1.0 / np.maximum(g, 1e-9)
        r_xb = np.minimum(np.maximum(xr, 0.0), 1.0) * rx_tot
        r_yb = np.minimum(np.maximum(yr, 0.0), 1.0) * ry_tot
        r_xt = rx_tot - r_xb
        r_yt = ry_tot - r_yb
        load_x = (el.r_in + r_xb * r_xt / rx_tot + r_t + r_yt) / el.r_in
        load_y = (el.r_in + r_yb * r_yt / ry_tot + r_t + r_xt) / el.r_in
        xr = x / ADC_SCALE * load_x
        yr = y / ADC_SCALE * load_y
        g = num / (d * np.maximum(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    return Features(xi=xr, eta=yr, g=g)


class ReferenceTouchDecoder:
    """Stateful decoder of touches for one board (see the module docstring).

    Args:
        calibration: the board's calibration (its pad count is the board's).
        config: thresholds and time constants.
        rate_hz: nominal frame rate (Hz), used when frames carry no usable time step.
    """

    def __init__(
        self,
        calibration: SkinCalibration,
        config: TouchConfig | None = None,
        rate_hz: float = 1000.0,
    ) -> None:
        self.calibration = calibration
        self.config = config or TouchConfig()
        self.rate_hz = rate_hz
        self._cal = calibration.stacked()
        p = calibration.pad_count
        self.pad_count = p
        self._h = calibration.hysteresis
        self._n_start = 0
        self._g_sum = np.zeros(p)
        self._g_sq = np.zeros(p)
        self.baseline = np.array([pc.baseline_g for pc in calibration.pads], dtype=np.float64)
        self.noise_g = np.zeros(p)
        self._g_press = np.zeros(p)  # g − g₀ at the press threshold
        self._gf = np.zeros(p)
        self._xif = np.zeros(p)
        self._etaf = np.zeros(p)
        self.touched = np.zeros(p, dtype=bool)
        self._above = np.zeros(p, dtype=np.int64)
        self._below = np.zeros(p, dtype=np.int64)
        self._since_release = np.full(p, 10**9, dtype=np.int64)
        self._peak = np.zeros(p)
        self._trough = np.zeros(p)
        self._unloading = np.zeros(p, dtype=bool)
        self._ys = np.zeros(p)
        self._alpha_branch = 1.0 - np.exp(-1.0 / (rate_hz * self.config.branch_tau))
        self._prev = np.full((p, N_CHANNELS), -1, dtype=np.int64)
        self._run = np.zeros((p, N_CHANNELS), dtype=np.int64)
        self._cond_count = np.zeros(p, dtype=np.int64)
        self._cond_code = np.zeros(p, dtype=np.int64)
        self.fault = np.zeros(p, dtype=np.int64)
        self._good = np.zeros(p, dtype=np.int64)
        self._last_stamp: int | None = None
        self.frames = 0

    @property
    def ready(self) -> bool:
        """True once the start baseline has been measured."""
        return self._n_start >= self.config.baseline_frames

    def update(self, frame: Frame) -> list[PadReading]:
        """Decode one frame; one :class:`PadReading` per pad."""
        return self.update_frame(frame).readings()

    def update_frame(self, frame: Frame) -> PadArrays:
        """Decode one frame into :class:`PadArrays` (the time step comes from the stamps)."""
        dt = 1.0 / self.rate_hz
        if self._last_stamp is not None:
            step_us = (frame.stamp_us - self._last_stamp) % (1 << 32)
            if 0 < step_us < 1_000_000:
                dt = step_us * 1e-6
        self._last_stamp = frame.stamp_us
        return self.update_arrays(frame.channels, frame.pad_status, dt)

    def update_frames(self, frames: Sequence[Frame]) -> PadBatch:
        """Decode consecutive frames in batches of ≤ 64 (see :meth:`update_batch`).

        The time step is the mean stamp difference (µs, wrap-safe); 1/rate_hz for one
        frame without a previous stamp.
        """
        if not frames:
            raise SkinError("update_frames: no frames")
        if len(frames) > _MAX_BATCH:
            parts = [
                self.update_frames(frames[i : i + _MAX_BATCH])
                for i in range(0, len(frames), _MAX_BATCH)
            ]
            return PadBatch(
                *(np.concatenate([getattr(b, f) for b in parts]) for f in _BATCH_FIELDS)
            )
        stamps = np.array([f.stamp_us for f in frames], dtype=np.int64)
        if self._last_stamp is not None:
            stamps = np.concatenate([[self._last_stamp], stamps])
        self._last_stamp = frames[-1].stamp_us
        dt = 1.0 / self.rate_hz
        if stamps.shape[0] > 1:
            steps = np.diff(stamps) % (1 << 32)
            mean = float(steps.mean())
            if 0 < mean < 1_000_000:
                dt = mean * 1e-6
        channels = np.stack([f.channels for f in frames])
        status = np.stack([f.pad_status for f in frames])
        return self.update_batch(channels, status, dt)

    def update_arrays(
        self,
        channels: npt.ArrayLike,
        pad_status: npt.ArrayLike | None = None,
        dt: float | None = None,
    ) -> PadArrays:
        """Decode one frame given as arrays.

        Args:
            channels: (P, 6) raw counts.
            pad_status: (P,) board pad status bits, or None.
            dt: time since the previous frame (s); 1/rate_hz if None.

        Returns:
            The readings of the P pads.
        """
        ch = np.asarray(channels)
        p = self.pad_count
        if ch.shape != (p, N_CHANNELS):
            raise SkinError(f"channels: expected shape ({p}, {N_CHANNELS}), got {ch.shape}")
        ps = None if pad_status is None else np.asarray(pad_status)[None]
        b = self.update_batch(ch[None], ps, dt)
        return PadArrays(b.touched[0], b.u[0], b.v[0], b.force[0], b.fault[0], bool(b.ready[0]))

    def update_batch(
        self,
        channels: npt.ArrayLike,
        pad_status: npt.ArrayLike | None = None,
        dt: float | None = None,
    ) -> PadBatch:
        """Decode k consecutive frames at once (the same state machine, fewer array calls).

        Features, force maps and fault conditions are evaluated for all k frames together;
        only the per-frame state machine (filters, debounce, hysteresis branch) loops.
        Within one batch the force uses the baseline of the batch start (it moves by
        less than k·dt/drift_tau); use batches of a few tens of frames at most.

        Args:
            channels: (k, P, 6) raw counts, oldest first.
            pad_status: (k, P) board pad status bits, or None.
            dt: time between frames (s); 1/rate_hz if None.

        Returns:
            The readings, arrays of shape (k, P).
        """
        ch = np.asarray(channels)
        p = self.pad_count
        if ch.ndim != 3 or ch.shape[1:] != (p, N_CHANNELS):
            raise SkinError(f"channels: expected shape (k, {p}, {N_CHANNELS}), got {ch.shape}")
        k = ch.shape[0]
        cfg = self.config
        cal = self._cal
        step = 1.0 / self.rate_hz if dt is None else float(dt)
        feats = raw_features(ch, self.calibration.electrical)
        alpha = 1.0 - np.exp(-step / cfg.filter_tau) if cfg.filter_tau > 0 else 1.0
        gf = np.empty((k, p))
        prev = feats.g[0] if self.frames == 0 else self._gf
        for j in range(k):
            prev = prev + alpha * (feats.g[j] - prev)
            gf[j] = prev
        self._gf = prev.copy()
        self.frames += k
        fault = self._check_faults(ch, pad_status)

        touched_out = np.zeros((k, p), dtype=bool)
        force_out = np.zeros((k, p))
        xif = np.zeros((k, p))
        etaf = np.zeros((k, p))
        ready = np.ones(k, dtype=bool)
        j0 = 0
        if not self.ready:
            j0 = min(cfg.baseline_frames - self._n_start, k)
            self._n_start += j0
            self._g_sum += feats.g[:j0].sum(axis=0)
            self._g_sq += (feats.g[:j0] ** 2).sum(axis=0)
            ready[:j0] = False
            if self.ready:
                n = self._n_start
                self.baseline = self._g_sum / n
                self.noise_g = np.sqrt(np.maximum(self._g_sq / n - self.baseline**2, 0.0))
                # inverse force map (N → g; the knot values increase strictly)
                press_g = eval_piecewise_linear(np.full(p, cfg.press_n), cal.f_y, cal.f_x)
                self._g_press = np.maximum(press_g, cfg.noise_sigmas * self.noise_g)
        if j0 < k:
            g_rel = gf[j0:] - self.baseline
            force_load = np.maximum(eval_piecewise_linear(g_rel, cal.f_x, cal.f_y), 0.0)
            # noise floor: below the σ-based threshold the force counts as zero
            force_load = np.where(
                g_rel >= self._g_press, force_load, np.minimum(force_load, cfg.release_n * 0.999)
            )
            alpha_b = 1.0 - np.exp(-step / cfg.drift_tau)
            if not self.touched.any() and not (force_load >= cfg.press_n).any():
                # nobody touches and nobody can press within this batch: the state
                # machine reduces to counters and the baseline (the common, idle case)
                self._quiet(force_load, gf[j0:], alpha_b)
                j0 = k
            for j in range(j0, k):
                force = self._hysteresis(force_load[j - j0])
                touched = self._step_state(force, feats.xi[j], feats.eta[j], fault[j], alpha)
                # drift compensation, frozen while touched and shortly after a release
                if cfg.freeze_baseline_when_touched:
                    adapt = (
                        (self._below > 0)
                        & (self._above == 0)
                        & ~touched
                        & (self._since_release > cfg.release_holdoff)
                    )
                    self.baseline = np.where(
                        adapt, self.baseline + alpha_b * (gf[j] - self.baseline), self.baseline
                    )
                else:
                    self.baseline = self.baseline + alpha_b * (gf[j] - self.baseline)
                touched_out[j] = touched
                force_out[j] = np.where(touched, force, 0.0)
                xif[j] = self._xif
                etaf[j] = self._etaf
        if touched_out.any():
            u = np.minimum(np.maximum(eval_piecewise_linear(xif, cal.u_x, cal.u_y), 0.0), 1.0)
            v = np.minimum(np.maximum(eval_piecewise_linear(etaf, cal.v_x, cal.v_y), 0.0), 1.0)
            u[~touched_out] = 0.0
            v[~touched_out] = 0.0
        else:
            u = np.zeros((k, p))
            v = np.zeros((k, p))
        return PadBatch(touched_out, u, v, force_out, fault, ready)

    def _quiet(self, force: FloatArray, gf: FloatArray, alpha_b: float) -> None:
        """Advance the state over k frames in which no pad is or becomes touched.

        Equivalent to k steps of :meth:`_hysteresis` and :meth:`_step_state` with every
        force below ``press_n`` and no pad touched: (k, P) ``force`` and filtered ``gf``.
        """
        cfg = self.config
        k = force.shape[0]
        below = force < cfg.release_n
        idx = np.arange(k)[:, None]
        last_not_below = np.where(below, -1, idx).max(axis=0)
        self._below = np.where(last_not_below >= 0, k - 1 - last_not_below, self._below + k)
        since = self._since_release + idx + 1
        if cfg.freeze_baseline_when_touched:
            adapt = below & (since > cfg.release_holdoff)
            b = self.baseline
            for j in range(k):
                b = np.where(adapt[j], b + alpha_b * (gf[j] - b), b)
            self.baseline = b
        else:
            b = self.baseline
            for j in range(k):
                b = b + alpha_b * (gf[j] - b)
            self.baseline = b
        self._since_release = since[-1]
        self._above = np.zeros_like(self._above)
        self._ys = force[-1].copy()
        self._peak = np.zeros_like(self._peak)
        self._unloading = np.zeros_like(self._unloading)

    def _step_state(
        self,
        force: FloatArray,
        xi: FloatArray,
        eta: FloatArray,
        fault: npt.NDArray[np.int64],
        alpha: float,
    ) -> BoolArray:
        """One frame of debounce, press/release and the position filter; returns touched."""
        cfg = self.config
        above = force >= cfg.press_n
        self._above = np.where(above, self._above + 1, 0)
        self._below = np.where(force < cfg.release_n, self._below + 1, 0)
        # restart the position filter when a press begins
        start = above & (self._above == 1) & ~self.touched
        self._xif = np.where(start, xi, self._xif + alpha * (xi - self._xif))
        self._etaf = np.where(start, eta, self._etaf + alpha * (eta - self._etaf))
        press = ~self.touched & (self._above >= cfg.press_frames)
        release = self.touched & (self._below >= cfg.release_frames)
        touched = (self.touched | press) & ~release & (fault == 0)
        self._since_release = np.where(touched, 0, self._since_release + 1)
        self.touched = touched
        self._peak = np.where(touched, self._peak, 0.0)
        self._unloading &= touched
        return touched

    def _hysteresis(self, y: FloatArray) -> FloatArray:
        """Loading/unloading branch tracking; returns the compensated force (N)."""
        if not self.config.compensate_hysteresis or self._h <= 0:
            return y
        # branch logic on a slower low-pass so that noise does not flip the branch
        ys = np.where(self.touched, self._ys + self._alpha_branch * (y - self._ys), y)
        self._ys = ys
        margin = 0.05 * ys + 0.1
        load = ~self._unloading
        self._peak = np.where(load, np.maximum(self._peak, ys), self._peak)
        to_unload = load & (ys < self._peak - margin)
        self._trough = np.where(to_unload, ys, np.minimum(self._trough, ys))
        to_load = self._unloading & (ys > self._trough + margin)
        self._unloading = (self._unloading | to_unload) & ~to_load
        self._peak = np.where(to_load, ys, self._peak)
        return np.where(self._unloading, y / (1.0 + self._h), y)

    def _check_faults(
        self, ch: npt.NDArray[np.generic], pad_status: npt.ArrayLike | None
    ) -> npt.NDArray[np.int64]:
        """Plausibility checks → confirmed fault code per frame and pad (k, P)."""
        cfg = self.config
        c = ch.astype(np.int64)  # (k, P, 6)
        k = c.shape[0]
        ix, iy = c[..., 4], c[..., 5]
        ixn, iyn = self._cal.ix_nominal, self._cal.iy_nominal
        code = np.zeros(c.shape[:2], dtype=np.int64)

        def first(cond: npt.ArrayLike, value: int | npt.NDArray[np.int64]) -> None:
            np.copyto(code, value, where=(code == 0) & cond)

        first(ix < 0.1 * ixn, 1)
        first(iy < 0.1 * iyn, 2)
        first((ix > 1.8 * ixn) & (ix < ADC_MAX), 3)
        first((iy > 1.8 * iyn) & (iy < ADC_MAX), 4)
        sat = c >= ADC_MAX
        sat[..., 3] &= c[..., 2] >= 40  # z2 sits at full scale whenever nobody touches
        sat[..., 0] |= c[..., 0] <= 0
        sat[..., 1] |= c[..., 1] <= 0
        first(sat.any(axis=-1), _SAT0 + np.argmax(sat, axis=-1))
        # runs of identical values away from the rails (a stuck channel)
        before = np.concatenate([self._prev[None], c[:-1]])
        same = (c == before) & (c > _RAIL_BAND) & (c < ADC_MAX - _RAIL_BAND)
        idx = np.arange(k)[:, None, None]
        last_reset = np.maximum.accumulate(np.where(same, -1, idx), axis=0)
        run = np.where(last_reset >= 0, idx - last_reset + 1, self._run + idx + 1)
        self._run = run[-1]
        self._prev = c[-1]
        stuck = run >= cfg.stuck_frames
        first(stuck.any(axis=-1), _STUCK0 + np.argmax(stuck, axis=-1))
        if pad_status is not None:
            ps = np.asarray(pad_status, dtype=np.int64)
            first((ps & PAD_OVERCURRENT) != 0, _BOARD_OC)
            first((ps & PAD_ADC_ERROR) != 0, _BOARD_ADC)
        # confirmation (stuck is already a run) and clearing, frame by frame
        if not code.any():  # no condition anywhere in the batch: only clearing
            good = self._good + np.arange(1, k + 1)[:, None]
            out = np.where(good >= cfg.fault_clear_frames, 0, self.fault)
            self._good = good[-1]
            self._cond_count = np.zeros_like(self._cond_count)
            self._cond_code = np.zeros_like(self._cond_code)
            self.fault = out[-1].copy()
            return out
        out = np.empty_like(code)
        instant = (code >= _STUCK0) & (code < _BOARD_OC)
        for j in range(k):
            cj = code[j]
            same_cond = (cj == self._cond_code) & (cj != 0)
            self._cond_count = np.where(same_cond, self._cond_count + 1, (cj != 0).astype(np.int64))
            self._cond_code = cj
            confirmed = (cj != 0) & ((self._cond_count >= cfg.fault_confirm_frames) | instant[j])
            self.fault = np.where(confirmed & (self.fault == 0), cj, self.fault)
            self._good = np.where(cj == 0, self._good + 1, 0)
            self.fault = np.where(self._good >= cfg.fault_clear_frames, 0, self.fault)
            out[j] = self.fault
        return out
