"""The records a simulated board's compiled kernels take: its per-pad constants, the
board's constants and its state as NamedTuples (numba types them), how such a record is
filled from the configuration dataclasses, and the block-wise Gaussian noise of a sample
loop. :mod:`~safetouch.skin.pad_model` builds them; the kernel modules read them."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, TypeVar

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

NOISE_BLOCK_VALUES = 1 << 12
"""Gaussian noise values :meth:`SimulatedSkin.step` draws at a time (P·6 per sample): one
RNG call per ~20 samples of a 32-pad board, ~0.1 ms each (2¹⁵ values took ~1 ms, a
spike in a 1 kHz loop); the stream is the same for any block size."""


class PadConstants(NamedTuple):
    """Per-pad constants of a :class:`SimulatedSkin` for the kernel, arrays (P,) unless
    noted: the part-to-part truth and the quantities derived from it once.

    Attributes:
        r_c: contact resistance at 1 N (Ω).
        r_x, r_y, r_lead: plate and lead resistances (Ω).
        a_x, a_y: layer non-uniformity.
        leak_phase: phase of the leakage drift (rad).
        ix0, iy0: drive-current counts ``4096·r_shunt/(r_shunt + 2·r_lead + r_x)`` (y alike).
        i_short: drive-current counts with the layer shorted, ``4096·r_shunt/(r_shunt + 2·r_lead)``.
        offset_phase, offset_period: (P, 6) phase (rad) and period (s) of each channel's
            ADC offset drift.
    """

    r_c: FloatArray
    r_x: FloatArray
    r_y: FloatArray
    r_lead: FloatArray
    a_x: FloatArray
    a_y: FloatArray
    leak_phase: FloatArray
    ix0: FloatArray
    iy0: FloatArray
    i_short: FloatArray
    offset_phase: FloatArray
    offset_period: FloatArray


class BoardConstants(NamedTuple):
    """The board's foam and electrical constants for the kernel (fields and units of
    :class:`FoamParameters` and ``ElectricalParameters.r_in``)."""

    hysteresis: float
    creep: float
    creep_tau: float
    r_series: float
    beta: float
    g_leak: float
    leak_drift: float
    drift_period: float
    offset_drift_lsb: float
    r_in: float


_T = TypeVar("_T")


def float_fields(cls: type[_T], *sources: object, **given: object) -> _T:
    """A kernel-parameter NamedTuple ``cls`` whose every field not ``given`` is read, as a
    float, from the first of ``sources`` that has an attribute of that name (the config
    dataclasses the fields are named after)."""
    values = dict(given)
    for name in cls.__dict__["_fields"]:
        if name not in values:
            src = next(s for s in sources if hasattr(s, name))
            values[name] = float(getattr(src, name))
    return cls(**values)


class SkinState(NamedTuple):
    """Per-pad mutable state of the simulator (arrays (P,), ``(P, 6)`` where noted),
    changed in place by the kernel and by the fault methods.

    Attributes:
        f_hyst: the play operator's output F_h (N).
        t_load: time under load (s).
        stuck_value: (P, 6) the value a stuck channel keeps, NaN where not stuck.
        saturated: (P, 6) channels forced to full scale.
        open_x, open_y, short_x, short_y: electrode faults.
        last: (P, 6) the last counts (a channel that gets stuck keeps them).
    """

    f_hyst: FloatArray
    t_load: FloatArray
    stuck_value: FloatArray
    saturated: BoolArray
    open_x: BoolArray
    open_y: BoolArray
    short_x: BoolArray
    short_y: BoolArray
    last: FloatArray


class NoiseStream:
    """Noise blocks for a sample loop: ``draw()`` gives (rows, P, width) values at a time,
    and each noisy sample reads the next row (one RNG call per block, not per sample)."""

    def __init__(self, draw: Callable[[], FloatArray], rows: int) -> None:
        self._draw, self.rows = draw, rows
        self.block: FloatArray = np.zeros((1, 1, 1))
        self.row = rows  # the first noisy sample draws a block

    def take(self, noise: bool) -> tuple[FloatArray, int]:
        """The block and the row of this sample (a new block when ``noise`` and it is used up)."""
        if noise and self.row >= self.rows:
            self.block = self._draw()
            self.row = 0
        return self.block, self.row

    def used(self, noise: bool, samples: int = 1) -> None:
        """``samples`` samples read their rows (only noisy ones do)."""
        if noise:
            self.row += samples
