"""Test oracle: the numpy pad model (``SimulatedSkin``) as it was before the kernel.

A frozen copy of ``safetouch.skin.simulated_skin.SimulatedSkin`` and ``ideal_channels`` at
commit 931ca4b: per-sample numpy arithmetic and one ``rng.normal`` draw per sample. Only
the unchanged value types and constants are imported. ``test_pad_model.py`` checks the
compiled model against it (noise off, and noise on with the same seed: the compiled
model draws the same Gaussian stream in blocks), and ``benchmarks/bench_skin.py`` times
it. Do not "fix" or speed up this file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from safetouch.errors import SkinError
from safetouch.skin.pad_model import (
    ADC_MAX,
    ADC_SCALE,
    CHANNELS,
    N_CHANNELS,
    ElectricalParameters,
    FoamParameters,
    PadFault,
    Touch,
)

FloatArray = npt.NDArray[np.float64]


def contact_resistance(force: npt.ArrayLike, foam: FoamParameters) -> FloatArray:
    """Foam contact resistance ``r_series + r_c·F^(−β)`` (Ω), inf for F ≤ 0 (the numpy
    version of ``safetouch.skin.pad_model.contact_resistance`` before the kernel)."""
    f = np.asarray(force, dtype=np.float64)
    with np.errstate(divide="ignore"):
        r = foam.r_series + foam.r_c * np.power(np.where(f > 0, f, 1.0), -foam.beta)
    return np.where(f > 0, r, np.inf)


def ideal_channels(
    u: npt.ArrayLike,
    v: npt.ArrayLike,
    g_t: npt.ArrayLike,
    *,
    r_x: npt.ArrayLike,
    r_y: npt.ArrayLike,
    r_lead: npt.ArrayLike,
    r_in: float,
    r_shunt: float,
    a_x: npt.ArrayLike = 0.0,
    a_y: npt.ArrayLike = 0.0,
) -> FloatArray:
    """Noise-free ADC counts of the six channels (see the module docstring for the circuit).

    Args:
        u: (P,) contact position across the pad, [0, 1] (ignored where untouched).
        v: (P,) contact position along the pad, [0, 1].
        g_t: (P,) conductance between the layers (S); leakage only when untouched.
        r_x, r_y, r_lead: (P,) or scalar resistances (Ω).
        r_in: ADC input resistance (Ω).
        r_shunt: drive shunt (Ω).
        a_x, a_y: (P,) or scalar layer non-uniformity.

    Returns:
        (P, 6) counts as floats (not clipped), channel order :data:`CHANNELS`.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    g = np.maximum(np.asarray(g_t, dtype=np.float64), 1e-15)
    rx = np.asarray(r_x, dtype=np.float64)
    ry = np.asarray(r_y, dtype=np.float64)
    rl = np.asarray(r_lead, dtype=np.float64)
    fx = u + np.asarray(a_x) * np.sin(np.pi * u)
    fy = v + np.asarray(a_y) * np.sin(np.pi * v)
    r_t = 1.0 / g
    r_xb = rl + rx * fx
    r_xt = rl + rx * (1.0 - fx)
    r_yb = rl + ry * fy
    r_yt = rl + ry * (1.0 - fy)
    x = ADC_SCALE * r_xb / (r_xb + r_xt) * r_in / (r_in + r_xb * r_xt / (r_xb + r_xt) + r_t + r_yt)
    y = ADC_SCALE * r_yb / (r_yb + r_yt) * r_in / (r_in + r_yb * r_yt / (r_yb + r_yt) + r_t + r_xt)
    total = r_yt + r_t + r_xb
    z1 = ADC_SCALE * r_xb / total
    z2 = ADC_SCALE * (r_t + r_xb) / total
    ix = ADC_SCALE * r_shunt / (r_shunt + 2.0 * rl + rx) * np.ones_like(u)
    iy = ADC_SCALE * r_shunt / (r_shunt + 2.0 * rl + ry) * np.ones_like(u)
    return np.stack([x, y, z1, z2, ix, iy], axis=-1)


@dataclass
class _PadState:
    """Per-pad mutable state of the simulator (arrays of shape (P,))."""

    f_hyst: FloatArray
    t_load: FloatArray
    stuck_value: FloatArray  # (P, 6), NaN where not stuck
    saturated: npt.NDArray[np.bool_]  # (P, 6)
    open_x: npt.NDArray[np.bool_]
    open_y: npt.NDArray[np.bool_]
    short_x: npt.NDArray[np.bool_]
    short_y: npt.NDArray[np.bool_]
    last: FloatArray = field(default_factory=lambda: np.zeros(0))


