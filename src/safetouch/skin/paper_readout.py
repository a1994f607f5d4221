"""The paper's read-out (§2.1) as a second board model, and the choice between read-outs.

Paper §2.1: "The electrodes of the upper pad are connected to 5 V (one electrode to ground
the other to 5 V) [...] Both electrodes of the lower layer are connected to the micro
controller, who generates a periodically varying voltage between 0 V and 5 V. As soon a
force is applied to the upper layer, the voltage of the lower layer tuned to the voltage
of the upper layer according to the position of the pressure point."

Read as a circuit (the same two foam layers, plates, foam curve, hysteresis, creep,
drift, noise and faults as :mod:`~safetouch.skin.pad_model`; u across the upper X layer,
v along the lower Y layer): the X layer sits across 0 / V_ref, so its contact point is at
``V_c = V_ref·r_xb/(r_xb + r_xt)`` behind ``R_c = r_xb‖r_xt``. The microcontroller drives
both electrodes of the Y layer, each through a sense resistor ``r_s``, from two DAC
outputs ``d₋`` (Y−) and ``d₊`` (Y+) and reads the two electrode nodes ``N₋``, ``N₊`` with
its ADC. With ``a = r_s + r_yb``, ``b = r_s + r_yt`` and the contact branch
``G = 1/(r_t + R_c)``::

    V_y = (d₋/a + d₊/b + V_c·G) / (1/a + 1/b + G)        (the contact on the Y layer)
    N₋ = d₋ − r_s·(d₋ − V_y)/a,   N₊ = d₊ − r_s·(d₊ − V_y)/b

**The sweep** ("periodically varying voltage", "tuned"): per frame the DACs step both Y
electrodes together, ``d₋ = d₊ = s_k``, through K levels across V_ref (off the rails,
:class:`SweepParameters`). The current into
the pad, ``I_k = (s_k − N₋)/r_s + (s_k − N₊)/r_s = m·(s_k − V_c)``, vanishes where the
sweep matches the upper layer's voltage at the pressure point (the null), and its slope
is ``m = 1/(r_t + R_c + a‖b)``; the share of the current through Y+ is ``ρ = a/(a + b)``.
So a least-squares line through the K points gives

* ``s* = V_c`` → the X position, read **at zero current**: no loading by the contact
  resistance or the ADC (the 4-wire scheme reads through ``r_t`` and corrects for it);
* ``ρ`` → the Y position (``r_yb = ρ·(2r_s + r_y,tot) − r_s``);
* ``m`` → the contact resistance ``r_t = 1/m − R_c − a‖b`` → the force.

Two more conversions per frame check the electrodes: the X+ terminal behind a shunt
(``ix``, as in the 4-wire model) and one differential step ``d₋ = 0``, ``d₊ = V_ref``
that measures the Y layer's resistance (``iy``).

**The frame.** The board reports the protocol's six channels (``docs/skin-protocol.md``)
in their 4-wire meaning, computed from these measurements (a TSC2046-equivalent report
of an unloaded panel): ``x = 4096·r_xb/r_x,tot``, ``y = 4096·r_yb/r_y,tot``, ``z1``,
``z2`` from ``r_t`` by the TSC2046 relations, ``ix``, ``iy`` from the measured layer
resistances (:func:`report_channels`; the firmware auto-zeroes its ADC offsets while a
pad is idle, :meth:`PaperSkin.step`). The host side —
:class:`~safetouch.skin.protocol.FrameDecoder`, :class:`~safetouch.skin.touch.TouchDecoder`,
the calibration and its fault checks — is the same code for both read-outs; a paper
board's calibration has ``r_in`` = ∞ (here :data:`UNLOADED_R_IN`), since its positions are
read at the null.
The reference firmware ``firmware/safetouch_board.py`` runs this procedure on an ESP32.

**Choosing.** :data:`READOUTS` names the read-outs; :func:`make_skin` builds the board
model of one, :func:`nominal_calibration` its nominal calibration; ``BoardSpec.readout``
(``[skin] readout`` in a board file) selects it; the default is :data:`DEFAULT_READOUT`
(see ``docs/skin.md``, "The two read-outs").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.fitting import fit_calibration, simulate_reference_samples
from safetouch.skin.kernel_records import float_fields
from safetouch.skin.pad_model import ADC_SCALE, N_CHANNELS, ElectricalParameters, FoamParameters
from safetouch.skin.simulated_skin import SimulatedSkin

FloatArray = npt.NDArray[np.float64]
_KERNELS = "safetouch.skin.paper_readout_kernels"

READOUTS: tuple[str, ...] = ("four_wire", "paper")
"""The board read-outs: the 4-wire TSC2046 scheme (:class:`SimulatedSkin`) and the
paper's swept null (:class:`PaperSkin`)."""
DEFAULT_READOUT = "four_wire"
"""The read-out a board spec uses unless told otherwise (why: ``docs/skin.md``)."""
UNLOADED_R_IN = 1.0e12
"""ADC input resistance (Ω) a paper board's calibration declares: its positions are read
at zero current, so the decoder's load correction must vanish."""
PIN_N_MINUS, PIN_N_PLUS, PIN_X_PLUS = 0, 1, 2
"""The three ADC inputs of a pad (Y− node, Y+ node, X+ terminal); also the columns of
``SimulatedSkin`` offset-drift phases they use."""


