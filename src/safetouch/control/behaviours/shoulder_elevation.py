"""Shoulder elevation: the paper's γ (§2.3.1, §2.3.3) against undesired configurations.

"The shoulder elevation/depression is utilized to satisfy additional constraints, like
the avoidance of undesired configurations." On a robot whose second prefix joint lifts
the shoulder (``cora9``: trunk β, then γ about a horizontal axis), γ aims at

    γ* = clip(max(γ_high, γ_elbow, 0), lower + margin, upper − margin)

* **a high target** — γ_high = ``high_share``·max(ε, 0), ε the target's elevation seen
  from the elevation axis (the angle of p_t − p_γ above the horizontal, in the plane
  normal to the axis). Lifting the shoulder toward a high object keeps the arm from
  reaching up at full stretch (the elbow straight: the redundancy circle shrinks to a
  point, α loses its meaning, the wrist runs into its limits).
* **an elbow that would meet the table** — while the elbow point is below
  ``elbow_min_z`` (base frame z), γ_elbow = γ + (z_min − e_z)/(∂e_z/∂γ), the lift that
  brings it back up to first order. ∂e_z/∂γ is the elbow's rise with the hand held (the
  IK at the hand's intent and α, at γ and γ + h, h = 0.01 rad: the arm behind the
  shoulder folds back, so the elbow rises by about half the shoulder's rise), floored at
  5 cm per radian; the highest such aim is kept until the next target.

γ follows its aim smoothly, as the trunk does (:mod:`trunk_motion`): γ̇ relaxes to
clip(k·(γ* − γ), ±γ̇_max), braked so it can stop at the aim (|γ̇| ≤ √(2 a |γ* − γ|)),
with |Δγ̇| ≤ a·dt per cycle; a step that would leave the hand's current pose out of reach
is not taken. The hand's pose is the IK's to keep: γ moves the shoulder, the 7-DoF arm
behind it holds the hand (the prefix is the shoulder frame the closed form solves in).
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState, intent_pose
from safetouch.errors import SafetouchError
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

ELEVATION_JOINT = 1
"""Index of the shoulder elevation in the prefix (after the trunk)."""
_MIN_LEVER = 0.05  # m per rad: the smallest ∂e_z/∂γ the elbow rule divides by
_H = 0.01  # rad: the step of that derivative


def target_elevation(axis: FloatArray, point: FloatArray, target: FloatArray) -> float:
    """Elevation ε (rad) of ``target`` above the horizontal, seen from an elevation axis.

    Args:
        axis: (3,) unit axis of the elevation joint (horizontal), base frame.
        point: (3,) a point on that axis (m).
        target: (3,) the object (m).

    Returns:
        atan2((p_t − p)·ẑ, (p_t − p)·h) with h = ẑ × axis (the horizontal direction the
        joint lifts); 0 if the target lies on the axis.
    """
    z = np.array([0.0, 0.0, 1.0])
    h = np.cross(z, axis)
    d = np.asarray(target, float) - point
    up, out = float(d @ z), float(d @ h)
    return 0.0 if abs(up) + abs(out) < 1e-12 else math.atan2(up, out)


def follow_rate(
    err: float, rate0: float, gain: float, rate_max: float, accel_max: float, dt: float
) -> float:
    """The next rate (rad/s) of a joint that follows an aim ``err`` (rad) away from it:
    clip(gain·err, ±rate_max), braked to √(2·accel_max·|err|), and at most accel_max·dt
    away from the last rate ``rate0``."""
    want = max(-rate_max, min(rate_max, gain * err))
    brake = math.sqrt(2.0 * accel_max * abs(err))
    want = max(-brake, min(brake, want))
    step = accel_max * dt
    return rate0 + max(-step, min(step, want - rate0))


class ShoulderElevation:
    """γ lifts the shoulder for a high target or an elbow near the table (see module)."""

    def __init__(self, robot: Robot, config: ControllerConfig, resolver: SRSResolver) -> None:
        i = ELEVATION_JOINT
        self.robot, self.resolver, self.rule = robot, resolver, config.shoulder
        self.dt = config.cycle.dt
        self.active = self.rule.enabled and robot.description.n_prefix > i
        self.axis = np.zeros(3)
        self.lo = self.hi = 0.0
        if self.active:
            axis = np.asarray(robot.description.joints[i].axis, float)
            self.axis = axis / np.linalg.norm(axis)
            # the aim's range: the joint's limits, narrowed by the margin (to their middle)
            mid = 0.5 * float(robot.lower[i] + robot.upper[i])
            span = float(robot.upper[i] - robot.lower[i])
            half = max(0.5 * span - self.rule.limit_margin, 0.0)
            self.lo, self.hi = mid - half, mid + half
        self._target: FloatArray | None = None
        self._elbow_aim = -math.inf

    def _q(self, s: ControllerState) -> FloatArray:
        q = s.q.copy()
        q[: len(s.prefix)] = s.prefix
        return q

    def aim(self, s: ControllerState) -> float:
        """The aimed elevation γ* (rad, within the limits) for the state's target."""
        c = self.rule
        i = ELEVATION_JOINT
        gamma = float(s.prefix[i])
        q = self._q(s)
        frame = self.robot.joint_frames(q)[i]
        axis, point = frame[:3, :3] @ self.axis, frame[:3, 3]
        high = 0.0
        if s.target is not None:
            high = c.high_share * max(target_elevation(axis, point, s.target[:3, 3]), 0.0)
        e = self.robot.elbow(q)
        if e[2] < c.elbow_min_z:
            lever = self._elbow_lever(s, q, float(e[2]))
            self._elbow_aim = max(self._elbow_aim, gamma + (c.elbow_min_z - e[2]) / lever)
        goal = max(high, self._elbow_aim, 0.0)
        return min(max(goal, self.lo), self.hi)

    def _elbow_lever(self, s: ControllerState, q: FloatArray, e_z: float) -> float:
        """∂e_z/∂γ (m/rad) with the hand held at its intent and α (floored)."""
        pre = s.prefix.copy()
        pre[ELEVATION_JOINT] += _H
        try:
            q_h = self.robot.ik(intent_pose(s), s.alpha, prefix=pre, near=q)
        except SafetouchError:
            return _MIN_LEVER
        return max((float(self.robot.elbow(q_h)[2]) - e_z) / _H, _MIN_LEVER)

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """One step of γ toward its aim."""
        if not self.active:
            return
        if s.target is not self._target:
            self._target = s.target
            self._elbow_aim = -math.inf
        c = self.rule
        i = ELEVATION_JOINT
        gamma = float(s.prefix[i])
        rate = follow_rate(
            self.aim(s) - gamma, float(s.qd[i]), c.gain, c.rate_max, c.accel_max, self.dt
        )
        pre = s.prefix.copy()
        pre[i] = gamma + rate * self.dt
        if pre[i] != gamma and self.resolver.reach_error(intent_pose(s), pre) <= 0.0:
            s.prefix = pre
