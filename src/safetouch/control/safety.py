"""The safety supervisor: when to stop, and when the arm may move again.

It interrupts the action in dangerous situations (paper §1), beyond the paper in its
spirit, with a protective stop of IEC 60204-1 **category 2** (controlled stop, power
kept, standstill held). It stops on:

* a contact above its cuff's stop threshold (``safety.stop_force`` or a per-cuff value in
  ``[regions]``; the loader keeps each ≤ ½ of the ISO/TS 15066 quasi-static limit of the
  body region it protects);
* a contact that looks like a collision, not a gesture: a force rising faster than
  ``rise_rate_stop`` (N/s, measured over ``rise_window``) once above ``rise_force_min``,
  or a touch of at least
  ``moving_touch_force`` on a point moving faster than ``moving_link_speed``;
* the skin watchdog: no new frame for more than ``watchdog_periods`` skin periods, or
  any pad reporting a fault;
* NaN or inf anywhere in the inputs, and a measured state that drifts further than
  ``tracking_error_max`` from the command.

Resuming needs every contact released (below ``release_force``) and then either an
explicit :meth:`SafetySupervisor.request_resume` or, if ``resume_hold_time`` > 0, that
long released. Every stop and resume is recorded as a :class:`SafetyEvent`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from safetouch.control.config import ControllerConfig
from safetouch.control.types import SafetyEvent, SkinInput
from safetouch.model.lie import FloatArray
from safetouch.skin.cuff import SkinContact


class SafetySupervisor:
    """Stop/resume state machine with an event log (stateful, deterministic)."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.events: list[SafetyEvent] = []
        self.stopped = False
        self._resume_requested = False
        self._released_since: float | None = None
        self._last_stamp: float | None = None
        self._history: deque[tuple[float, dict[str, float]]] = deque()
        self._stop_force: dict[str, float] = {}  # cuff → its stop threshold (N), as met

    @property
    def stop_reason(self) -> str | None:
        """Reason of the active stop, if any."""
        return self.events[-1].reason if self.stopped and self.events else None

    def trigger(self, t: float, reason: str) -> None:
        """Enter the protective stop (no-op if already stopped)."""
        if not self.stopped:
            self.stopped = True
            self._resume_requested = False
            self._released_since = None
            self.events.append(SafetyEvent(t, "stop", reason))

    def request_resume(self) -> None:
        """Ask to resume; granted once every contact is released."""
        self._resume_requested = True

    def check(
        self,
        t: float,
        skin: SkinInput,
        contacts: Sequence[SkinContact],
        point_speeds: Sequence[float] | FloatArray,
    ) -> str | None:
        """The reason to stop now, or None. Updates the force-rise memory.

        Args:
            t: cycle time (s).
            skin: the skin input of this cycle (stamp, faults).
            contacts: its contacts.
            point_speeds: speed (m/s) of the robot's surface at each contact point.
        """
        s = self.config.safety
        reason: str | None = None
        late = t - skin.stamp
        if late > s.watchdog_periods * s.skin_period:
            reason = (
                f"skin frames missing: last {late * 1e3:.1f} ms ago "
                f"(> {s.watchdog_periods:g} × {s.skin_period * 1e3:g} ms)"
            )
        elif skin.faults:
            reason = f"skin fault: {skin.faults[0]}"
        per_cuff: dict[str, float] = {}
        for c, v in zip(contacts, point_speeds, strict=True):
            cuff, f = c.cuff, c.force
            per_cuff[cuff] = max(per_cuff.get(cuff, 0.0), f)
            limit = self._stop_force.get(cuff)
            if limit is None:
                limit = self._stop_force[cuff] = self.config.stop_force_for(cuff)
            if reason is None and f > limit:
                reason = f"force {f:.1f} N on {cuff} > {limit:g} N"
            if reason is None and f >= s.moving_touch_force and v > s.moving_link_speed:
                reason = (
                    f"collision: {f:.1f} N on {cuff} moving at {v:.2f} m/s "
                    f"(> {s.moving_link_speed:g} m/s)"
                )
        if self._last_stamp is None or skin.stamp > self._last_stamp:
            # Rise rate over the last ``rise_window`` of frames: a collision rises faster
            # than a gesture over tens of milliseconds, not just between two noisy frames.
            self._history.append((skin.stamp, per_cuff))
            while len(self._history) > 1 and skin.stamp - self._history[1][0] >= s.rise_window:
                self._history.popleft()
            t_old, old = self._history[0]
            span = skin.stamp - t_old
            if span >= 0.5 * s.rise_window:
                for cuff, f in per_cuff.items():
                    rate = (f - old.get(cuff, 0.0)) / span
                    if reason is None and f >= s.rise_force_min and rate > s.rise_rate_stop:
                        reason = (
                            f"collision: force on {cuff} rising at {rate:.0f} N/s "
                            f"(> {s.rise_rate_stop:g} N/s over {span * 1e3:.0f} ms)"
                        )
            self._last_stamp = skin.stamp
        return reason

    def update_release(self, t: float, contacts: Sequence[SkinContact]) -> bool:
        """While stopped: resume if released and asked (or held released). True if resumed."""
        if not self.stopped:
            return False
        s = self.config.safety
        released = all(c.force < s.release_force for c in contacts)
        if not released:
            self._released_since = None
            return False
        if self._released_since is None:
            self._released_since = t
        auto = s.resume_hold_time > 0.0 and t - self._released_since >= s.resume_hold_time
        if self._resume_requested or auto:
            self.stopped = False
            self._resume_requested = False
            why = "resume requested" if not auto else f"released for {s.resume_hold_time:g} s"
            self.events.append(SafetyEvent(t, "resume", f"{why}; contacts released"))
            return True
        return False
