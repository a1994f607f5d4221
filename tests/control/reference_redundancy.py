"""The Python form of the arm angle's step (oracle of ``control/redundancy_kernels.py``).

The readable twin of :func:`safetouch.control.redundancy.alpha_step` (whose module
documents the equations): the touch drive, the rate of α, its limits and the clamp, one
function each, as the elbow behaviour ran them before they were compiled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from safetouch.control.config import ElbowConfig
from safetouch.control.limits import braking_speed_scalar
from safetouch.errors import SafetouchError
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray, cross, norm3
from safetouch.model.robot import Robot
from safetouch.skin.cuff import BaseContact


def circle_geometry(points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Axis u, centre c, tangent t (for increasing α) and radius r of the elbow circle.

    Args:
        points: (3, 3) shoulder centre, elbow, wrist centre (m, base frame).
    """
    s, e, w = points
    sw = w - s
    u = sw / norm3(sw)
    c = s + float((e - s) @ u) * u
    radial = e - c
    r = norm3(radial)
    if r < 1e-9:
        return u, c, np.zeros(3), 0.0
    return u, c, cross(radial / r, u), r


def touch_drive(
    contacts: Sequence[BaseContact], points: FloatArray, cfg: ElbowConfig
) -> tuple[float, bool]:
    """α̇ (rad/s) from upper-arm contacts and whether any tangential push is felt."""
    if not contacts:
        return 0.0, False
    s, e, _ = points
    _, _, t, r = circle_geometry(points)
    if r < 1e-6:
        return 0.0, False
    se = e - s
    L2 = float(se @ se)
    rate = 0.0
    felt = False
    for c in contacts:
        ft = float(c.force_vector @ t)
        if abs(ft) <= cfg.deadband:
            continue
        felt = True
        ft -= math.copysign(cfg.deadband, ft)
        frac = min(1.0, max(0.0, float((c.point - s) @ se) / L2))
        rate += cfg.admittance * frac * ft / r
    return rate, felt


def arm_angle_rate(
    alpha: float,
    alpha_pref: float,
    drive: float | None,
    arc: tuple[float, float] | None,
    cfg: ElbowConfig,
) -> float:
    """α̇ (rad/s), saturated at ``rate_max``; ``drive`` None means not touched."""
    if drive is None:
        rate = -cfg.lambda_preferred * math.sin(alpha - alpha_pref)
    else:
        rate = drive
    if arc is not None and math.isfinite(arc[0]):
        lo, hi = arc
        rate += cfg.repel_strength * (
            _bump(alpha - lo, cfg.repel_range) - _bump(hi - alpha, cfg.repel_range)
        )
    return max(-cfg.rate_max, min(cfg.rate_max, rate))


def _bump(d: float, width: float) -> float:
    """Repellor profile: 1 at an edge, falling to 0 at ``width`` inside (C¹, compact)."""
    x = max(0.0, 1.0 - max(d, 0.0) / width)
    return x * x


def limit_rate(
    rate: float,
    rate_prev: float,
    alpha: float,
    arc: tuple[float, float] | None,
    cfg: ElbowConfig,
    dt: float,
    rate_cap: float = math.inf,
    accel_cap: float = math.inf,
) -> float:
    """Limit |α̇| and α̈ and brake before the arc's edges (minus the margin).

    ``rate_cap`` and ``accel_cap`` come from the joints (what ∂q/∂α lets them follow);
    the arm angle slows down smoothly instead of stopping dead at a forbidden sector, so
    the joints can follow and the hand stays still.
    """
    a = min(cfg.accel_max, accel_cap)
    rate = min(max(rate, -rate_cap), rate_cap)
    rate = min(max(rate, rate_prev - a * dt), rate_prev + a * dt)
    if arc is not None and math.isfinite(arc[0]):
        lo, hi = arc[0] + cfg.boundary_margin, arc[1] - cfg.boundary_margin
        up = braking_speed_scalar(hi - alpha, a, dt)
        down = braking_speed_scalar(alpha - lo, a, dt)
        rate = min(max(rate, -down), up)
    return rate


def clamp_to_arc(alpha: float, arc: tuple[float, float] | None, margin: float) -> float:
    """Keep α at least ``margin`` inside its arc (its middle if the arc is narrower)."""
    if arc is None or not math.isfinite(arc[0]):
        return alpha
    lo, hi = arc[0] + margin, arc[1] - margin
    if lo > hi:
        return (arc[0] + arc[1]) / 2.0
    return min(max(alpha, lo), hi)


def arm_angle_caps(
    robot: Robot,
    T_des: FloatArray,
    alpha: float,
    prefix: FloatArray,
    near: FloatArray,
    share: float,
) -> tuple[float, float]:
    """|α̇| and |α̈| the joints can follow, from ∂q/∂α by a finite difference of the IK
    (``share`` of each joint's speed, half its acceleration)."""
    h = 1e-4
    try:
        q_a = robot.ik(T_des, alpha, prefix=prefix, near=near)
        q_b = robot.ik(T_des, alpha + h, prefix=prefix, near=q_a)
    except SafetouchError:
        return math.inf, math.inf
    dq = np.abs(q_b - q_a) / h + 1e-9
    rate = float(np.min(share * robot.velocity_limit / dq))
    accel = float(np.min(0.5 * robot.acceleration_limit / dq))
    return rate, accel


def alpha_step(
    robot: Robot,
    frames: FloatArray,
    pushes: Sequence[BaseContact],
    alpha: float,
    alpha_pref: float,
    alpha_rate: float,
    settling: bool,
    arc: tuple[float, float] | None,
    rate_in: float,
    T_des: FloatArray,
    prefix: FloatArray,
    q_ik: FloatArray,
    share: float,
    cfg: ElbowConfig,
    dt: float,
) -> tuple[float, float, float, bool]:
    """The elbow behaviour's step of α as it ran before it was compiled."""
    points = kin.points_from_frames(robot.chain, frames)
    drive, felt = touch_drive(pushes, points, cfg) if pushes else (0.0, False)
    if arc is None:
        rate = rate_in
    else:
        if felt:
            settling = True
        elif settling and abs(alpha_rate) < 1e-9:
            settling = False
        push = drive if felt else (0.0 if settling else None)
        rate = arm_angle_rate(alpha, alpha_pref, push, arc, cfg)
    rate_cap, accel_cap = (
        arm_angle_caps(robot, T_des, alpha, prefix, q_ik, share)
        if rate or alpha_rate
        else (math.inf, math.inf)
    )
    rate = limit_rate(rate, alpha_rate, alpha, arc, cfg, dt, rate_cap, accel_cap)
    new = clamp_to_arc(alpha + rate * dt, arc, cfg.boundary_margin)
    if settling:
        alpha_pref = new
    return new, (new - alpha) / dt, alpha_pref, settling
