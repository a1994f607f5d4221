"""The pads of one sensor board, sampled at a fixed rate: :class:`SimulatedSkin`.

The model of one pad (the circuit, the foam's contact resistance, hysteresis, creep,
drift, noise and faults) is :mod:`safetouch.skin.pad_model`'s; this board draws each
pad's part-to-part variation from its seed and samples every pad in one compiled call
(:mod:`safetouch.skin.pad_model_kernels`; the force sums of a cycle straight to the
board's bytes in :mod:`safetouch.skin.board_kernels`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.kernel_records import (
    NOISE_BLOCK_VALUES,
    NoiseStream,
    PadConstants,
)
from safetouch.skin.pad_model import (
    ADC_SCALE,
    CHANNELS,
    N_CHANNELS,
    ElectricalParameters,
    FloatArray,
    FoamParameters,
    PadFault,
    Touch,
    board_constants,
    new_skin_state,
)

_KERNELS = "safetouch.skin.pad_model_kernels"
_BOARD_KERNELS = "safetouch.skin.board_kernels"

_BAD_FORCE = 1  # pad_model_kernels.BAD_FORCE
_F64 = np.dtype(np.float64)


def _per_pad(x: npt.ArrayLike, p: int) -> FloatArray:
    """(p,) contiguous, writable float64 from a (p,) array or a scalar (broadcast as
    numpy broadcasts, with numpy's error for other shapes)."""
    if type(x) is np.ndarray:
        f = x.flags
        if x.dtype is _F64 and x.shape == (p,) and f.c_contiguous and f.writeable:
            return x
    elif isinstance(x, float | int):
        return np.full(p, float(x))
    # a fresh, writable copy: the kernel is compiled for writable C arrays only
    return np.array(np.broadcast_to(np.asarray(x, dtype=np.float64), (p,)))


def _is_c_f64(a: object, shape: tuple[int, int]) -> bool:
    """``a`` is a writable C-ordered float64 array of ``shape`` (what the kernels take)."""
    if type(a) is not np.ndarray:
        return False
    f = a.flags
    return a.dtype is _F64 and a.shape == shape and f.c_contiguous and f.writeable


def _per_sample(x: npt.ArrayLike, p: int) -> FloatArray:
    """(k, p) contiguous float64 rows from a (k, p) array (a copy only where needed).

    Raises:
        SkinError: another shape.
    """
    if type(x) is np.ndarray and x.dtype is _F64 and x.flags.c_contiguous and x.flags.writeable:
        a = x  # the common case, without np.require's cost
    else:
        a = np.require(x, np.float64, ("C", "W"))  # the kernel is compiled for writable C
    if a.ndim != 2 or a.shape[1] != p:
        raise SkinError(f"step_many: inputs of shape (k, {p}) expected, got {a.shape}")
    return a


class SimulatedSkin:
    """The pads of one sensor board, sampled at a fixed rate.

    Each pad gets its own part-to-part variation (plate resistances, foam curve,
    non-uniformity, drift phases) drawn from ``seed``; :attr:`r_c`, :attr:`plate_scale`,
    :attr:`a_x`, :attr:`a_y` expose the truth so tests can check the calibration.

    Args:
        pad_count: number of pads P on the board.
        rate_hz: sample rate (Hz); one :meth:`step` is one sample period.
        seed: seed of the part-to-part variation and the noise.
        electrical: nominal electrical values.
        foam: foam curve, hysteresis, creep, drift and noise.
        noise: False turns noise and drift off (for exact tests).
    """

    def __init__(
        self,
        pad_count: int,
        *,
        rate_hz: float = 1000.0,
        seed: int = 0,
        electrical: ElectricalParameters | None = None,
        foam: FoamParameters | None = None,
        noise: bool = True,
    ) -> None:
        if pad_count < 1:
            raise SkinError(f"pad_count = {pad_count}: need at least one pad")
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise SkinError(f"rate_hz = {rate_hz!r}: must be a positive sample rate")
        self.pad_count = pad_count
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.electrical = electrical or ElectricalParameters()
        self.foam = foam or FoamParameters()
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        p = pad_count
        rng = self.rng
        fo = self.foam
        spread = 1.0 if noise else 0.0
        self.plate_scale = 1.0 + spread * fo.plate_spread * rng.uniform(-1, 1, p)
        self.r_c = fo.r_c * (1.0 + spread * fo.part_spread * rng.uniform(-1, 1, p))
        self.a_x = spread * fo.nonlinearity * rng.uniform(-1, 1, p)
        self.a_y = spread * fo.nonlinearity * rng.uniform(-1, 1, p)
        self._leak_phase = rng.uniform(0, 2 * np.pi, p)
        self._offset_phase = rng.uniform(0, 2 * np.pi, (p, N_CHANNELS))
        self._offset_period = fo.drift_period * rng.uniform(0.5, 1.5, (p, N_CHANNELS))
        self.t = 0.0
        self._s = new_skin_state(p)
        # constants of the compiled step (pad_model_kernels), derived once
        el = self.electrical
        rx = el.r_x * self.plate_scale
        ry = el.r_y * self.plate_scale
        rl = el.r_lead * self.plate_scale
        self._pad = PadConstants(
            self.r_c,
            rx,
            ry,
            rl,
            self.a_x,
            self.a_y,
            self._leak_phase,
            ADC_SCALE * el.r_shunt / (el.r_shunt + 2.0 * rl + rx),
            ADC_SCALE * el.r_shunt / (el.r_shunt + 2.0 * rl + ry),
            ADC_SCALE * el.r_shunt / (el.r_shunt + 2.0 * rl),
            self._offset_phase,
            self._offset_period,
        )
        self._board = board_constants(fo, el)
        # the NamedTuples as plain tuples, as the kernels take them (pad_model_kernels.step)
        self._packed = (tuple(self._pad), tuple(self._board), tuple(self._s))
        # Gaussian noise, drawn NOISE_BLOCK_VALUES at a time (see step)
        self._noise = self._noise_stream(N_CHANNELS)
        jit.warm_up(_KERNELS)  # compile or load the kernels now, not at the first sample
        own = type(self)._sample is SimulatedSkin._sample  # another readout has its own step
        self._step = jit.kernels(_KERNELS).step_entry(self._packed, self.dt) if own else None
        self._frames: tuple[Any, tuple[np.ndarray, ...]] | None = None  # sample_frames'
        self._checked: tuple[object, ...] = ()  # the sums sample_frames last checked

    # -- faults ----------------------------------------------------------------------
    def inject_fault(self, pad: int, fault: PadFault) -> None:
        """Start a fault on ``pad`` from the next sample on."""
        self._check_pad(pad)
        s = self._s
        if fault.kind == "open":
            (s.open_x if fault.layer == "x" else s.open_y)[pad] = True
        elif fault.kind == "short":
            (s.short_x if fault.layer == "x" else s.short_y)[pad] = True
        else:
            assert fault.channel is not None
            c = CHANNELS.index(fault.channel)
            if fault.kind == "stuck":
                s.stuck_value[pad, c] = s.last[pad, c]
            else:
                s.saturated[pad, c] = True

    def clear_faults(self, pad: int) -> None:
        """Remove every injected fault from ``pad``."""
        self._check_pad(pad)
        s = self._s
        for arr in (s.open_x, s.open_y, s.short_x, s.short_y):
            arr[pad] = False
        s.stuck_value[pad] = np.nan
        s.saturated[pad] = False

    def _check_pad(self, pad: int) -> None:
        if not (0 <= pad < self.pad_count):
            raise SkinError(f"pad {pad}: board has pads 0…{self.pad_count - 1}")

    # -- physics ---------------------------------------------------------------------
    def effective_force(self, force: FloatArray) -> FloatArray:
        """Advance hysteresis and creep by one sample and return F_eff (P,) in N.

        ``F = max(force, 0)``, ``F_h = clip(F_h, F, F·(1 + h))`` (the play operator),
        ``t_load`` grows by dt while ``F > 0`` and resets otherwise, and
        ``F_eff = F_h·(1 + c·log10(1 + t_load/τ_c))`` (no creep with noise off). The same
        step as inside :meth:`step` (compiled).

        Args:
            force: (P,) or scalar normal force (N).
        """
        out = np.empty(self.pad_count)
        jit.kernels(_KERNELS).effective_force(
            _per_pad(force, self.pad_count), bool(self.noise), self.dt, out, *self._packed[1:]
        )
        return out

    def _frame_inputs(
        self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """One frame's u, v, force as (P,) float64 arrays (writable: what the kernels take)."""
        p = self.pad_count
        return _per_pad(u, p), _per_pad(v, p), _per_pad(force, p)

    def _noise_stream(self, width: int) -> NoiseStream:
        """Gaussian noise (LSB, σ = ``foam.noise_lsb``) for ``width`` values per pad and
        sample, drawn from :attr:`rng` :data:`NOISE_BLOCK_VALUES` at a time."""
        rows = max(1, NOISE_BLOCK_VALUES // (self.pad_count * width))
        sigma, shape = self.foam.noise_lsb, (rows, self.pad_count, width)
        return NoiseStream(lambda: self.rng.normal(0.0, sigma, shape), rows)

    def step(self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike) -> np.ndarray:
        """Sample every pad once.

        Compiled (:mod:`~safetouch.skin.pad_model_kernels`); the Gaussian noise is drawn
        from :attr:`rng` in blocks of about ``NOISE_BLOCK_VALUES`` values, which is the same
        stream as one ``rng.normal`` draw per sample as long as nothing else draws from
        :attr:`rng` in between.

        Args:
            u: (P,) or scalar touch position across each pad, [0, 1].
            v: (P,) or scalar touch position along each pad, [0, 1].
            force: (P,) or scalar normal force (N); 0 = untouched.

        Returns:
            (P, 6) uint16 ADC counts, channel order :data:`CHANNELS`.
        """
        return self._frame(u, v, force, self._noise)

    def _frame(
        self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike, stream: NoiseStream
    ) -> np.ndarray:
        """One frame of the board's compiled sample (:meth:`_sample`), its noise from
        ``stream``: the inputs as (P,) arrays, the (P, 6) uint16 output, the kernel's
        status as an error or a warning, then the clock."""
        uu, vv, ff = self._frame_inputs(u, v, force)
        noise = bool(self.noise)
        block, row = stream.take(noise)
        out = np.empty((self.pad_count, N_CHANNELS), dtype=np.uint16)
        status = self._sample(uu, vv, ff, block, row, noise, out)
        if status:
            if status == _BAD_FORCE:
                raise SkinError("force contains NaN or inf")
            # a NaN position on a touched pad: numpy's cast to uint16 warns and gives 0
            warnings.warn("invalid value encountered in cast", RuntimeWarning, stacklevel=3)
        stream.used(noise)
        self.t += self.dt
        return out

    def _sample(
        self,
        u: FloatArray,
        v: FloatArray,
        force: FloatArray,
        block: np.ndarray,
        row: int,
        noise: bool,
        out: np.ndarray,
    ) -> int:
        """The compiled sample (:func:`~safetouch.skin.pad_model_kernels.step` of one
        sample) into ``out``; returns its status."""
        step = self._step if self._step is not None else jit.kernels(_KERNELS).step
        _, status, _ = step(
            u[None],
            v[None],
            force[None],
            block,
            row,
            noise,
            self.t,
            self.dt,
            out[None],
            *self._packed,
        )
        return int(status)

    def step_many(self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike) -> np.ndarray:
        """Sample every pad k times in a row: row j of the inputs is :meth:`step`'s j-th
        call, with the same counts, noise, clock and state as k calls (one kernel call per
        block of noise instead of one per sample).

        Args:
            u, v: (k, P) touch positions, [0, 1].
            force: (k, P) normal forces (N); 0 = untouched.

        Returns:
            (k, P, 6) uint16 ADC counts.

        Raises:
            SkinError: a force is NaN or inf (the samples before it are taken).
        """
        uu, vv, ff = (_per_sample(x, self.pad_count) for x in (u, v, force))
        k = ff.shape[0]
        if self._step is None:  # another readout: its own step
            return np.array([self.step(uu[j], vv[j], ff[j]) for j in range(k)], np.uint16)
        out = np.empty((k, self.pad_count, N_CHANNELS), dtype=np.uint16)
        kern_step, noise, dt, packed = self._step, bool(self.noise), self.dt, self._packed

        def sample(j: int, n: int, block: np.ndarray, row: int) -> tuple[int, int, float]:
            s = slice(j, j + n)
            return kern_step(uu[s], vv[s], ff[s], block, row, noise, self.t, dt, out[s], *packed)

        self._in_noise_blocks(k, sample)
        return out

    def _in_noise_blocks(
        self, k: int, sample: Callable[[int, int, np.ndarray, int], tuple[Any, ...]]
    ) -> None:
        """Take k samples as runs that each read one block of noise: ``sample(j, n, block,
        row)`` takes samples j … j + n − 1, sample j reading row ``row`` of ``block``, and
        returns the compiled step's ``(done, status, t, ...)``; the clock follows ``t``.

        Raises:
            SkinError: a force is NaN or inf (the samples before it are taken).
        """
        stream, noise = self._noise, bool(self.noise)
        j = 0
        while j < k:
            block, row = stream.take(noise)
            n = min(k - j, stream.rows - row) if noise else k - j
            done, status, self.t = sample(j, n, block, row)[:3]
            stream.used(noise, done)
            if status:
                self._sample_status(status, 4)
            j += n

    @staticmethod
    def _sample_status(status: int, stacklevel: int) -> None:
        """A compiled step's status other than OK as an error or a warning.

        Raises:
            SkinError: a force is NaN or inf.
        """
        if status == _BAD_FORCE:
            raise SkinError("force contains NaN or inf")
        # a NaN position on a touched pad, as in step
        warnings.warn("invalid value encountered in cast", RuntimeWarning, stacklevel=stacklevel)

    def sample_frames(
        self,
        force: FloatArray,
        force_u: FloatArray,
        force_v: FloatArray,
        k: int,
        seq: int,
        stamps_us: npt.NDArray[np.int64],
    ) -> memoryview:
        """k samples from the force-weighted sums of their touches, as the board's frames
        (pressures → bytes in one compiled call, :mod:`~safetouch.skin.board_kernels`).

        Sample j touches pad p at ``u = force_u[j, p] / force[j, p]``,
        ``v = force_v[j, p] / force[j, p]`` with ``force[j, p]`` (the pad centre, untouched,
        where it is 0): the counts of :meth:`step_many` of those, encoded as
        :func:`~safetouch.skin.protocol.encode_frames` of ``(seq, stamps_us[:k], counts)``
        encodes them — the same counts, noise, clock, state and bytes.

        Args:
            force, force_u, force_v: (K, P) float64 C arrays, K ≥ k: per sample Σ N (N),
                Σ N·u and Σ N·v (N) of each pad's touches, in rows 0 … k − 1; those rows
                are consumed (set to 0).
            k: the samples (0: none; the compiled call is built, as on the first call).
            seq: the first frame's sequence number (taken modulo 2¹⁶, as each one is).
            stamps_us: (K,) int64 board times (µs), each taken modulo 2³².

        Returns:
            The k frames' bytes: a view of a buffer the next call overwrites.

        Raises:
            SkinError: arrays of other shapes or types, k outside 0 … K, a readout with
                its own step (:meth:`step_many` and ``encode_frames`` serve it), or a
                force NaN or inf (the samples before it are taken, no bytes returned).
        """
        sums = (force, force_u, force_v, stamps_us)
        c = self._checked  # the arrays of the last call, checked then: only their shapes now
        if not (
            len(c) == 6
            and c[0] is force
            and c[1] is force_u
            and c[2] is force_v
            and c[3] is stamps_us
            and force.shape == force_u.shape == force_v.shape == c[4]
            and stamps_us.shape == c[5]
            and 0 <= k <= c[5][0]
        ):
            self._check_sums(sums[:3], k, stamps_us)
            self._checked = (*sums, force.shape, stamps_us.shape)
        rows = force.shape[0]
        kern, (u, v, ps, counts, out) = self._frames_kernel(rows)
        if not k:  # nothing to sample (a caller building the kernel before its loop)
            return out.data[:0]
        noise, dt, (pad, board, state) = bool(self.noise), self.dt, self._packed
        stream = self._noise
        block, row = stream.take(noise)
        if not noise or k <= stream.rows - row:  # one block of noise: one call (the usual)
            args = (u, v, 0, k, block, row, noise, self.t, dt, seq, stamps_us, ps, counts, out)
            done, status, self.t, ok = kern(force, force_u, force_v, *args, pad, board, state)
            stream.used(noise, done)
            if status:
                self._sample_status(status, 3)
        else:
            ok = True

            def sample(j: int, n: int, block: np.ndarray, row: int) -> tuple[int, int, float]:
                nonlocal ok
                args = (u, v, j, n, block, row, noise, self.t, dt, seq, stamps_us, ps, counts, out)
                got = kern(force, force_u, force_v, *args, pad, board, state)
                ok = ok and got[3]
                return got

            self._in_noise_blocks(k, sample)
        if not ok:
            raise SkinError("sample_frames: counts outside 12 bits")  # the model never gives them
        return out.data[: k * (len(out) // rows)]

    def _check_sums(self, sums: tuple[Any, ...], k: int, stamps_us: npt.NDArray[np.int64]) -> None:
        """:meth:`sample_frames`' argument checks (a :class:`SkinError` naming what is wrong)."""
        rows, p = np.shape(sums[0])[:1] or (0,), self.pad_count
        if not (
            all(_is_c_f64(a, (rows[0], p)) for a in sums)
            and type(stamps_us) is np.ndarray
            and stamps_us.dtype == np.int64
            and stamps_us.shape == rows
            and stamps_us.flags.c_contiguous
            and 0 <= k <= rows[0]
        ):
            raise SkinError(
                f"sample_frames: sums of shape (K, {p}) float64, stamps (K,) int64 and "
                f"0 ≤ k ≤ K expected, got {[np.shape(a) for a in sums]}, "
                f"{np.shape(stamps_us)}, k = {k}"
            )
        if self._step is None:
            raise SkinError("sample_frames: this readout has its own step (use step_many)")

    def _frames_kernel(self, rows: int) -> tuple[Any, tuple[np.ndarray, ...]]:
        """The compiled entry point of :func:`~safetouch.skin.board_kernels.sample_frames`
        for this board and its scratch for ``rows`` samples (built on first use and when
        ``rows`` changes)."""
        cached = self._frames
        if cached is None or cached[1][0].shape[0] != rows:
            jit.warm_up(_BOARD_KERNELS)
            k = jit.kernels(_BOARD_KERNELS)
            example = k.sample_frames_example(self._packed, rows, self.dt)
            fn = jit.entry_point(k.sample_frames, *example)
            # u, v, pad status, counts, bytes: the example's own arrays, reused
            cached = self._frames = (fn, (example[3], example[4], *example[14:17]))
        return cached

    def step_touches(self, touches: Sequence[Touch | None]) -> np.ndarray:
        """Sample every pad once, one :class:`Touch` (or None = untouched) per pad.

        Returns:
            (P, 6) uint16 ADC counts.
        """
        if len(touches) != self.pad_count:
            raise SkinError(f"step_touches: {len(touches)} touches for {self.pad_count} pads")
        u = np.array([0.5 if t is None else t.u for t in touches])
        v = np.array([0.5 if t is None else t.v for t in touches])
        f = np.array([0.0 if t is None else t.force for t in touches])
        return self.step(u, v, f)
