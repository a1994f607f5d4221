"""Raw channels → touch state, position and force per pad (:class:`TouchDecoder`).

Per frame and pad (compiled, pad by pad: :mod:`safetouch.skin.touch_kernels`):

1. features (:func:`~safetouch.skin.calibration.raw_features`): ξ, η, conductance g;
   a first-order low-pass with time constant ``TouchConfig.filter_tau`` (s).
2. **baseline**: the mean g of the first ``baseline_frames`` untouched frames, then a
   slow drift compensation ``g₀ += α_b (g − g₀)`` (time constant ``drift_tau``) that is
   **frozen while a pad is touched** and for ``release_holdoff`` frames after release —
   the iCub skin's known failure was a compensation that erased a sustained touch.
3. force ``F = force_map(g − g₀)`` (loading branch), then hysteresis compensation: when
   the force falls from its peak by more than a margin the pad is on the unloading
   branch and ``F/(1 + h)`` is reported, until it rises again.
4. press when ``F ≥ press_n`` for ``press_frames`` frames, release when
   ``F < release_n`` for ``release_frames`` frames.
5. plausibility checks; a faulty pad is reported with a reason and never as touched.

A batch of k frames (:meth:`TouchDecoder.update_batch`) runs the same steps frame by frame;
only the force uses the baseline of the batch's first frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.calibration import SkinCalibration, feature_params
from safetouch.skin.pad_model import N_CHANNELS, ElectricalParameters
from safetouch.skin.protocol import Frame, FrameBatch
from safetouch.skin.readings import PadArrays, PadBatch, PadReading

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

_KERNELS = "safetouch.skin.touch_kernels"
RAIL_BAND = 12
"""Counts within this of 0 or full scale never count as a stuck channel (the rails)."""
_MAX_BATCH = 64  # frames per update_batch call in update_frames
_U8 = np.dtype(np.uint8)
_NO_STATUS = np.zeros((1, 1), dtype=np.uint8)  # pad_status=None: never read


@dataclass(frozen=True)
class TouchConfig:
    """Thresholds and time constants of the touch decoder.

    Attributes:
        press_n: force to press (N).
        release_n: force below which a touch is released (N), < ``press_n``.
        press_frames: frames above ``press_n`` to confirm a press (debounce).
        release_frames: frames below ``release_n`` to confirm a release.
        baseline_frames: untouched frames averaged into the start baseline.
        noise_sigmas: the press threshold is at least this many σ of baseline noise.
        filter_tau: low-pass time constant of the features (s).
        drift_tau: time constant of the baseline drift compensation (s).
        freeze_baseline_when_touched: False reproduces the iCub failure (tests only).
        release_holdoff: frames after a release before the baseline adapts again.
        compensate_hysteresis: report F/(1 + h) on the unloading branch.
        branch_tau: low-pass time constant of the loading/unloading branch logic (s).
        fault_confirm_frames: frames a fault condition must hold to be reported.
        stuck_frames: identical consecutive values that mean a stuck channel.
        fault_clear_frames: good frames to clear a fault.
    """

    press_n: float = 0.4
    release_n: float = 0.25
    press_frames: int = 3
    release_frames: int = 5
    baseline_frames: int = 500
    noise_sigmas: float = 8.0
    filter_tau: float = 0.004
    drift_tau: float = 5.0
    freeze_baseline_when_touched: bool = True
    release_holdoff: int = 200
    compensate_hysteresis: bool = True
    branch_tau: float = 0.015
    fault_confirm_frames: int = 2
    stuck_frames: int = 10
    fault_clear_frames: int = 100

    def __post_init__(self) -> None:
        if not (0 < self.release_n < self.press_n):
            raise SkinError(
                f"TouchConfig: need 0 < release_n < press_n, got {self.release_n}, {self.press_n}"
            )
        for name in ("press_frames", "release_frames", "baseline_frames", "stuck_frames"):
            if getattr(self, name) < 1:
                raise SkinError(f"TouchConfig.{name} = {getattr(self, name)}: must be ≥ 1")
        if self.stuck_frames < 3:
            raise SkinError("TouchConfig.stuck_frames: must be ≥ 3")


class TouchParams(NamedTuple):
    """The decoder's thresholds and constants as the kernel reads them.

    Built by :func:`touch_params` from a :class:`TouchConfig`, the calibration's
    electrical values and hysteresis ``h``; the fields keep the config's names and units.
    """

    press_n: float
    release_n: float
    noise_sigmas: float
    h: float
    alpha_branch: float
    """Coefficient of the branch low-pass, ``1 − exp(−1/(rate_hz·branch_tau))``."""
    press_frames: int
    release_frames: int
    release_holdoff: int
    freeze: bool
    """``TouchConfig.freeze_baseline_when_touched``."""
    hysteresis_on: bool
    """Hysteresis compensation on and ``h > 0``."""
    confirm_frames: int
    stuck_frames: int
    clear_frames: int
    r_lead: float
    """The calibration's electrical values (Ω), as :class:`FeatureParams`."""
    r_x: float
    r_y: float
    r_in: float


