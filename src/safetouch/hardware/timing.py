"""How a hardware robot's 1 kHz read/write loop keeps time (:class:`LoopClock`).

A hardware backend calls the clock at the three points of each cycle:
:meth:`LoopClock.waiting` just before it blocks for the robot's next state,
:meth:`LoopClock.read` as soon as that state is in (with the robot's own time stamp) and
:meth:`LoopClock.write` just before it sends the answer. From these, per cycle:

- the **period**: wall time between two reads (on a real arm the robot's 1 ms; against a
  simulator its tick);
- our **compute** share: from a read returning to its write — the latency the robot sees
  (a 1 kHz robot needs it well below 1 ms);
- our **busy** time: from a read returning to the next wait — everything the loop does
  in a cycle, also what it does after the write (the shadow world, the skin chain); above
  1 ms the loop cannot keep up even when each answer is quick;
- **missed** cycles: robot cycles without an answer (its clock advanced by more than one
  period between two reads).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from safetouch.model.lie import FloatArray

PERIOD_S = 0.001
"""A Franka's (libfranka's) control period (s)."""

_KEYS = ("p50", "p90", "p99", "max")


@dataclass(frozen=True)
class LoopTiming:
    """How the 1 kHz loop kept time.

    Attributes:
        cycles: cycles run.
        period_ms: wall-clock period percentiles {"p50", "p90", "p99", "max"} (ms).
        compute_ms: percentiles of our share of a cycle, from a state read to its
            command's write (ms; the same keys). A 1 kHz robot needs max < 1 ms.
        missed_cycles: robot cycles without a command of ours (the robot's clock advanced
            by more than one period between two reads).
        robot_time_s: robot time from the first to the last read (s).
        busy_ms: percentiles of all our work in a cycle, from a state read to the next
            wait for one (ms; ≥ ``compute_ms``: it includes the work after the write).
    """

    cycles: int
    period_ms: dict[str, float]
    compute_ms: dict[str, float]
    missed_cycles: int
    robot_time_s: float
    busy_ms: dict[str, float]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "cycles": self.cycles,
            "period_ms": dict(self.period_ms),
            "compute_ms": dict(self.compute_ms),
            "busy_ms": dict(self.busy_ms),
            "missed_cycles": self.missed_cycles,
            "robot_time_s": self.robot_time_s,
        }


def percentiles(ms: FloatArray) -> dict[str, float]:
    """{"p50", "p90", "p99", "max"} of ``ms`` (NaN where empty)."""
    if not ms.size:
        return dict.fromkeys(_KEYS, math.nan)
    p50, p90, p99 = np.percentile(ms, (50, 90, 99))
    return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(ms.max())}


class LoopClock:
    """The wall-clock and robot-clock record of a read/write loop (module docstring).

    Args:
        period: the robot's control period (s), for the missed cycles.
    """

    def __init__(self, period: float = PERIOD_S) -> None:
        self.period = period
        self.clock = time.perf_counter
        self._reads: list[float] = []  # wall time (s) each read returned
        self._computes: list[float] = []  # s, read → write
        self._busy: list[float] = []  # s, read → next wait
        self._missed = 0
        self._t0: float | None = None  # robot time of the first read (s)
        self._t_last: float | None = None
        self._answered = True  # the last read has been written to

    @property
    def robot_time(self) -> float:
        """Robot time (s) from the first read to the last (0 before any)."""
        if self._t0 is None or self._t_last is None:
            return 0.0
        return self._t_last - self._t0

    def waiting(self) -> None:
        """The loop is about to block for the robot's next state."""
        if self._reads and len(self._busy) < len(self._reads):
            self._busy.append(self.clock() - self._reads[-1])

    def read(self, robot_t: float) -> None:
        """A state stamped ``robot_t`` (s, the robot's clock) has just come in."""
        self._reads.append(self.clock())
        if len(self._busy) < len(self._reads) - 1:  # a backend that never called waiting()
            self._busy.append(self._reads[-1] - self._reads[-2])
        if self._t0 is None:
            self._t0 = robot_t
        elif self._t_last is not None:
            self._missed += max(0, round((robot_t - self._t_last) / self.period) - 1)
        self._t_last = robot_t
        self._answered = False

    def write(self) -> None:
        """The answer to the last read is about to be sent."""
        if not self._answered and self._reads:
            self._computes.append(self.clock() - self._reads[-1])
        self._answered = True

    def restart(self) -> None:
        """Start the figures afresh from the last read (kept as the first period's start)."""
        del self._reads[:-1]
        self._computes.clear()
        self._busy.clear()
        self._missed = 0

    def mark(self) -> tuple[int, int, int, int, float | None]:
        """The figures' present extent, for :meth:`rewind`."""
        return len(self._reads), len(self._computes), len(self._busy), self._missed, self._t_last

    def rewind(self, mark: tuple[int, int, int, int, float | None]) -> None:
        """Forget the cycles since :meth:`mark` (e.g. braking after the run)."""
        reads, computes, busy, self._missed, self._t_last = mark
        del self._reads[reads:], self._computes[computes:], self._busy[busy:]

    def timing(self) -> LoopTiming:
        """The period, compute and busy percentiles and the missed cycles so far."""
        periods = np.diff(np.asarray(self._reads)) * 1e3
        return LoopTiming(
            len(self._reads),
            percentiles(periods),
            percentiles(np.asarray(self._computes) * 1e3),
            self._missed,
            self.robot_time,
            percentiles(np.asarray(self._busy) * 1e3),
        )
