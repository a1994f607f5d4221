"""Compiled (numba) joint limiting of one control cycle.

The equations of :mod:`safetouch.control.limits` (which documents them), written as
scalar loops over the n joints: on n = 7–8 joints the numpy form costs ~20 µs per call
in array overhead, these ~1 µs. numba caches the machine code on disk, so the compile
happens once per checkout. The limits travel as one
:class:`~safetouch.control.limits.JointLimits`.
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.control.limits import JointLimits
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray


@kernel
def braking_speed_one(distance: float, accel: float, dt: float) -> float:
    """:func:`~safetouch.control.limits.braking_speed_scalar` (one joint or variable)."""
    d = max(distance - accel * dt * dt / 8.0, 0.0)
    return accel * (math.sqrt(dt * dt / 4.0 + 2.0 * d / accel) - dt / 2.0)


@kernel
def velocity_bounds_into(
    q: FloatArray,
    qd_prev: FloatArray,
    dt: float,
    limits: JointLimits,
    lo: FloatArray,
    hi: FloatArray,
) -> None:
    """lo, hi ← :func:`~safetouch.control.limits.velocity_bounds` (all (n,), rad/s)."""
    lower, upper, v_max, a_max = limits
    for i in range(q.shape[0]):
        a = a_max[i]
        safe_hi = min(v_max[i], braking_speed_one(upper[i] - q[i], a, dt))
        safe_lo = max(-v_max[i], -braking_speed_one(q[i] - lower[i], a, dt))
        safe_hi = min(safe_hi, (upper[i] - q[i]) / dt)
        safe_lo = max(safe_lo, (lower[i] - q[i]) / dt)
        acc_lo = qd_prev[i] - a * dt
        acc_hi = qd_prev[i] + a * dt
        lo_i = max(safe_lo, acc_lo)
        hi_i = min(safe_hi, acc_hi)
        if lo_i > hi_i:  # the safe set wins, with the least acceleration beyond a_max
            pick = safe_hi if acc_lo > safe_hi else safe_lo
            lo_i = pick
            hi_i = pick
        lo[i] = lo_i
        hi[i] = hi_i


@kernel
def track_into(
    q: FloatArray,
    q_ik: FloatArray,
    v_ff: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    limits: JointLimits,
    dt: float,
    q_new: FloatArray,
    qd_new: FloatArray,
) -> float:
    """q_new, qd_new ← :func:`~safetouch.control.limits.track`; returns max |q_new − q_ik|.

    A NaN or inf in ``q_ik`` or ``v_ff`` returns NaN (and leaves the outputs partly
    written): the caller must not use them then.
    """
    lower, upper, a_max = limits.lower, limits.upper, limits.acceleration
    worst = 0.0
    for i in range(q.shape[0]):
        e = q_ik[i] - q[i] - v_ff[i] * dt
        if not math.isfinite(e):  # min/max below would hide a NaN
            return math.nan
        ae = abs(e)
        brake = braking_speed_one(ae, a_max[i], dt)
        v = v_ff[i] + math.copysign(min(ae / dt, brake), e) if ae > 0.0 else v_ff[i]
        v = min(max(v, lo[i]), hi[i])
        p = min(max(q[i] + v * dt, lower[i]), upper[i])
        q_new[i] = p
        qd_new[i] = v
        worst = max(worst, abs(p - q_ik[i]))
    return worst


@kernel
def track_ik_into(
    q: FloatArray,
    q_ik: FloatArray,
    q_ik_prev: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    limits: JointLimits,
    dt: float,
    v_ff: FloatArray,
    q_new: FloatArray,
    qd_new: FloatArray,
) -> float:
    """:func:`track_into` with the IK target's own velocity fed forward: v_ff ←
    (q_ik − q_ik_prev)/dt (the control cycle's tracking, one call; all (n,))."""
    for i in range(q.shape[0]):
        v_ff[i] = (q_ik[i] - q_ik_prev[i]) / dt
    return track_into(q, q_ik, v_ff, lo, hi, limits, dt, q_new, qd_new)


@kernel
def feasible_scale_of(qd_full: FloatArray, lo: FloatArray, hi: FloatArray, s_max: float) -> float:
    """:func:`~safetouch.control.limits.feasible_scale` (all (n,))."""
    s_lo = 0.0
    s_hi = s_max
    for i in range(qd_full.shape[0]):
        v = qd_full[i]
        if v > 1e-15:
            s_lo = max(s_lo, lo[i] / v)
            s_hi = min(s_hi, hi[i] / v)
        elif v < -1e-15:
            s_lo = max(s_lo, hi[i] / v)
            s_hi = min(s_hi, lo[i] / v)
    if s_lo <= s_hi:
        return min(max(1.0, s_lo), s_hi)
    return min(s_lo, s_max)


@kernel
def step_bounds_and_scale(
    q: FloatArray,
    qd_prev: FloatArray,
    q_ik: FloatArray,
    dt: float,
    limits: JointLimits,
    share: float,
    lo: FloatArray,
    hi: FloatArray,
    work: FloatArray,
) -> float:
    """One cycle's bounds and time scale (:class:`~safetouch.control.joint_tracking.JointTracking`).

    lo, hi ← :func:`velocity_bounds_into`; then the time scale
    :func:`feasible_scale_of` of the full step (q_ik − q)/dt within the soft bounds
    [max(lo, min(−v_s, hi)), min(hi, max(v_s, lo))], v_s = share · v_max (the speed a
    moving hand leaves the joints). ``work`` is (3, n) scratch.
    """
    velocity_bounds_into(q, qd_prev, dt, limits, lo, hi)
    qd_full, soft_lo, soft_hi = work[0], work[1], work[2]
    for i in range(q.shape[0]):
        soft = share * limits.velocity[i]
        qd_full[i] = (q_ik[i] - q[i]) / dt
        soft_lo[i] = max(lo[i], min(-soft, hi[i]))
        soft_hi[i] = min(hi[i], max(soft, lo[i]))
    return feasible_scale_of(qd_full, soft_lo, soft_hi, 2.0)


@warm_up_hook
def warm_up() -> None:
    """Compile (or load) the kernels now, outside any control loop (the limits as
    :func:`~safetouch.control.limits.joint_limits` builds them: writeable arrays)."""
    z = np.zeros(1)
    o = np.ones(1)
    limits = JointLimits(-o, o.copy(), o.copy(), o.copy())
    velocity_bounds_into(z, z, 1e-3, limits, z.copy(), z.copy())
    track_into(z, z, z, -o, o, limits, 1e-3, z.copy(), z.copy())
    track_ik_into(z, z, z, -o, o, limits, 1e-3, z.copy(), z.copy(), z.copy())
    step_bounds_and_scale(z, z, z, 1e-3, limits, 1.0, z.copy(), z.copy(), np.zeros((3, 1)))
    feasible_scale_of(o, -o, o, 2.0)
    braking_speed_one(1.0, 1.0, 1e-3)  # limits.braking_speed_scalar calls it directly
