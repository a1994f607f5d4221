"""A stand-in for MicroPython's ``machine`` module, backed by the paper read-out's pad model.

``Pin``, ``ADC``, ``DAC`` and ``UART`` with the methods the reference firmware calls
(``ADC.read_u16``/``atten``, ``DAC.write``, ``UART.write``). They act on the current
:class:`Bench`: the two sweep DACs' codes and each ADC pin's place in the wiring (pad,
node). An ADC conversion is the node voltage of
:meth:`safetouch.skin.paper_readout.PaperSkin.node_voltages` for the bench's touch on
that pad, plus Gaussian noise, rounded and clipped to 12 bits; what the UART writes goes
to the bench's ``sink`` (a bytearray or a file descriptor such as a pty master).

:class:`FourWireBench` is the bench of a board wired for the 4-wire (TSC2046) read-out:
its GPIOs drive the pads' electrodes (high, low or high impedance) and a conversion is
the channel of :func:`safetouch.skin.pad_model.ideal_channels` that this drive and this
electrode measure (x at Y+ with the X layer driven, …); any other drive is an error.

Install with :func:`install` (puts this module at ``sys.modules["machine"]`` and makes a
bench current); each test builds its own bench.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field

import numpy as np

from safetouch.skin.pad_model import ADC_MAX, ADC_SCALE, contact_resistance, ideal_channels
from safetouch.skin.paper_readout import PaperSkin
from safetouch.skin.simulated_skin import SimulatedSkin


@dataclass
class Bench:
    """The board's analogue world: pads, wiring, touches, DAC outputs, the UART's sink.

    Attributes:
        skin: the pads' physics (part truth, faults).
        wiring: ADC pin → (pad, node) with node 0 = Y−, 1 = Y+, 2 = X+.
        dac_pins: (Y− DAC pin, Y+ DAC pin).
        dac_bits: DAC resolution.
        noise_lsb: σ of each conversion (LSB).
        sink: where UART writes go (bytearray, or an int file descriptor).
        touches: pad → (u, v, force); untouched pads are absent.
    """

    skin: PaperSkin | SimulatedSkin
    wiring: dict[int, tuple[int, int]]
    dac_pins: tuple[int, int]
    dac_bits: int = 8
    noise_lsb: float = 3.0
    seed: int = 0
    sink: bytearray | int = field(default_factory=bytearray)
    touches: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    codes: dict[int, int] = field(default_factory=dict)
    conversions: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def dac_counts(self, pin: int) -> float:
        return self.codes.get(pin, 0) * ADC_SCALE / ((1 << self.dac_bits) - 1)

    def convert(self, pin: int) -> int:
        """One 12-bit conversion at ADC pin ``pin``."""
        pad, node = self.wiring[pin]
        u, v, f = self.touches.get(pad, (0.5, 0.5, 0.0))
        assert isinstance(self.skin, PaperSkin)
        volts = self.skin.node_voltages(
            pad, u, v, f, self.dac_counts(self.dac_pins[0]), self.dac_counts(self.dac_pins[1])
        )[node]
        self.conversions += 1
        if self.noise_lsb:
            volts += self.rng.normal(0.0, self.noise_lsb)
        return int(min(max(round(volts), 0), ADC_MAX))

    def write(self, data: bytes) -> int:
        if isinstance(self.sink, int):
            view = memoryview(data)
            while view:
                view = view[os.write(self.sink, view) :]
        else:
            self.sink += data
        return len(data)


#: (X+, X−, Y+, Y−) drive (1 high, 0 low, None high impedance) → the channel read at
#: each sensed electrode (0 X+, 1 X−, 2 Y+, 3 Y−): the TSC2046 measurements.
FOUR_WIRE_MEASUREMENTS: dict[tuple[int | None, ...], dict[int, int]] = {
    (1, 0, None, None): {2: 0, 1: 4},  # X layer driven: x at Y+, ix over the X− shunt
    (None, None, 1, 0): {0: 1, 3: 5},  # Y layer driven: y at X+, iy over the Y− shunt
    (None, 0, 1, None): {0: 2, 3: 3},  # Y+ → X−: z1 at X+, z2 at Y−
}


@dataclass
class FourWireBench(Bench):
    """A 4-wire board's bench: ``skin`` a :class:`SimulatedSkin` (its nominal electrical
    values and foam), ``wiring`` maps each ADC pin to (pad, electrode), ``drive`` each
    pad's four drive GPIOs (X+, X−, Y+, Y−); ``levels`` holds each GPIO's state; no DACs."""

    drive: tuple[tuple[int, ...], ...] = ()
    levels: dict[int, int | None] = field(default_factory=dict)

    def channels(self, pad: int) -> np.ndarray:
        """The six noise-free counts of pad ``pad`` under its touch (static, nominal)."""
        u, v, f = self.touches.get(pad, (0.5, 0.5, 0.0))
        sk, el = self.skin, self.skin.electrical
        g = self.skin.foam.g_leak + (1.0 / float(contact_resistance(f, sk.foam)) if f else 0.0)
        ch = ideal_channels(
            u, v, g, r_x=el.r_x, r_y=el.r_y, r_lead=el.r_lead, r_in=el.r_in, r_shunt=el.r_shunt
        )
        return np.asarray(ch, float).reshape(-1)

    def convert(self, pin: int) -> int:
        pad, electrode = self.wiring[pin]
        state = tuple(self.levels.get(g) for g in self.drive[pad])
        if state == (None, None, None, None):
            volts = 0.0
        else:
            measured = FOUR_WIRE_MEASUREMENTS.get(state, {})
            if electrode not in measured:
                raise AssertionError(
                    f"pad {pad}: electrode {electrode} converted under drive {state}: "
                    "not a 4-wire measurement"
                )
            volts = float(self.channels(pad)[measured[electrode]])
        self.conversions += 1
        if self.noise_lsb:
            volts += self.rng.normal(0.0, self.noise_lsb)
        return int(min(max(round(volts), 0), ADC_MAX))


_bench: Bench | None = None


def install(bench: Bench) -> Bench:
    """Make ``bench`` current and this module importable as ``machine``."""
    global _bench
    _bench = bench
    sys.modules["machine"] = sys.modules[__name__]
    return bench


def uninstall() -> None:
    global _bench
    _bench = None
    sys.modules.pop("machine", None)


def _current() -> Bench:
    if _bench is None:
        raise RuntimeError("fake_machine: no bench installed")
    return _bench


class Pin:
    IN = 1
    OUT = 3

    def __init__(self, id: int, mode: int | None = None, *, value: int | None = None) -> None:
        self.id = id
        self.mode = mode
        if mode is not None:
            self.init(mode, value=value)

    def init(self, mode: int, *, value: int | None = None) -> None:
        """Output (``value`` 0/1) or input (high impedance) on a 4-wire bench's GPIO."""
        self.mode = mode
        bench = _current()
        if isinstance(bench, FourWireBench):
            bench.levels[self.id] = (1 if value else 0) if mode == Pin.OUT else None


class ADC:
    ATTN_0DB = 0
    ATTN_11DB = 3

    def __init__(self, pin: Pin, atten: int | None = None) -> None:
        if pin.id not in _current().wiring:
            raise ValueError(f"pin {pin.id} is not wired to a pad")
        self.pin = pin.id
        self._atten = atten

    def atten(self, value: int) -> None:
        self._atten = value

    def read_u16(self) -> int:
        """The conversion scaled to 16 bits, as MicroPython's ``read_u16``."""
        return _current().convert(self.pin) << 4


class DAC:
    def __init__(self, pin: Pin) -> None:
        if pin.id not in _current().dac_pins:
            raise ValueError(f"pin {pin.id} has no DAC")
        self.pin = pin.id

    def write(self, value: int) -> None:
        if not 0 <= value < (1 << _current().dac_bits):
            raise ValueError(f"DAC value {value} out of range")
        _current().codes[self.pin] = value


class UART:
    def __init__(
        self, id: int, baudrate: int = 115200, tx: int | None = None, rx: int | None = None
    ) -> None:
        self.id = id
        self.baudrate = baudrate

    def write(self, data: bytes) -> int:
        return _current().write(data)