def touch_params(
    config: TouchConfig, electrical: ElectricalParameters, h: float, alpha_branch: float
) -> TouchParams:
    """The kernel's :class:`TouchParams` of a config (see there)."""
    c = config
    return TouchParams(
        float(c.press_n),
        float(c.release_n),
        float(c.noise_sigmas),
        float(h),
        float(alpha_branch),
        int(c.press_frames),
        int(c.release_frames),
        int(c.release_holdoff),
        bool(c.freeze_baseline_when_touched),
        bool(c.compensate_hysteresis and not h <= 0),
        int(c.fault_confirm_frames),
        int(c.stuck_frames),
        int(c.fault_clear_frames),
        *feature_params(electrical),
    )


class TouchState(NamedTuple):
    """Per-pad state of the decoder, arrays of shape (P,) (``prev``/``run`` (P, 6)),
    updated in place by the kernel.

    Attributes:
        baseline: untouched conductance g₀ (S); noise_g: its σ (S); g_press: g − g₀ at
            the press threshold (S); touched: debounced state; fault: fault code.
        g_sum, g_sq: sums of g and g² over the start baseline so far.
        gf, xif, etaf: low-passed g, ξ, η.
        peak, trough, ys: the hysteresis branch tracker (N) on its slower low-pass.
        unloading: on the unloading branch.
        above, below: consecutive frames above press_n / below release_n.
        since_release: frames since the last release.
        cond_count, cond_code: how long the current fault condition has held, its code.
        good: consecutive frames without a fault condition.
        prev, run: each channel's last value and how many frames it has repeated.
    """

    baseline: FloatArray
    noise_g: FloatArray
    g_press: FloatArray
    touched: BoolArray
    fault: IntArray
    g_sum: FloatArray
    g_sq: FloatArray
    gf: FloatArray
    xif: FloatArray
    etaf: FloatArray
    peak: FloatArray
    trough: FloatArray
    ys: FloatArray
    unloading: BoolArray
    above: IntArray
    below: IntArray
    since_release: IntArray
    cond_count: IntArray
    cond_code: IntArray
    good: IntArray
    prev: IntArray
    run: IntArray


