"""Physics of one skin pad: two orthogonal layers of conductive foam read like a 4-wire
resistive panel (paper §2.1; TI TSC2046 scheme, ``references.md`` §2).

Each pad has an **X layer** (upper foam, electrodes X− at u = 0 and X+ at u = 1, driven
across 0 V / V_ref) and a **Y layer** (lower foam, electrodes Y− at v = 0 and Y+ at
v = 1, driven by the microcontroller). u runs around the cuff (φ direction) and v along
the cuff axis, both in [0, 1]. Pressing joins the layers through a force-dependent
contact resistance ``r_t``. Per frame the board samples six 12-bit channels per pad
(:data:`CHANNELS`):

====  ===========================================================================
x     X layer driven, voltage at the contact read through the Y layer (position u)
y     Y layer driven, voltage at the contact read through the X layer (position v)
z1    Y+ driven, X− grounded, voltage at X+ (TSC2046 Z1)
z2    Y+ driven, X− grounded, voltage at Y− (TSC2046 Z2)
ix    X layer drive current, as the voltage over a shunt (electrode continuity)
iy    Y layer drive current, as the voltage over a shunt
====  ===========================================================================

Circuit (resistances in Ω, counts are 4096·V/V_ref before clipping to [0, 4095]):

* ``r_xb = r_lead + r_x·f_x(u)`` contact → X−, ``r_xt = r_lead + r_x·(1 − f_x(u))``
  contact → X+; ``f_x(u) = u + a_x·sin(πu)`` models non-uniform foam (same for Y).
* ``x = 4096·r_xb/(r_xb + r_xt) · R_in/(R_in + r_xb‖r_xt + r_t + r_yt)`` (the divider
  along the electrode pair, loaded by the contact resistance and the ADC input R_in).
* ``z1 = 4096·r_xb/(r_yt + r_t + r_xb)``, ``z2 = 4096·(r_t + r_xb)/(r_yt + r_t + r_xb)``,
  so ``r_t = r_xb·(z2/z1 − 1)`` (TSC2046).
* ``ix = 4096·r_shunt/(r_shunt + 2·r_lead + r_x)``.

Foam contact resistance versus force (an FSR-like power law, *(widely cited, verify)*
values after the Interlink FSR 400 figures; every number is a field of
:class:`FoamParameters`)::

    r_t(F) = r_series + r_c · (F_eff / 1 N)^(−β)          (F_eff > 0)
    g_t = 1 / r_t + g_leak(t)                              (leakage in parallel)

with ``F_eff`` the force after **hysteresis** (an asymmetric play operator:
``F_h = clip(F_h_prev, F, F·(1 + h))`` — on loading the reading follows the force, on
unloading it stays up to ``h`` higher, FSR ≈ +10 %) and **creep** under static load
(``F_eff = F_h·(1 + c·log10(1 + t_load/τ_c))``, FSR < 5 % per decade). **Slow drift**:
the leakage conductance and each channel's ADC offset vary sinusoidally over minutes.
**Noise**: Gaussian, σ in LSB, then 12-bit quantisation and clipping.

Faults (:class:`PadFault`): ``open`` (a layer's drive electrode disconnected),
``short`` (a layer's two electrodes shorted), ``stuck`` (a channel frozen at its last
value), ``saturated`` (a channel at full scale).

The pads of one board, with their variation, drift, noise and faults, sampled through the
compiled kernels: :class:`~safetouch.skin.simulated_skin.SimulatedSkin`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import SkinError
from safetouch.skin.kernel_records import (
    BoardConstants,
    SkinState,
    float_fields,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

CHANNELS: tuple[str, ...] = ("x", "y", "z1", "z2", "ix", "iy")
"""Raw channel order of a pad in a frame."""
N_CHANNELS = len(CHANNELS)
ADC_MAX = 4095
"""Largest 12-bit ADC count."""
ADC_SCALE = 4096.0
"""Counts per V_ref (the ADC's full scale, 2¹²)."""
_KERNELS = "safetouch.skin.pad_model_kernels"
_BOARD_KERNELS = "safetouch.skin.board_kernels"

FaultKind = Literal["open", "short", "stuck", "saturated"]
FAULT_KINDS: tuple[str, ...] = ("open", "short", "stuck", "saturated")


@dataclass(frozen=True)
class Touch:
    """A touch on one pad.

    Attributes:
        u: position across the pad (around the cuff), in [0, 1].
        v: position along the pad (along the cuff axis), in [0, 1].
        force: normal force (N), ≥ 0; 0 means no touch.
    """

    u: float
    v: float
    force: float

    def __post_init__(self) -> None:
        for name in ("u", "v"):
            val = getattr(self, name)
            if not (0.0 <= val <= 1.0):
                raise SkinError(f"Touch.{name} = {val!r}: must lie in [0, 1]")
        if not (self.force >= 0.0 and np.isfinite(self.force)):
            raise SkinError(f"Touch.force = {self.force!r}: must be a finite force ≥ 0 N")


@dataclass(frozen=True)
class ElectricalParameters:
    """Nominal electrical values of a pad and its board (Ω).

    Attributes:
        r_x: X foam layer resistance between its electrodes (Ω).
        r_y: Y foam layer resistance between its electrodes (Ω).
        r_lead: lead + electrode resistance of each electrode (Ω).
        r_in: effective ADC input resistance to ground (Ω).
        r_shunt: drive-current shunt (Ω).
    """

    r_x: float = 1000.0
    r_y: float = 1500.0
    r_lead: float = 100.0
    r_in: float = 5.0e6
    r_shunt: float = 100.0


@dataclass(frozen=True)
class FoamParameters:
    """The foam's contact-resistance curve, hysteresis, creep and drift.

    Attributes:
        r_c: contact resistance at 1 N (Ω).
        beta: power-law exponent of resistance versus force (–).
        r_series: resistance the contact never goes below (Ω).
        g_leak: untouched leakage conductance between the layers (S).
        hysteresis: unloading excess ``h`` of the play operator (fraction, FSR ≈ 0.10).
        creep: creep per decade of load time (fraction, FSR < 0.05).
        creep_tau: creep time constant (s).
        leak_drift: relative amplitude of the leakage drift (fraction).
        drift_period: period of the slow drifts (s).
        offset_drift_lsb: amplitude of each channel's ADC offset drift (LSB).
        noise_lsb: electrical noise σ per channel (LSB).
        part_spread: part-to-part spread of ``r_c`` (fraction, FSR ±6 %).
        plate_spread: part-to-part spread of the plate resistances (fraction).
        nonlinearity: amplitude ``a`` of the layers' non-uniformity ``u + a·sin(πu)``.
    """

    r_c: float = 20_000.0
    beta: float = 0.9
    r_series: float = 150.0
    g_leak: float = 2.0e-8
    hysteresis: float = 0.10
    creep: float = 0.03
    creep_tau: float = 1.0
    leak_drift: float = 0.5
    drift_period: float = 240.0
    offset_drift_lsb: float = 3.0
    noise_lsb: float = 3.0
    part_spread: float = 0.06
    plate_spread: float = 0.10
    nonlinearity: float = 0.03


def contact_resistance(force: npt.ArrayLike, foam: FoamParameters) -> FloatArray:
    """Foam contact resistance for an effective force.

    ``r_t = r_series + r_c·(F/1 N)^(−β)``; infinite for F ≤ 0.

    Args:
        force: (...) effective force (N).
        foam: the foam curve.

    Returns:
        (...) contact resistance (Ω); ``inf`` where there is no contact.

    Compiled: the foam curve of :meth:`SimulatedSkin.step`
    (:mod:`~safetouch.skin.pad_model_kernels`).
    """
    f = np.asarray(force, dtype=np.float64)
    flat = np.ascontiguousarray(f.reshape(-1))
    out = np.empty(flat.shape[0])
    jit.kernels(_KERNELS).contact_resistance(
        flat, float(foam.r_series), float(foam.r_c), float(foam.beta), out
    )
    return out.reshape(f.shape)


def force_for_resistance(r_t: npt.ArrayLike, foam: FoamParameters) -> FloatArray:
    """Inverse of :func:`contact_resistance`: the force giving contact resistance r_t (N).

    Args:
        r_t: (...) contact resistance (Ω), > ``r_series``.
        foam: the foam curve.

    Returns:
        (...) force (N); 0 where ``r_t`` is infinite.
    """
    r = np.asarray(r_t, dtype=np.float64)
    excess = np.maximum(r - foam.r_series, 1e-9)
    return np.where(np.isfinite(r), np.power(excess / foam.r_c, -1.0 / foam.beta), 0.0)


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
        (P, 6) counts as floats (not clipped), channel order :data:`CHANNELS` (inputs of
        any broadcastable shape S give (*S, 6)).

    Compiled: the dividers of :meth:`SimulatedSkin.step`
    (:mod:`~safetouch.skin.pad_model_kernels`); ``g_t`` is floored at 1e-15 S.
    """
    arrays = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (u, v, g_t, r_x, r_y, r_lead, a_x, a_y))
    )
    shape = arrays[0].shape
    flat = [np.array(a, order="C").reshape(-1) for a in arrays]  # writable copies
    out = np.empty((flat[0].shape[0], N_CHANNELS))
    jit.kernels(_KERNELS).ideal_channels(*flat, float(r_in), float(r_shunt), out)
    return out.reshape(*shape, N_CHANNELS)


@dataclass(frozen=True)
class PadFault:
    """A fault injected into one pad of a :class:`SimulatedSkin`.

    Attributes:
        kind: ``open`` / ``short`` (need ``layer``), ``stuck`` / ``saturated`` (need
            ``channel``).
        layer: ``"x"`` or ``"y"`` for electrode faults.
        channel: channel name from :data:`CHANNELS` for channel faults.
    """

    kind: str
    layer: str | None = None
    channel: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise SkinError(f"fault kind {self.kind!r}: expected one of {FAULT_KINDS}")
        if self.kind in ("open", "short") and self.layer not in ("x", "y"):
            raise SkinError(f"{self.kind} fault needs layer 'x' or 'y', got {self.layer!r}")
        if self.kind in ("stuck", "saturated") and self.channel not in CHANNELS:
            raise SkinError(
                f"{self.kind} fault needs a channel in {CHANNELS}, got {self.channel!r}"
            )

    @staticmethod
    def parse(text: str) -> PadFault:
        """Parse ``kind:target``, e.g. ``open:x``, ``short:y``, ``stuck:z1``, ``saturated:ix``."""
        kind, _, target = text.partition(":")
        if kind in ("open", "short"):
            return PadFault(kind, layer=target or None)
        return PadFault(kind, channel=target or None)


def board_constants(foam: FoamParameters, electrical: ElectricalParameters) -> BoardConstants:
    """The :class:`BoardConstants` of a foam and a board (``r_in`` from the board)."""
    return float_fields(BoardConstants, foam, electrical)


def new_skin_state(pad_count: int) -> SkinState:
    """The state of an unloaded, fault-free board of ``pad_count`` pads."""
    p = pad_count
    return SkinState(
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
