"""safetouch skin board — reference firmware (MicroPython, ESP32).

Two read-outs, as the host models them (``safetouch.skin.paper_readout.READOUTS``; the
choice and its reasons: ``docs/skin.md``, "The two read-outs"); ``SCHEME`` (or
``Board(scheme=...)``) picks the one the board is wired for:

``"four_wire"`` (the default, as the host's default board model ``SimulatedSkin``): the
TSC2046 scheme of ``safetouch.skin.pad_model``. Each electrode (X+, X−, Y+, Y−) of a pad
is driven by a GPIO (high, low, or an input = high impedance), each X−/Y− through the
drive shunt, and sensed by an ADC input. Three drive phases per pad: the X layer across
V_ref/GND (x at Y+, ix over the X− shunt), the Y layer (y at X+, iy over the Y− shunt),
Y+ to X− (z1 at X+, z2 at Y−). The six raw counts go out as the channels; the host's
calibration turns them into position and force.

``"paper"``: the paper's read-out (Iossifidis, §2.1): each pad's upper foam layer sits across
0 V / V_ref (X− to GND, X+ to V_ref through a shunt); both electrodes of its lower layer
are driven by the microcontroller, each through a sense resistor, from the ESP32's two
DACs, which step the lower layer through a voltage sweep. Where the sweep matches the
upper layer's voltage at the pressure point no current flows (the null: position u); the
share of the current through Y+ gives v, the slope of the current against the sweep the
contact resistance (force). The board sends one frame per period in the format of
``docs/skin-protocol.md`` (version 1), the six channels in their 4-wire meaning, so the
host's ``FrameDecoder``/``TouchDecoder`` read it unchanged. The host-side model of this
procedure is ``safetouch.skin.paper_readout`` (``report_channels`` computes the same
report; the tests check that the two agree). Wiring, flashing: ``firmware/README.md``.

Runs unchanged under CPython on the host with ``tests/firmware/fake_machine.py`` in place of
MicroPython's ``machine`` module.
"""

import struct

from machine import ADC, DAC, UART, Pin

try:
    from time import sleep_us, ticks_add, ticks_diff, ticks_us
except ImportError:  # CPython (host tests): the same clock from the standard library
    import time as _time

    def ticks_us():
        return _time.perf_counter_ns() // 1000

    def ticks_add(a, b):
        return a + b

    def ticks_diff(a, b):
        return a - b

    def sleep_us(us):
        if us > 0:
            _time.sleep(us / 1e6)


SCHEME = "four_wire"
"""The read-out the board is wired for: "four_wire" or "paper"."""
SCHEMES = ("four_wire", "paper")

# -- wiring, four_wire (ESP32-DevKitC, two pads; pad 1 senses on ADC2: no Wi-Fi) ------------
X_PLUS, X_MINUS, Y_PLUS, Y_MINUS = 0, 1, 2, 3
"""Electrode indices in the rows of ``FOUR_WIRE_PADS``."""
FOUR_WIRE_PADS = (
    ((18, 19, 21, 22), (32, 33, 34, 35)),
    ((23, 27, 14, 13), (36, 39, 4, 2)),
)
"""Per pad: the drive GPIOs and the ADC inputs of its X+, X−, Y+, Y− electrodes."""
FOUR_WIRE_PHASES = (
    ((1, 0, None, None), ((Y_PLUS, 0), (X_MINUS, 4))),
    ((None, None, 1, 0), ((X_PLUS, 1), (Y_MINUS, 5))),
    ((None, 0, 1, None), ((X_PLUS, 2), (Y_MINUS, 3))),
)
"""The TSC2046 sequence: per phase the drive of X+, X−, Y+, Y− (1 high, 0 low, None high
impedance) and the (electrode, channel) conversions, channels x, y, z1, z2, ix, iy."""
FOUR_WIRE_OVERCURRENT = 1000
"""ix or iy above this (a shorted layer) sets PAD_OVERCURRENT, as the host's board model."""