@dataclass(frozen=True)
class SweepParameters:
    """The paper board's sweep: DAC, sense resistors, number of levels.

    Attributes:
        levels: sweep levels K per frame (both Y electrodes at the same DAC code), ≥ 3.
        dac_bits: DAC resolution (bits); level k is the code nearest
            ``(low + k·(high − low)/(K − 1))·(2^bits − 1)``, at ``code/(2^bits − 1)·V_ref``.
        r_sense: sense resistor in each Y electrode's drive line (Ω).
        low, high: the sweep's span as fractions of V_ref. The null lies between the
            lead dividers, ``r_lead/r_x,tot`` … ``1 − r_lead/r_x,tot`` (0.083 … 0.917 here);
            staying off the rails keeps the ADC from clipping the noise of the currents.
    """

    levels: int = 16
    dac_bits: int = 8
    r_sense: float = 1000.0
    low: float = 0.0625
    high: float = 0.9375

    def __post_init__(self) -> None:
        if not (isinstance(self.levels, int) and self.levels >= 3):
            raise SkinError(f"SweepParameters.levels = {self.levels!r}: need ≥ 3 sweep levels")
        if not (isinstance(self.dac_bits, int) and 2 <= self.dac_bits <= 16):
            raise SkinError(f"SweepParameters.dac_bits = {self.dac_bits!r}: need 2 … 16 bits")
        if not (self.r_sense > 0 and np.isfinite(self.r_sense)):
            raise SkinError(f"SweepParameters.r_sense = {self.r_sense!r}: must be > 0 Ω")
        if not (0.0 <= self.low < self.high <= 1.0):
            raise SkinError(
                f"SweepParameters.low, high = {self.low!r}, {self.high!r}: need 0 ≤ low < high ≤ 1"
            )

    @property
    def reads(self) -> int:
        """ADC conversions per pad and frame: 2 per level, X+ and the differential pair."""
        return 2 * self.levels + 3

    def dac_codes(self) -> npt.NDArray[np.int64]:
        """(K,) DAC codes of the levels."""
        full = (1 << self.dac_bits) - 1
        frac = self.low + np.arange(self.levels) * (self.high - self.low) / (self.levels - 1)
        return np.rint(frac * full).astype(np.int64)

    def level_counts(self) -> FloatArray:
        """(K,) the levels in ADC counts (V_ref = 4096)."""
        return np.asarray(self.dac_codes() * (ADC_SCALE / ((1 << self.dac_bits) - 1)), np.float64)


