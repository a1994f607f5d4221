"""Joint commands that never leave the robot's position, velocity or acceleration limits."""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import numpy as np

from safetouch.jit import kernels
from safetouch.model.lie import FloatArray

KERNELS = "safetouch.control.limits_kernels"
"""The kernel module of this one (warm it up with ``safetouch.jit.warm_up(KERNELS)``)."""


def _k() -> ModuleType:
    return kernels(KERNELS)


class JointLimits(NamedTuple):
    """A robot's joint limits as the kernels take them: (n,) C-contiguous, writeable
    float64 arrays (one numba type), built by :func:`joint_limits`.

    Attributes:
        lower, upper: position limits (rad).
        velocity: speed limits v_max (rad/s).
        acceleration: acceleration limits a_max (rad/s²).
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


def joint_limits(
    lower: FloatArray, upper: FloatArray, v_max: FloatArray, a_max: FloatArray
) -> JointLimits:
    """The limits in the one layout the kernels are compiled for (copies where needed)."""
    return JointLimits(*(_writeable(a) for a in (lower, upper, v_max, a_max)))


def braking_speed_scalar(distance: float, accel: float, dt: float) -> float:
    """Largest speed from which braking at ``accel`` per step stops within ``distance``.

    In discrete time, braking from v = (m + f)·a·dt (0 ≤ f < 1) covers
    ``dt·Σ_{j=0..m}(v − j·a·dt) = v²/(2a) + v·dt/2 + f(1 − f)·a·dt²/2``; with the last
    term at most a·dt²/8, ``v = a(−dt/2 + sqrt(dt²/4 + 2(d − a·dt²/8)/a))`` always stops
    within d. The curve is consistent from step to step: braking at exactly a from a speed
    on it stays on it, so the acceleration limit never has to give way near a limit.

    Args:
        distance: distance to the limit (m or rad), clipped at 0.
        accel: deceleration available (> 0).
        dt: control period (s).
    """
    return float(_k().braking_speed_one(distance, accel, dt))


def velocity_bounds(
    q: FloatArray,
    qd_prev: FloatArray,
    dt: float,
    lower: FloatArray,
    upper: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Admissible joint velocities [lo, hi] for the next period, per joint (rad/s).

    Constraints, in order of priority (a lower one gives way if they conflict):

    1. position: ``lower ≤ q + qd·dt ≤ upper``;
    2. velocity: ``|qd| ≤ v_max``;
    3. braking: ``qd`` no faster than :func:`braking_speed_scalar` towards either limit, so the
       arm can always stop before it;
    4. acceleration: ``|qd − qd_prev| ≤ a_max·dt``.

    With 3 kept every cycle, 4 never has to give way (up to rounding).

    Args:
        q, qd_prev: (n,) current commanded position (rad) and velocity (rad/s).
        dt: period (s).
        lower, upper, v_max, a_max: (n,) limits.
    """
    lo = np.empty(np.shape(q))
    hi = np.empty(np.shape(q))
    limits = joint_limits(lower, upper, v_max, a_max)
    _k().velocity_bounds_into(_float(q), _float(qd_prev), dt, limits, lo, hi)
    return lo, hi


def track(
    q: FloatArray,
    q_ik: FloatArray,
    v_ff: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    a_max: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, float] | None:
    """The next command towards an IK target, inside the bounds (rad, rad/s).

    The target's velocity ``v_ff`` is fed forward and the residual error
    ``e = q_ik − q − v_ff·dt`` is closed no faster than the braking curve allows (no
    overshoot under the acceleration limit):
    ``qd = clip(v_ff + sign(e)·min(|e|/dt, braking_speed(|e|)), lo, hi)`` and
    ``q_new = clip(q + qd·dt, lower, upper)``.

    Args:
        q: (n,) commanded position now (rad).
        q_ik: (n,) IK target of this cycle (rad).
        v_ff: (n,) its velocity (rad/s).
        lo, hi: (n,) admissible velocities (:func:`velocity_bounds`).
        lower, upper, a_max: (n,) limits.
        dt: period (s).

    Returns:
        ``(q_new, qd, max |q_new − q_ik|)`` (the last is how far the limits held the
        command back, rad), or None if ``q_ik`` or ``v_ff`` is not finite.
    """
    q_new = np.empty(np.shape(q))
    qd = np.empty(np.shape(q))
    f = _float
    # The speed limit does not enter tracking (lo, hi hold it): a_max stands in for it.
    limits = joint_limits(lower, upper, a_max, a_max)
    held_back = float(_k().track_into(f(q), f(q_ik), f(v_ff), f(lo), f(hi), limits, dt, q_new, qd))
    if not np.isfinite(held_back):
        return None
    return q_new, qd, held_back


def _float(a: FloatArray) -> FloatArray:
    """A contiguous float64 view (a copy only where needed) for the kernels."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _writeable(a: FloatArray) -> FloatArray:
    """A contiguous, writeable float64 array (numba types read-only arrays apart)."""
    out = np.ascontiguousarray(a, dtype=np.float64)
    return out if out.flags.writeable else out.copy()


def limit_velocity(
    q: FloatArray,
    qd_prev: FloatArray,
    qd_wanted: FloatArray,
    dt: float,
    lower: FloatArray,
    upper: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
) -> FloatArray:
    """The admissible joint velocity (:func:`velocity_bounds`) closest to ``qd_wanted``."""
    lo, hi = velocity_bounds(q, qd_prev, dt, lower, upper, v_max, a_max)
    return np.clip(qd_wanted, lo, hi)


def feasible_scale(
    qd_full: FloatArray, lo: FloatArray, hi: FloatArray, s_max: float = 2.0
) -> float:
    """The s closest to 1 in [0, s_max] with ``lo ≤ s·qd_full ≤ hi`` (time scaling).

    Scaling the whole task-space step (hand and arm angle) by s keeps the hand on its
    path when the joints cannot follow the full step: s < 1 when the step asks for more
    speed or acceleration than the joints have, s > 1 when the joints cannot slow down
    as fast as the step does. To first order the joint step scales with it. When no s
    is admissible, the one closest to admissible.
    """
    f = _float
    return float(_k().feasible_scale_of(f(qd_full), f(lo), f(hi), float(s_max)))


def stopping_velocity(qd_prev: FloatArray, dt: float, decel: FloatArray) -> FloatArray:
    """One step of a controlled stop: every joint slows by ``decel·dt`` towards zero."""
    step = decel * dt
    return np.where(np.abs(qd_prev) <= step, 0.0, qd_prev - np.sign(qd_prev) * step)