def new_touch_state(baseline: FloatArray) -> TouchState:
    """The state of a fresh decoder whose pads start at ``baseline`` (P,) (S)."""
    p = baseline.shape[0]

    def f() -> FloatArray:
        return np.zeros(p)

    def i() -> IntArray:
        return np.zeros(p, dtype=np.int64)

    def b() -> BoolArray:
        return np.zeros(p, dtype=np.bool_)

    return TouchState(
        baseline=np.array(baseline, dtype=np.float64),
        noise_g=f(),
        g_press=f(),
        touched=b(),
        fault=i(),
        g_sum=f(),
        g_sq=f(),
        gf=f(),
        xif=f(),
        etaf=f(),
        peak=f(),
        trough=f(),
        ys=f(),
        unloading=b(),
        above=i(),
        below=i(),
        since_release=np.full(p, 10**9, dtype=np.int64),  # long ago
        cond_count=i(),
        cond_code=i(),
        good=i(),
        prev=np.full((p, N_CHANNELS), -1, dtype=np.int64),
        run=np.zeros((p, N_CHANNELS), dtype=np.int64),
    )


def _stacked(parts: list[PadBatch]) -> PadBatch:
    """The readings of consecutive batches as one."""
    return PadBatch(
        *(np.concatenate([getattr(b, f.name) for b in parts]) for f in fields(PadBatch))
    )