# -- wiring, paper (ESP32-DevKitC; ADC1 pins only: ADC2 is unusable while Wi-Fi runs) -------
DAC_Y_MINUS = 25
"""GPIO25 = DAC1 → op-amp buffer → one R_SENSE per pad → that pad's Y− electrode."""
DAC_Y_PLUS = 26
"""GPIO26 = DAC2 → op-amp buffer → one R_SENSE per pad → that pad's Y+ electrode."""
PADS = ((32, 33, 34), (35, 36, 39))
"""Per pad the ADC1 inputs at its Y− node, Y+ node and X+ terminal (after the shunt).
X− of every pad goes to GND, the X shunts to the 3.3 V reference."""
UART_ID = 2
UART_TX = 17
UART_RX = 16
BAUD = 2000000

# -- read-out constants (safetouch.skin: ElectricalParameters, SweepParameters defaults) ---
R_X = 1000.0
R_Y = 1500.0
R_LEAD = 100.0
R_SHUNT = 100.0
R_SENSE = 1000.0
LEVELS = 16
DAC_BITS = 8
SWEEP_LOW = 0.0625
SWEEP_HIGH = 0.9375
SETTLE_US = 20
"""Wait after each DAC step before converting (foam + cable RC)."""
RATE_HZ = 250
"""Frames per second: 2·16 + 3 conversions per pad at ~30 µs each in MicroPython."""
FOUR_WIRE_RATE_HZ = 1000
"""Frames per second, four_wire: 3 drive phases and 6 conversions per pad (~0.5 ms)."""

# -- protocol (docs/skin-protocol.md) ---------------------------------------------------------
SYNC = b"\xa5\x5a"
VERSION = 1
ADC_SCALE = 4096.0
ADC_MAX = 4095
R_T_MAX = 1.0e9
NO_CURRENT = 8.0
M_IDLE = 2.0e-6
IY_OVERCURRENT = 3000
"""iy above this (Y layer below ~365 Ω: shorted) sets PAD_OVERCURRENT."""
ZERO_ALPHA = 1.0 / 64.0


def _crc_table():
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data, crc=0xFFFF):
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF): ``crc16(b"123456789") == 0x29B1``."""
    t = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ t[((crc >> 8) ^ b) & 0xFF]
    return crc


def encode_frame(seq, stamp_us, channels, status=0, pad_status=None):
    """One protocol frame (bytes) from ``channels``, a list of six-int lists per pad."""
    n = len(channels)
    body = bytearray(struct.pack("<BBHIH", VERSION, n, seq & 0xFFFF, stamp_us & 0xFFFFFFFF, status))
    for ch in channels:
        body += struct.pack("<6H", *ch)
    body += bytes(pad_status or bytes(n))
    return SYNC + body + struct.pack("<H", crc16(body))


def sweep_levels():
    """The sweep's DAC codes and their voltages in ADC counts (V_ref = 4096)."""
    full = (1 << DAC_BITS) - 1
    codes = []
    for k in range(LEVELS):
        frac = SWEEP_LOW + k * (SWEEP_HIGH - SWEEP_LOW) / (LEVELS - 1)
        codes.append(round(frac * full))
    return codes, [c * ADC_SCALE / full for c in codes]


def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


def _fold(x, lo, hi):
    """``x`` reflected into [lo, hi] at its ends (identity inside): a noisy estimate
    outside the physical range stays noisy instead of sticking to the bound."""
    w = hi - lo
    t = (x - lo) % (2.0 * w)
    return lo + (t if t <= w else 2.0 * w - t)


