"""Monitors: what in a cycle is a reason for the protective stop.

* :class:`TrackingMonitor` — the measured joints drift further than
  ``safety.tracking_error_max`` from the command;
* :class:`SkinMonitor` — the skin supervisor's checks (force thresholds per cuff, force
  rise rate, touch on a fast-moving link, watchdog, pad faults), see
  :mod:`safetouch.control.safety`.

NaN/inf in the inputs is refused before any monitor runs
(:func:`~safetouch.control.cycle.invalid_input`).
"""

from __future__ import annotations

from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.safety import SafetySupervisor
from safetouch.control.state import ControllerState


class TrackingMonitor:
    """Stops when max |q_measured − q_commanded| exceeds ``safety.tracking_error_max``."""

    def __init__(self, config: ControllerConfig) -> None:
        self.limit = config.safety.tracking_error_max

    def check(self, cycle: Cycle, s: ControllerState) -> str | None:
        """The reason to stop, or None."""
        err = cycle.tracking_error  # max |q − s.q|, computed by the cycle's sensing
        if err > self.limit:
            return f"tracking error {err:.3f} rad > {self.limit:g} rad"
        return None


class SkinMonitor:
    """The skin checks of the :class:`SafetySupervisor` (runs every cycle, stopped or
    not, so that its force-rise memory stays current)."""

    def __init__(self, supervisor: SafetySupervisor) -> None:
        self.supervisor = supervisor

    def check(self, cycle: Cycle, s: ControllerState) -> str | None:
        """The reason to stop, or None."""
        speeds = cycle.point_speeds.tolist()  # Python floats: the checks are scalar
        return self.supervisor.check(cycle.t, cycle.skin, cycle.contacts, speeds)