class TouchDecoder:
    """Stateful decoder of touches for one board (see the module docstring).

    The per-frame work runs compiled (:mod:`~safetouch.skin.touch_kernels`), pad by pad.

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
        self._state = new_touch_state(np.array([pc.baseline_g for pc in calibration.pads]))
        # the state the public attributes expose (replaced, not changed, by each batch)
        self.baseline = self._state.baseline
        self.noise_g = self._state.noise_g
        self._g_press = self._state.g_press  # g − g₀ at the press threshold
        self.touched = self._state.touched
        self.fault = self._state.fault
        self._alpha_branch = 1.0 - np.exp(-1.0 / (rate_hz * self.config.branch_tau))
        self._params_for: tuple[object, ...] = ()
        self._params: TouchParams | None = None
        self._packed: tuple[object, ...] = ()
        self._alpha_step = np.nan  # the time step the filter constants were computed for
        self._alpha_cfg: TouchConfig | None = None
        self._alpha = self._alpha_b = 0.0
        self._last_stamp: int | None = None
        self.frames = 0
        jit.warm_up(_KERNELS)  # compile or load the decoder now, not at the first frame
        self._kernel_params()
        self._decode = jit.kernels(_KERNELS).decode_entry(self._packed, self._state)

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
            return _stacked(parts)
        dt = self._frame_step([int(f.stamp_us) for f in frames])
        if len(frames) == 1:
            f = frames[0]
            return self.update_batch(f.channels[None], f.pad_status[None], dt)
        try:  # np.array stacks equal shapes faster than np.stack
            channels = np.array([f.channels for f in frames])
            status = np.array([f.pad_status for f in frames])
        except ValueError:  # frames of different pad counts: np.stack's own message
            channels = np.stack([f.channels for f in frames])
            status = np.stack([f.pad_status for f in frames])
        return self.update_batch(channels, status, dt)

    def update_frame_batch(self, batch: FrameBatch) -> PadBatch:
        """Decode a :class:`~safetouch.skin.protocol.FrameBatch` (what
        :meth:`~safetouch.skin.protocol.FrameDecoder.feed_batch` gives): the same readings
        and state as :meth:`update_frames` of its frames, without a :class:`Frame` each."""
        k = len(batch)
        if not k:
            raise SkinError("update_frame_batch: no frames")
        if k > _MAX_BATCH:  # in batches of ≤ 64, as update_frames decodes them
            return self.update_frames(batch.frames())
        dt = self._frame_step(batch.stamp_us.tolist())
        return self.update_batch(batch.channels, batch.pad_status, dt)

    def _frame_step(self, stamps: list[int]) -> float:
        """The time step (s) of frames with board times ``stamps`` (µs, oldest first): the
        mean stamp difference (wrap-safe) since the last frame decoded, 1/rate_hz for one
        frame without a previous stamp or an implausible mean; the last stamp is kept."""
        last = self._last_stamp
        self._last_stamp = stamps[-1]
        dt = 1.0 / self.rate_hz
        n_steps = len(stamps) - (last is None)
        if n_steps > 0:
            total, prev = 0, (stamps[0] if last is None else last)
            for s in stamps[1:] if last is None else stamps:
                total += (s - prev) % (1 << 32)
                prev = s
            mean = total / n_steps
            if 0 < mean < 1_000_000:
                dt = mean * 1e-6
        return dt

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
        ch = self._channels(channels, batch=False)
        ps = None if pad_status is None else np.asarray(pad_status)[None]
        return self.update_batch(ch[None], ps, dt).row(0)

    def update_batch(
        self,
        channels: npt.ArrayLike,
        pad_status: npt.ArrayLike | None = None,
        dt: float | None = None,
    ) -> PadBatch:
        """Decode k consecutive frames at once (the same state machine as k single frames
        but for the force's baseline).

        Within one batch the force uses the baseline of the batch start (it moves by
        less than k·dt/drift_tau); use batches of a few tens of frames at most.

        Args:
            channels: (k, P, 6) raw counts, oldest first.
            pad_status: (k, P) board pad status bits, or None.
            dt: time between frames (s); 1/rate_hz if None.

        Returns:
            The readings, arrays of shape (k, P).
        """
        ch = self._channels(channels, batch=True)
        p = self.pad_count
        k = ch.shape[0]
        if k == 0:
            raise SkinError("update_batch: no frames (channels has k = 0)")
        step = 1.0 / self.rate_hz if dt is None else float(dt)
        # One compiled variant: the counts as float64 (features) and int64 (fault checks),
        # writable C arrays; board frames (uint16) convert exactly (a uint16 variant: +9 s).
        ch_f = np.array(ch, dtype=np.float64, order="C")
        ch_i = ch.astype(np.int64, order="C")
        if pad_status is None:
            ps = _NO_STATUS
            has_status = False
        else:
            ps = np.asarray(pad_status)
            if ps.dtype is not _U8:  # the checks read bits 0 and 1: wrap like int64 → u8
                ps = np.asarray(ps, dtype=np.int64).astype(np.uint8)
            if ps.shape != (k, p):  # broadcast as numpy did ((P,) or scalar status)
                ps = np.broadcast_to(ps, (k, p))
            if not (ps.flags.c_contiguous and ps.flags.writeable):
                ps = np.array(ps)
            has_status = True
        head, state = self._begin(k, step)
        touched_out = np.empty((k, p), dtype=np.bool_)
        u = np.empty((k, p))
        v = np.empty((k, p))
        force = np.empty((k, p))
        fault_out = np.empty((k, p), dtype=np.int64)
        ready = np.empty(k, dtype=np.bool_)
        self._decode(
            ch_f,
            ch_i,
            ps,
            has_status,
            *head,
            touched_out,
            u,
            v,
            force,
            fault_out,
            ready,
            *self._packed,  # the calibration and the parameters, flattened
            *state,
        )
        return PadBatch(touched_out, u, v, force, fault_out, ready)

    def _begin(
        self, k: int, step: float
    ) -> tuple[tuple[int, int, bool, bool, float, float], TouchState]:
        """The bookkeeping before k frames ``step`` s apart are decoded: the filter
        constants (recomputed when the step or the config changes), the start baseline's
        count, the frame count, fresh state arrays for the public attributes (a reference
        someone kept is a snapshot, not a view that keeps changing) and the kernel's
        parameters (:attr:`_packed`).

        Returns:
            The decode kernel's ``(j0, n_start, finish_start, first_frame, alpha,
            alpha_b)`` and the state it updates.
        """
        cfg = self.config
        if step != self._alpha_step or cfg is not self._alpha_cfg:
            self._alpha = 1.0 - np.exp(-step / cfg.filter_tau) if cfg.filter_tau > 0 else 1.0
            self._alpha_b = 1.0 - np.exp(-step / cfg.drift_tau)
            self._alpha_step = step
            self._alpha_cfg = cfg
        n_start = int(self._n_start)
        j0 = 0
        finish = False
        if n_start < cfg.baseline_frames:
            j0 = min(cfg.baseline_frames - n_start, k)
            n_start += j0
            finish = n_start >= cfg.baseline_frames
            self._n_start = n_start
            if finish:
                self.noise_g = self.noise_g.copy()
        first = self.frames == 0
        self.frames += k
        state = self._fresh_state()
        return (j0, n_start, finish, first, float(self._alpha), float(self._alpha_b)), state

    def _steady(
        self,
    ) -> tuple[tuple[int, int, bool, bool, float, float], tuple[int, float, float]] | None:
        """In the steady state — a frame decoded before, the start baseline measured, the
        filter constants those of this config — the decode kernel's head (what
        :meth:`_begin` gives for frames at the step of those constants) and
        ``(last_stamp, 1/rate_hz, alpha_step)``: what a compiled caller needs to take
        :meth:`_frame_step` itself and to decode only if that step is the constants'
        (:func:`~safetouch.skin.host_kernels.read_newest`; it then calls
        :meth:`_steady_decoded`). None otherwise: :meth:`_begin` first."""
        last = self._last_stamp
        if last is None or not self.ready or self.config is not self._alpha_cfg:
            return None
        head = (0, int(self._n_start), False, self.frames == 0, self._alpha, self._alpha_b)
        return head, (last, 1.0 / self.rate_hz, self._alpha_step)

    def _steady_decoded(self, k: int, last_stamp: int) -> None:
        """The bookkeeping of k frames a compiled caller decoded in the steady state
        (:meth:`_steady`), the newest stamped ``last_stamp`` (µs): all that
        :meth:`_frame_step` and :meth:`_begin` would have changed there."""
        self.frames += k
        self._last_stamp = last_stamp

    def _fresh_state(self) -> TouchState:
        """The part of :meth:`_begin` every batch runs: fresh state arrays for the public
        attributes (``baseline``, ``touched``, ``fault``: a reference someone kept is a
        snapshot) and the kernel's parameters (:attr:`_packed`, rebuilt if they changed).

        Returns:
            The state the decode kernel updates."""
        self.baseline = baseline = np.array(self.baseline, dtype=np.float64)
        self.touched = touched = np.array(self.touched, dtype=np.bool_)
        self.fault = fault = np.array(self.fault, dtype=np.int64)
        self._kernel_params()  # (re)builds self._packed
        self._state = state = TouchState(
            baseline, self.noise_g, self._g_press, touched, fault, *self._state[5:]
        )
        return state

    def _channels(self, channels: npt.ArrayLike, batch: bool) -> np.ndarray:
        """``channels`` as an array of shape (P, 6), or (k, P, 6) for a ``batch``.

        Raises:
            SkinError: another shape.
        """
        ch = np.asarray(channels)
        want = (self.pad_count, N_CHANNELS)
        lead = 1 if batch else 0
        if ch.ndim != 2 + lead or ch.shape[lead:] != want:
            shape = ("k, " if batch else "") + f"{want[0]}, {want[1]}"
            raise SkinError(f"channels: expected shape ({shape}), got {ch.shape}")
        return ch

    def _kernel_params(self) -> TouchParams:
        """Thresholds and constants as the kernel's :class:`TouchParams` (rebuilt if the
        config, the electrical values, h or the branch coefficient change)."""
        cfg = self.config
        el = self.calibration.electrical
        key = (cfg, el, self._h, self._alpha_branch)
        old = self._params_for
        params = self._params
        if params is None or not (old[0] is cfg and old[1] is el and old[2:] == key[2:]):
            params = self._params = touch_params(cfg, el, self._h, self._alpha_branch)
            self._params_for = key
            # decode's flat trailing arguments before the state (touch_kernels.decode)
            self._packed = (*self._cal, *params)
        return params