def report(reads, levels, zero=None):
    """The six channels (floats) of one pad's conversions ``reads`` (2·LEVELS + 3): the
    sweep's line ``I = m·(s − s*)``, the Y+ share ``ρ``, the contact resistance, as
    ``safetouch.skin.paper_readout.report_channels``. ``zero`` is the pad's auto-zero
    state ``[z₋, z₊]`` (the Y nodes' ADC offsets, counts): subtracted, and updated in
    place while the pad sees no current."""
    k_count = len(levels)
    r_xtot = 2 * R_LEAD + R_X
    r_ytot = 2 * R_LEAD + R_Y
    z_minus, z_plus = zero if zero is not None else (0.0, 0.0)
    ms = 0.0
    mi = 0.0
    for k in range(k_count):
        ms += levels[k]
        mi += (levels[k] - reads[2 * k] + z_minus) / R_SENSE
        mi += (levels[k] - reads[2 * k + 1] + z_plus) / R_SENSE
    ms /= k_count
    mi /= k_count
    sxx = sxy = spi = sii = 0.0
    for k in range(k_count):
        i_minus = (levels[k] - reads[2 * k] + z_minus) / R_SENSE
        i_plus = (levels[k] - reads[2 * k + 1] + z_plus) / R_SENSE
        i_tot = i_minus + i_plus
        sxx += (levels[k] - ms) ** 2
        sxy += (levels[k] - ms) * (i_tot - mi)
        spi += i_plus * i_tot
        sii += i_tot * i_tot
    m = sxy / sxx
    lo_x = R_LEAD / r_xtot
    xi = _fold((ms - mi / m) / ADC_SCALE if m != 0.0 else 0.5, lo_x, 1.0 - lo_x)
    rho = spi / sii if sii > 0.0 else 0.5
    r_yb = _fold(rho * (2.0 * R_SENSE + r_ytot) - R_SENSE, R_LEAD, r_ytot - R_LEAD)
    r_xb = xi * r_xtot
    r_xt = r_xtot - r_xb
    r_yt = r_ytot - r_yb
    ya = R_SENSE + r_yb
    yb = R_SENSE + r_yt
    r_t = R_T_MAX
    if m > 1.0 / R_T_MAX:
        r_t = _clip(1.0 / m - r_xb * r_xt / r_xtot - ya * yb / (ya + yb), 1.0, R_T_MAX)
    total = r_yt + r_t + r_xb
    n_minus = reads[2 * k_count + 1] - z_minus
    n_plus = reads[2 * k_count + 2] - z_plus
    drop = ADC_SCALE - n_plus
    if drop < NO_CURRENT:
        iy = 0.0
    else:
        r_y_meas = max((n_plus - n_minus) * R_SENSE / drop, 0.0)
        iy = ADC_SCALE * R_SENSE / (R_SENSE + r_y_meas)  # the sense resistor as the shunt
    if zero is not None and m < M_IDLE:  # auto-zero while untouched
        d_minus = d_plus = 0.0
        for k in range(k_count):
            d_minus += reads[2 * k] - levels[k]
            d_plus += reads[2 * k + 1] - levels[k]
        zero[0] = z_minus + ZERO_ALPHA * (d_minus / k_count - z_minus)
        zero[1] = z_plus + ZERO_ALPHA * (d_plus / k_count - z_plus)
    return [
        ADC_SCALE * xi,
        ADC_SCALE * r_yb / r_ytot,
        ADC_SCALE * r_xb / total,
        ADC_SCALE * (r_t + r_xb) / total,
        ADC_SCALE - reads[2 * k_count],
        iy,
    ]


def counts(channels):
    """Round and clip to 12-bit counts."""
    return [_clip(round(c), 0, ADC_MAX) for c in channels]


def _adc(pin):
    adc = ADC(Pin(pin))
    adc.atten(ADC.ATTN_11DB)  # full range 0 … ~3.3 V
    return adc