class ReferenceSkin:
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
        self._s = _PadState(
            f_hyst=np.zeros(p),
            t_load=np.zeros(p),
            stuck_value=np.full((p, N_CHANNELS), np.nan),
            saturated=np.zeros((p, N_CHANNELS), dtype=bool),
            open_x=np.zeros(p, dtype=bool),
            open_y=np.zeros(p, dtype=bool),
            short_x=np.zeros(p, dtype=bool),
            short_y=np.zeros(p, dtype=bool),
            last=np.zeros((p, N_CHANNELS)),
        )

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
        """Advance hysteresis and creep by one sample and return F_eff (P,) in N."""
        s = self._s
        fo = self.foam
        f = np.maximum(force, 0.0)
        s.f_hyst = np.clip(s.f_hyst, f, f * (1.0 + fo.hysteresis))
        s.t_load = np.where(f > 0, s.t_load + self.dt, 0.0)
        creep = 1.0 + fo.creep * np.log10(1.0 + s.t_load / fo.creep_tau) if self.noise else 1.0
        return s.f_hyst * creep

    def step(self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike) -> np.ndarray:
        """Sample every pad once.

        Args:
            u: (P,) or scalar touch position across each pad, [0, 1].
            v: (P,) or scalar touch position along each pad, [0, 1].
            force: (P,) or scalar normal force (N); 0 = untouched.

        Returns:
            (P, 6) uint16 ADC counts, channel order :data:`CHANNELS`.
        """
        p = self.pad_count
        uu = np.clip(np.broadcast_to(np.asarray(u, dtype=np.float64), (p,)), 0.0, 1.0)
        vv = np.clip(np.broadcast_to(np.asarray(v, dtype=np.float64), (p,)), 0.0, 1.0)
        ff = np.broadcast_to(np.asarray(force, dtype=np.float64), (p,))
        if not np.all(np.isfinite(ff)):
            raise SkinError("force contains NaN or inf")
        fo = self.foam
        el = self.electrical
        f_eff = self.effective_force(ff)
        touched = f_eff > 0
        r_t = np.where(
            touched,
            fo.r_series + self.r_c * np.power(np.where(touched, f_eff, 1.0), -fo.beta),
            np.inf,
        )
        if self.noise:
            g_leak = fo.g_leak * (
                1.0
                + fo.leak_drift * np.sin(2 * np.pi * self.t / fo.drift_period + self._leak_phase)
            )
        else:
            g_leak = np.full(p, fo.g_leak)
        g = 1.0 / r_t + g_leak
        # the leak current flows at the pad centre when nobody touches
        uu = np.where(touched, uu, 0.5)
        vv = np.where(touched, vv, 0.5)
        raw = ideal_channels(
            uu,
            vv,
            g,
            r_x=el.r_x * self.plate_scale,
            r_y=el.r_y * self.plate_scale,
            r_lead=el.r_lead * self.plate_scale,
            r_in=el.r_in,
            r_shunt=el.r_shunt,
            a_x=self.a_x,
            a_y=self.a_y,
        )
        self._apply_electrode_faults(raw)
        if self.noise:
            raw += fo.offset_drift_lsb * np.sin(
                2 * np.pi * self.t / self._offset_period + self._offset_phase
            )
            raw += self.rng.normal(0.0, fo.noise_lsb, raw.shape)
        counts = np.clip(np.rint(raw), 0, ADC_MAX)
        s = self._s
        stuck = ~np.isnan(s.stuck_value)
        counts = np.where(stuck, s.stuck_value, counts)
        counts = np.where(s.saturated, ADC_MAX, counts)
        s.last = counts
        self.t += self.dt
        return counts.astype(np.uint16)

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

    def _apply_electrode_faults(self, raw: FloatArray) -> None:
        s = self._s
        el = self.electrical
        rl = el.r_lead * self.plate_scale
        short_current = ADC_SCALE * el.r_shunt / (el.r_shunt + 2.0 * rl)
        # X+ disconnected: the X layer floats at X− (0 V); Z1 is read at X+ → 0.
        ox = s.open_x
        raw[ox, 0] = 0.0
        raw[ox, 2] = 0.0
        raw[ox, 4] = 0.0
        # Y+ disconnected: no Y drive, no Z drive.
        oy = s.open_y
        raw[oy, 1] = 0.0
        raw[oy, 2] = 0.0
        raw[oy, 3] = 0.0
        raw[oy, 5] = 0.0
        # electrodes shorted together: the layer sits at mid-supply, the current rises.
        sx = s.short_x
        raw[sx, 0] = ADC_SCALE / 2
        raw[sx, 4] = short_current[sx]
        sy = s.short_y
        raw[sy, 1] = ADC_SCALE / 2
        raw[sy, 5] = short_current[sy]
