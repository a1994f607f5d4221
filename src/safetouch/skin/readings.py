"""What the touch decoder reports: each pad's reading (:class:`PadReading`, the arrays of
one frame :class:`PadArrays`, of k frames :class:`PadBatch`) and the fault codes
(:data:`FAULT_REASONS`) its ``fault`` fields hold."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safetouch.skin.pad_model import CHANNELS, N_CHANNELS

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# fault codes (0 = none; 1–4 open/shorted electrodes x, y); FAULT_REASONS[code] names them
FAULT_SATURATED = 5
"""Code of "saturated channel x"; channel c saturated is ``FAULT_SATURATED + c``."""
FAULT_STUCK = FAULT_SATURATED + N_CHANNELS
"""Code of "stuck channel x"; channel c stuck is ``FAULT_STUCK + c``."""
FAULT_BOARD_OVERCURRENT = FAULT_STUCK + N_CHANNELS
"""Code of the board's drive-overcurrent pad status bit."""
FAULT_BOARD_ADC = FAULT_BOARD_OVERCURRENT + 1
"""Code of the board's ADC-error pad status bit."""
FAULT_REASONS: tuple[str | None, ...] = (
    None,
    "open electrode (x layer)",
    "open electrode (y layer)",
    "shorted electrodes (x layer)",
    "shorted electrodes (y layer)",
    *(f"saturated channel {c}" for c in CHANNELS),
    *(f"stuck channel {c}" for c in CHANNELS),
    "board: drive overcurrent",
    "board: ADC error",
)


@dataclass(frozen=True)
class PadReading:
    """What one pad reports in one frame.

    Attributes:
        pad: pad index on the board.
        touched: debounced touch state.
        u: position across the pad, [0, 1] (meaningful when touched).
        v: position along the pad, [0, 1].
        force: normal force (N), ≥ 0 (0 when untouched).
        fault: reason the pad is faulty, or None.
    """

    pad: int
    touched: bool
    u: float
    v: float
    force: float
    fault: str | None = None


@dataclass(frozen=True, eq=False)
class PadArrays:
    """The vectorised form of a frame's readings (P pads).

    Attributes:
        touched: (P,) debounced touch state.
        u, v: (P,) position, [0, 1] (0 where untouched).
        force: (P,) force (N), 0 where untouched.
        fault: (P,) fault code, index into :data:`FAULT_REASONS` (0 = none).
        ready: False while the start baseline is being measured.
    """

    touched: BoolArray
    u: FloatArray
    v: FloatArray
    force: FloatArray
    fault: npt.NDArray[np.int64]
    ready: bool

    def readings(self) -> list[PadReading]:
        """One :class:`PadReading` per pad."""
        t, u, v, f, c = (a.tolist() for a in (self.touched, self.u, self.v, self.force, self.fault))
        return [PadReading(i, t[i], u[i], v[i], f[i], FAULT_REASONS[c[i]]) for i in range(len(t))]

    def fault_texts(self) -> tuple[str, ...]:
        """The faulty pads as ``"pad K: reason"`` texts, in pad order (``()`` if none)."""
        return fault_texts(self.fault) if self.fault.any() else ()


_DecodeHead = tuple[int, int, bool, bool, float, float]
"""The decode kernel's j0, n_start, finish_start, first_frame, alpha, alpha_b."""


def fault_texts(fault: npt.NDArray[np.int64]) -> tuple[str, ...]:
    """The faulty pads of (P,) fault codes (indices into :data:`FAULT_REASONS`, 0 = none)
    as ``"pad K: reason"`` texts, in pad order."""
    return tuple(f"pad {k}: {FAULT_REASONS[c]}" for k, c in enumerate(fault.tolist()) if c)


@dataclass(frozen=True, eq=False)
class PadBatch:
    """Readings of k consecutive frames (arrays of shape (k, P); see :class:`PadArrays`).

    Attributes:
        touched, u, v, force, fault: as in :class:`PadArrays`, one row per frame.
        ready: (k,) False for frames inside the start-baseline measurement.
    """

    touched: BoolArray
    u: FloatArray
    v: FloatArray
    force: FloatArray
    fault: npt.NDArray[np.int64]
    ready: BoolArray

    def row(self, j: int) -> PadArrays:
        """Frame j as :class:`PadArrays`."""
        return PadArrays(
            self.touched[j], self.u[j], self.v[j], self.force[j], self.fault[j], bool(self.ready[j])
        )
