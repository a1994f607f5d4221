"""The controller's behaviours and monitors: small units with one job each.

A :class:`Behaviour` updates the task-space intent in the
:class:`~safetouch.control.state.ControllerState` (hand pose, arm angle) from a
:class:`~safetouch.control.cycle.Cycle`; a :class:`Monitor` says why to stop. The
:class:`~safetouch.control.controller.HapticController` composes them in order:

    monitors (tracking error, skin, joint-torque collisions) → stop reasons →
        ProtectiveStop while stopped (CollisionReaction after a whole-arm collision)
    hand behaviours (HandGuiding, TrunkMotion, ShoulderElevation, GoalMotion; the first
        that drives the hand wins — the trunk rule holds the hand while a far target is
        out of reach; the shoulder elevation moves the prefix only)
    redundancy behaviour (ElbowMotion: α on its feasible arc)
    JointTracking (IK through the resolver, time scaling, limits) → JointCommand

A new monitor (e.g. collisions from joint torques) or behaviour plugs in as one more
unit in the controller's ``monitors`` / ``behaviours`` tuples; a different redundancy
path (null-space motion for non-SRS arms) replaces the resolver and the elbow unit.
"""

from __future__ import annotations

from typing import Protocol

from safetouch.control.behaviours.collision_reaction import CollisionMonitor, CollisionReaction
from safetouch.control.behaviours.elbow_motion import ElbowMotion
from safetouch.control.behaviours.goal_motion import GoalMotion
from safetouch.control.behaviours.guiding import HandGuiding
from safetouch.control.behaviours.monitors import SkinMonitor, TrackingMonitor
from safetouch.control.behaviours.protective_stop import ProtectiveStop
from safetouch.control.behaviours.shoulder_elevation import ShoulderElevation
from safetouch.control.behaviours.trunk_motion import TrunkMotion
from safetouch.control.cycle import Cycle
from safetouch.control.state import ControllerState


class Behaviour(Protocol):
    """Updates the task-space intent of one cycle (hand, arm angle) in the state."""

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """One cycle of the behaviour."""
        ...


class Monitor(Protocol):
    """Watches the cycle for danger."""

    def check(self, cycle: Cycle, s: ControllerState) -> str | None:
        """The reason to stop now, or None."""
        ...


__all__ = [
    "Behaviour",
    "CollisionMonitor",
    "CollisionReaction",
    "ElbowMotion",
    "GoalMotion",
    "HandGuiding",
    "Monitor",
    "ProtectiveStop",
    "ShoulderElevation",
    "SkinMonitor",
    "TrackingMonitor",
    "TrunkMotion",
]