class Board:
    """The pads, their drive (GPIOs or the two sweep DACs) and the UART; :meth:`run`
    sends frames. ``pads`` defaults to the scheme's wiring table, ``rate_hz`` to
    ``RATE_HZ`` (paper) or ``FOUR_WIRE_RATE_HZ``."""

    def __init__(self, pads=None, uart=None, rate_hz=None, settle_us=SETTLE_US, scheme=SCHEME):
        if scheme not in SCHEMES:
            raise ValueError("scheme = %r: expected one of %r" % (scheme, SCHEMES))
        self.scheme = scheme
        paper = scheme == "paper"
        if pads is None:
            pads = PADS if paper else FOUR_WIRE_PADS
        if rate_hz is None:
            rate_hz = RATE_HZ if paper else FOUR_WIRE_RATE_HZ
        if paper:
            self.dac_minus = DAC(Pin(DAC_Y_MINUS))
            self.dac_plus = DAC(Pin(DAC_Y_PLUS))
            self.adcs = [[_adc(p) for p in pins] for pins in pads]
        else:
            self.drives = [[Pin(p, Pin.IN) for p in drive] for drive, _ in pads]
            self.adcs = [[_adc(p) for p in sense] for _, sense in pads]
        self.uart = (
            uart if uart is not None else UART(UART_ID, baudrate=BAUD, tx=UART_TX, rx=UART_RX)
        )
        self.period_us = int(1000000 // rate_hz)
        self.settle_us = settle_us
        self.codes, self.levels = sweep_levels()
        self.full = (1 << DAC_BITS) - 1
        self.seq = 0
        self.elapsed_us = 0  # board time: ticks_us wraps (2³⁰ µs on ESP32), this does not
        self._tick = ticks_us()
        self._due = self._tick
        self.reads = [[0] * (2 * LEVELS + 3 if paper else 6) for _ in pads]
        self.zero = [[0.0, 0.0] for _ in pads]

    def _set(self, code_minus, code_plus):
        self.dac_minus.write(code_minus)
        self.dac_plus.write(code_plus)
        if self.settle_us:
            sleep_us(self.settle_us)

    def _drive(self, levels):
        """Set every pad's electrodes to ``levels`` (X+, X−, Y+, Y−: 1, 0 or None)."""
        for pins in self.drives:
            for pin, level in zip(pins, levels):
                if level is None:
                    pin.init(Pin.IN)
                else:
                    pin.init(Pin.OUT, value=level)
        if self.settle_us:
            sleep_us(self.settle_us)

    def sample(self):
        """One read-out of every pad; the channels (six 12-bit counts per pad) are
        returned, the raw conversions are kept in :attr:`reads`."""
        if self.scheme == "paper":
            return self._sample_paper()
        reads = self.reads
        for levels, conversions in FOUR_WIRE_PHASES:
            self._drive(levels)
            for p, adcs in enumerate(self.adcs):
                for electrode, channel in conversions:
                    reads[p][channel] = adcs[electrode].read_u16() >> 4
        self._drive((None, None, None, None))  # idle: no current through the foam
        return [list(r) for r in reads]

    def _overcurrent(self, ch):
        if self.scheme == "paper":
            return ch[4] > 1000 or ch[5] > IY_OVERCURRENT
        return ch[4] > FOUR_WIRE_OVERCURRENT or ch[5] > FOUR_WIRE_OVERCURRENT

    def _sample_paper(self):
        """One sweep of every pad (the paper's read-out); the conversions land in
        :attr:`reads`, the channels are the report of :func:`report`."""
        reads = self.reads
        for k, code in enumerate(self.codes):
            self._set(code, code)  # both Y electrodes at the same level
            for p, (a_minus, a_plus, _) in enumerate(self.adcs):
                reads[p][2 * k] = a_minus.read_u16() >> 4
                reads[p][2 * k + 1] = a_plus.read_u16() >> 4
        r = 2 * LEVELS
        self._set(0, self.full)  # differential step: the Y layer's resistance
        for p, (a_minus, a_plus, a_x) in enumerate(self.adcs):
            reads[p][r] = a_x.read_u16() >> 4
            reads[p][r + 1] = a_minus.read_u16() >> 4
            reads[p][r + 2] = a_plus.read_u16() >> 4
        self._set(0, 0)
        return [counts(report(reads[p], self.levels, self.zero[p])) for p in range(len(reads))]

    def run(self, frames=None):
        """Send ``frames`` frames (forever if None), one per period, stamped with the
        sample time; a frame more than two periods late carries STATUS_OVERRUN."""
        sent = 0
        due = self._due
        while frames is None or sent < frames:
            wait = ticks_diff(due, ticks_us())
            if wait > 0:
                sleep_us(wait)
            now = ticks_us()
            late = ticks_diff(now, due) > 2 * self.period_us
            self.elapsed_us += ticks_diff(now, self._tick)
            self._tick = now
            stamp = self.elapsed_us
            channels = self.sample()
            over = (self._overcurrent(ch) for ch in channels)
            pad_status = bytes(1 if o else 0 for o in over)
            self.uart.write(encode_frame(self.seq, stamp, channels, 1 if late else 0, pad_status))
            self.seq = (self.seq + 1) & 0xFFFF
            due = ticks_add(due, self.period_us)
            self._due = due
            sent += 1


def main():
    Board().run()


if __name__ == "__main__":
    main()
