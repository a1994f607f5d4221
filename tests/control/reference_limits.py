"""Test oracle: the numpy braking curve the compiled ``braking_speed_one`` replaced.

Vectorised over joints, as ``safetouch.control.limits.braking_speed`` was before the
kernel became the one implementation. ``test_limits.py`` uses it to build the expected
velocity bounds independently and checks the kernel against it.
"""

from __future__ import annotations

import numpy as np

from safetouch.model.lie import FloatArray


def braking_speed(distance: FloatArray, accel: FloatArray, dt: float) -> FloatArray:
    """Largest speed from which braking at ``accel`` per step stops within ``distance``.

    ``v = a(−dt/2 + sqrt(dt²/4 + 2(d − a·dt²/8)/a))``; all (n,), d clipped at 0.
    """
    d = np.maximum(distance - accel * dt * dt / 8.0, 0.0)
    return accel * (np.sqrt(dt * dt / 4.0 + 2.0 * d / accel) - dt / 2.0)


def step_bounds_and_scale(
    q: FloatArray,
    qd_prev: FloatArray,
    q_ik: FloatArray,
    dt: float,
    lower: FloatArray,
    upper: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
    share: float,
) -> tuple[FloatArray, FloatArray, float]:
    """The numpy form of one cycle's bounds and time scale, as ``JointTracking.command``
    computed them before the fused kernel (``limits_kernels.step_bounds_and_scale``):
    the velocity bounds, the soft bounds of a moving hand and the feasible scale."""
    from safetouch.control.limits import feasible_scale, velocity_bounds

    lo, hi = velocity_bounds(q, qd_prev, dt, lower, upper, v_max, a_max)
    soft = share * v_max
    scale = feasible_scale(
        (q_ik - q) / dt,
        np.maximum(lo, np.minimum(-soft, hi)),
        np.minimum(hi, np.maximum(soft, lo)),
    )
    return lo, hi, scale