class SweepConstants(NamedTuple):
    """What the board's firmware knows, for the kernels: the sweep levels and the nominal
    electrical values it computes the report with.

    Attributes:
        levels: (K,) sweep levels (counts).
        r_sense: sense resistor (Ω).
        r_shunt: X drive shunt (Ω).
        r_x, r_y, r_lead: nominal plate and lead resistances (Ω).
    """

    levels: FloatArray
    r_sense: float
    r_shunt: float
    r_x: float
    r_y: float
    r_lead: float


def sweep_constants(sweep: SweepParameters, electrical: ElectricalParameters) -> SweepConstants:
    """The :class:`SweepConstants` of a sweep on a board with nominal ``electrical``."""
    return float_fields(SweepConstants, sweep, electrical, levels=sweep.level_counts())


def report_channels(
    reads: npt.ArrayLike,
    sweep: SweepParameters,
    electrical: ElectricalParameters,
    zero: npt.ArrayLike | None = None,
) -> FloatArray:
    """The firmware's report: six channels from one frame's ADC conversions (unrounded).

    Per pad, with ``s_k`` the levels and ``A`` the conversions in the order
    ``N₋(s₀), N₊(s₀), …, N₋(s_{K−1}), N₊(s_{K−1}), X+, N₋(diff), N₊(diff)``, less the
    Y nodes' ADC offsets ``z₋``, ``z₊``: ``i±_k = (s_k − N±_k + z±)/r_s``,
    ``I_k = i₋_k + i₊_k``; the least-squares line ``I = m·(s − s*)``;
    ``ρ = Σ i₊_k I_k / Σ I_k²``; ``ξ = fold(s*/4096)`` and
    ``r_yb = fold(ρ·(2r_s + r_y,tot) − r_s)``, folded into the physical range
    ``[r_lead, r_tot − r_lead]`` (ξ into ``[r_lead/r_x,tot, 1 − r_lead/r_x,tot]``) by
    reflection at its ends — clipping would pin the noisy estimates of an untouched or
    barely touched pad to a constant, which the host's stuck-channel check reports as a
    fault; ``r_t = 1/m − r_xb‖r_xt − a‖b`` (``10⁹`` Ω when ``m`` ≤ 10⁻⁹ S, ≥ 1 Ω);
    then ``x = 4096·ξ``, ``y = 4096·r_yb/r_y,tot``, ``z1 = 4096·r_xb/(r_yt + r_t + r_xb)``,
    ``z2 = 4096·(r_t + r_xb)/(r_yt + r_t + r_xb)``, ``ix = 4096 − A_X+``,
    ``iy = 4096·r_s/(r_s + R_y)`` with ``R_y = (N₊ − N₋)/I_diff``,
    ``I_diff = (4096 − N₊)/r_s`` (0 when ``4096 − N₊ < 8`` counts: no current, open) —
    the sense resistor as the shunt: nominally 1517 counts, 2.25× that with the layer
    shorted, and ≈ 2 LSB of noise, so the host's stuck-channel check (10 equal values)
    does not trip on it (with a 100 Ω shunt its noise was 0.5 LSB and it did).

    **Auto-zero** (in :meth:`PaperSkin.step` and the firmware, not here): an ADC offset
    δ on the Y nodes reads as a current 2δ/r_s at every level and moves the null by
    ``2δ/(m·r_s)`` — 230 counts for 3 LSB at 0.5 N. The slope ``m`` does not see offsets,
    so while ``m < M_IDLE`` (2·10⁻⁶ S, untouched) each node's offset follows
    ``z ← z + (mean_k(N_k − s_k) − z)/64``, frozen while the pad is touched.

    Compiled (:func:`safetouch.skin.paper_readout_kernels.report`, the same helper as
    :meth:`PaperSkin.step`); ``firmware/safetouch_board.py`` does the same in MicroPython.

    Args:
        reads: (P, 2K + 3) conversions (counts).
        sweep: the sweep the conversions were taken with.
        electrical: the nominal electrical values the firmware assumes.
        zero: (P, 2) the Y− and Y+ nodes' ADC offsets (counts) to subtract; zeros if None.

    Returns:
        (P, 6) channels (counts, not rounded or clipped).
    """
    a = np.asarray(reads, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != sweep.reads:
        raise SkinError(f"reads: expected shape (P, {sweep.reads}), got {a.shape}")
    if zero is None:
        z = np.zeros((a.shape[0], 2))
    else:
        z = np.array(zero, dtype=np.float64, order="C")  # a copy: report_channels is pure
        if z.shape != (a.shape[0], 2):
            raise SkinError(f"zero: expected shape ({a.shape[0]}, 2), got {z.shape}")
    out = np.empty((a.shape[0], N_CHANNELS))
    jit.kernels(_KERNELS).report(
        np.ascontiguousarray(a), tuple(sweep_constants(sweep, electrical)), z, False, out
    )
    return out


class PaperSkin(SimulatedSkin):
    """The pads of one board read out as in the paper: upper layer across 0 / V_ref, lower
    layer swept by the microcontroller (see the module docstring for the circuit).

    Same part-to-part truth, foam, hysteresis, creep, drift, noise and faults as
    :class:`SimulatedSkin` (which it extends); the noise σ and the ADC offset drift apply
    to each of the ``2K + 3`` conversions per pad instead of to each channel. ``open``
    cuts the Y+ or X+ electrode from the foam, ``short`` bridges a layer's electrodes
    (the foam between them bypassed), ``stuck`` / ``saturated`` act on the reported
    channel.

    Args:
        pad_count: as :class:`SimulatedSkin`; ``board`` its keyword arguments (rate_hz,
            seed, electrical, foam, noise).
        sweep: the sweep (levels, DAC bits, sense resistor).
    """

    iy_overcurrent: float = 3000.0
    """``iy`` above which a board flags ``PAD_OVERCURRENT`` (Y layer below ~365 Ω; the
    4-wire board's limit is 1000 counts for both currents)."""

    def __init__(
        self, pad_count: int, *, sweep: SweepParameters | None = None, **board: Any
    ) -> None:
        super().__init__(pad_count, **board)  # rate_hz, seed, electrical, foam, noise
        self.sweep = sweep or SweepParameters()
        self._sweep_k = sweep_constants(self.sweep, self.electrical)
        self._reads = np.empty((pad_count, self.sweep.reads))
        self.zero = np.zeros((pad_count, 2))
        """(P, 2) the auto-zero's estimate of the Y− and Y+ nodes' ADC offsets (counts)."""
        self._packed_paper = (*self._packed, tuple(self._sweep_k), self.zero)
        self._paper_noise = self._noise_stream(self.sweep.reads)
        jit.warm_up(_KERNELS)

    @property
    def last_reads(self) -> FloatArray:
        """(P, 2K + 3) the ADC conversions of the last :meth:`step` (counts, a view)."""
        return self._reads

    def step(self, u: npt.ArrayLike, v: npt.ArrayLike, force: npt.ArrayLike) -> np.ndarray:
        """Sweep every pad once and report its six channels.

        Per pad: F_eff from hysteresis and creep (as :meth:`SimulatedSkin.step`), contact
        conductance ``g = 1/r_t(F_eff) + g_leak(t)``; the node voltages of the module
        docstring at each level ``s_k`` (``d₋ = d₊ = s_k``), the X+ terminal
        ``4096·R_x/(r_shunt + R_x)`` (``R_x = 2r_lead + r_x``; 4096 when X+ is open) and
        the differential step (``d₋ = 0``, ``d₊ = 4096``); to each conversion its ADC
        offset drift and noise, then 12-bit rounding and clipping (:attr:`last_reads`);
        then :func:`report_channels` with the auto-zero offsets :attr:`zero` (updated
        while a pad sees no current), rounded and clipped, and stuck / saturated faults.
        Compiled (:mod:`~safetouch.skin.paper_readout_kernels`).

        Args:
            u, v: (P,) or scalar touch position, [0, 1].
            force: (P,) or scalar normal force (N); 0 = untouched.

        Returns:
            (P, 6) uint16 channels, order :data:`~safetouch.skin.pad_model.CHANNELS`.
        """
        return self._frame(u, v, force, self._paper_noise)

    def _sample(self, *frame: Any) -> int:
        """The compiled sweep (:func:`~safetouch.skin.paper_readout_kernels.sample`) of the
        ``frame`` that :meth:`SimulatedSkin._sample` takes (u, v, force, the noise block and
        row, noise on, out)."""
        u, v, force, block, row, noise, out = frame
        k = jit.kernels(_KERNELS)
        p = self._packed_paper
        return int(k.sample(u, v, force, *p, block, row, noise, self.t, self.dt, self._reads, out))

    def node_voltages(
        self, pad: int, u: float, v: float, force: float, d_minus: float, d_plus: float
    ) -> tuple[float, float, float]:
        """Noise-free voltages (counts, unclipped) at pad ``pad``'s ADC inputs ``N₋``,
        ``N₊`` and X+ for DAC outputs ``d₋``, ``d₊`` (counts) and a static touch (no
        hysteresis or creep; leakage at its mean) — what a stand-in ADC reads.
        Faults injected with :meth:`inject_fault` apply (open, short)."""
        self._check_pad(pad)
        f = float(force)
        if not (f >= 0.0 and np.isfinite(f)):
            raise SkinError(f"force = {force!r}: must be a finite force ≥ 0 N")
        pc, s = self._pad, self._s
        out = np.empty(3)
        jit.kernels(_KERNELS).nodes(
            float(d_minus),
            float(d_plus),
            min(max(float(u), 0.0), 1.0),
            min(max(float(v), 0.0), 1.0),
            f,
            float(pc.r_c[pad]),
            float(pc.r_x[pad]),
            float(pc.r_y[pad]),
            float(pc.r_lead[pad]),
            float(pc.a_x[pad]),
            float(pc.a_y[pad]),
            bool(s.open_x[pad]),
            bool(s.open_y[pad]),
            bool(s.short_x[pad]),
            bool(s.short_y[pad]),
            tuple(self._board),
            tuple(self._sweep_k),
            out,
        )
        return float(out[0]), float(out[1]), float(out[2])


def check_readout(readout: str) -> str:
    """``readout`` if it names a read-out of :data:`READOUTS`, else a SkinError naming it."""
    if readout not in READOUTS:
        raise SkinError(f"readout = {readout!r}: expected one of {READOUTS}")
    return readout


def make_skin(
    readout: str,
    pad_count: int,
    *,
    rate_hz: float = 1000.0,
    seed: int = 0,
    noise: bool = True,
    electrical: ElectricalParameters | None = None,
    foam: FoamParameters | None = None,
) -> SimulatedSkin:
    """The board model of ``readout`` (``"four_wire"`` → :class:`SimulatedSkin`,
    ``"paper"`` → :class:`PaperSkin` with the default sweep)."""
    cls = PaperSkin if check_readout(readout) == "paper" else SimulatedSkin
    return cls(pad_count, rate_hz=rate_hz, seed=seed, noise=noise, electrical=electrical, foam=foam)


def calibration_electrical(
    readout: str, electrical: ElectricalParameters | None = None
) -> ElectricalParameters:
    """The electrical values a calibration of ``readout`` declares (the paper's with the
    ADC load removed, :data:`UNLOADED_R_IN`)."""
    el = electrical or ElectricalParameters()
    return replace(el, r_in=UNLOADED_R_IN) if check_readout(readout) == "paper" else el


def nominal_calibration(
    pad_count: int, readout: str = DEFAULT_READOUT, rate_hz: float = 1000.0
) -> SkinCalibration:
    """:meth:`SkinCalibration.nominal <safetouch.skin.calibration.SkinCalibration.nominal>`
    for either read-out: fitted on a noise-free board model with nominal parts."""
    if check_readout(readout) == "four_wire":
        return SkinCalibration.nominal(pad_count, rate_hz)
    skin = make_skin(readout, pad_count, rate_hz=rate_hz, noise=False)
    samples = simulate_reference_samples(skin, positions=5, repeats=1)
    return fit_calibration(samples, calibration_electrical(readout))
