"""Compiled (numba) step of the arm angle α: one call per cycle of the elbow behaviour.

:mod:`safetouch.control.redundancy` documents the equations and wraps this kernel
(:func:`~safetouch.control.redundancy.alpha_step`). The Python form — a dozen small
functions on 3-vectors plus two IK calls through Python for ∂q/∂α — cost ~100 µs a
cycle; here the touch drive, the preferred posture and repellors, the joints' caps on
α̇ and α̈ (two closed-form IK solves), the rate limits with braking before the arc's
edges and the clamp run in one call. The operations keep the Python form's order (the
oracle in ``tests/control/reference_redundancy.py``).

Not tracked by numba's cache: ``ik_one`` (:mod:`safetouch.model.ik_kernels`) and
``braking_speed_one`` (:mod:`safetouch.control.limits_kernels`) are compiled into this
kernel; touch this file after changing them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from safetouch.control.limits_kernels import braking_speed_one
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.ik_kernels import ik_one
from safetouch.model.lie import FloatArray
from safetouch.model.srs import ArmParams


class ElbowParams(NamedTuple):
    """The elbow settings and the arm's constants the kernel reads (built by
    ``ElbowMotion`` from ``ElbowConfig``, the robot and its chain)."""

    deadband: float  # N, tangential pushes below this are ignored
    admittance: float  # m/(N·s)
    lambda_preferred: float  # 1/s
    repel_strength: float  # rad/s
    repel_range: float  # rad
    rate_max: float  # rad/s
    accel_max: float  # rad/s²
    boundary_margin: float  # rad
    dt: float  # s
    caps_step: float  # rad, the finite difference of ∂q/∂α
    velocity_limit: FloatArray  # (n,) rad/s
    acceleration_limit: FloatArray  # (n,) rad/s²
    point_frame: np.ndarray  # (3,) int64, link frame carrying shoulder, elbow, wrist
    point_joint: np.ndarray  # (3,) int64, joints moving each point
    points_local: FloatArray  # (3, 3) the points in those frames (m)
    points_ref: FloatArray  # (3, 4) homogeneous points at the reference (m)


@kernel
def alpha_step(
    frames: FloatArray,
    push_points: FloatArray,
    push_forces: FloatArray,
    alpha: float,
    alpha_pref: float,
    alpha_rate: float,
    settling: bool,
    has_arc: bool,
    lo: float,
    hi: float,
    rate_in: float,
    T_des: FloatArray,
    prefix: FloatArray,
    q_ik: FloatArray,
    arm: ArmParams,
    share: float,
    p: ElbowParams,
) -> tuple[float, float, float, bool]:
    """(α, α̇, α_pref, settling) after one cycle; see ``redundancy.alpha_step``."""
    dt = p.dt
    bounded = has_arc and math.isfinite(lo)
    if has_arc:
        # touch drive from the elbow pushes (base frame)
        drive = 0.0
        felt = False
        k = push_points.shape[0]
        if k > 0:
            pts = np.empty((3, 3))
            for m in range(3):
                if p.point_joint[m] == 0:
                    for ax in range(3):
                        pts[m, ax] = p.points_ref[m, ax]
                else:
                    F = frames[p.point_frame[m]]
                    x = p.points_local[m]
                    for ax in range(3):
                        pts[m, ax] = F[ax, 0] * x[0] + F[ax, 1] * x[1] + F[ax, 2] * x[2] + F[ax, 3]
            s0, s1, s2 = pts[0, 0], pts[0, 1], pts[0, 2]
            e0, e1, e2 = pts[1, 0], pts[1, 1], pts[1, 2]
            w0, w1, w2 = pts[2, 0] - s0, pts[2, 1] - s1, pts[2, 2] - s2
            nsw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            u0, u1, u2 = w0 / nsw, w1 / nsw, w2 / nsw
            proj = (e0 - s0) * u0 + (e1 - s1) * u1 + (e2 - s2) * u2
            r0 = e0 - (s0 + proj * u0)
            r1 = e1 - (s1 + proj * u1)
            r2 = e2 - (s2 + proj * u2)
            r = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if r >= 1e-6:
                r0, r1, r2 = r0 / r, r1 / r, r2 / r
                t0 = r1 * u2 - r2 * u1
                t1 = r2 * u0 - r0 * u2
                t2 = r0 * u1 - r1 * u0
                se0, se1, se2 = e0 - s0, e1 - s1, e2 - s2
                L2 = se0 * se0 + se1 * se1 + se2 * se2
                for c in range(k):
                    f = push_forces[c]
                    ft = f[0] * t0 + f[1] * t1 + f[2] * t2
                    if abs(ft) <= p.deadband:
                        continue
                    felt = True
                    ft -= math.copysign(p.deadband, ft)
                    x = push_points[c]
                    along = (x[0] - s0) * se0 + (x[1] - s1) * se1 + (x[2] - s2) * se2
                    frac = min(1.0, max(0.0, along / L2))
                    drive += p.admittance * frac * ft / r
        # touched: the push drives α; just released: α̇ brakes, the rest posture follows
        if felt:
            settling = True
        elif settling and abs(alpha_rate) < 1e-9:
            settling = False
        if felt:
            rate = drive
        elif settling:
            rate = 0.0
        else:
            rate = -p.lambda_preferred * math.sin(alpha - alpha_pref)
        if bounded:
            w = p.repel_range
            b_lo = max(0.0, 1.0 - max(alpha - lo, 0.0) / w)
            b_hi = max(0.0, 1.0 - max(hi - alpha, 0.0) / w)
            rate += p.repel_strength * (b_lo * b_lo - b_hi * b_hi)
        rate = max(-p.rate_max, min(p.rate_max, rate))
    else:
        rate = rate_in
    # the joints' caps on α̇ and α̈, from ∂q/∂α by a finite difference of the IK
    rate_cap = math.inf
    accel_cap = math.inf
    if rate != 0.0 or alpha_rate != 0.0:
        n = q_ik.shape[0]
        qa = np.empty((1, n))
        qb = np.empty((1, n))
        h = p.caps_step
        # typed, not literal, 0 and True: a literal argument would compile a second
        # ik_one (~7 s of CPU) instead of loading the one ik_kernels' warm-up cached
        given, within = np.int64(0), np.bool_(True)
        if ik_one(T_des, alpha, prefix, given, q_ik, arm, within, qa)[0] == 1:
            if ik_one(T_des, alpha + h, prefix, given, qa[0], arm, within, qb)[0] == 1:
                for j in range(n):
                    dq = abs(qb[0, j] - qa[0, j]) / h + 1e-9
                    c_rate = share * p.velocity_limit[j] / dq
                    c_acc = 0.5 * p.acceleration_limit[j] / dq
                    rate_cap = c_rate if j == 0 else min(rate_cap, c_rate)
                    accel_cap = c_acc if j == 0 else min(accel_cap, c_acc)
    # rate limits, braking before the arc's edges (minus the margin)
    a = min(p.accel_max, accel_cap)
    rate = min(max(rate, -rate_cap), rate_cap)
    rate = min(max(rate, alpha_rate - a * dt), alpha_rate + a * dt)
    margin = p.boundary_margin
    if bounded:
        up = braking_speed_one(hi - margin - alpha, a, dt)
        down = braking_speed_one(alpha - (lo + margin), a, dt)
        rate = min(max(rate, -down), up)
    new = alpha + rate * dt
    if bounded:
        c_lo, c_hi = lo + margin, hi - margin
        new = (lo + hi) / 2.0 if c_lo > c_hi else min(max(new, c_lo), c_hi)
    if settling:
        alpha_pref = new
    return new, (new - alpha) / dt, alpha_pref, settling


def example_params(n: int) -> ElbowParams:
    """Settings of the argument types ``ElbowMotion`` passes (fresh float64 and int64)."""
    one = np.ones(n)
    idx = np.zeros(3, dtype=np.int64)
    return ElbowParams(
        1.0, 0.03, 1.0, 1.0, 0.3, 0.5, 2.0, 0.05, 1e-3, 1e-4,
        one, one.copy(), idx, idx.copy(), np.zeros((3, 3)), np.zeros((3, 4)),
    )  # fmt: skip


@warm_up_hook
def warm_up() -> None:
    """Compile ``alpha_step`` for the argument types ``ElbowMotion`` passes."""
    from safetouch.model.srs import example_params as arm_example

    arm = arm_example()
    n = arm.n_prefix + 7
    T = np.eye(4)
    T[:3, 3] = (0.2, 0.3, 0.1)
    e = np.empty((0, 3))
    alpha_step(
        np.zeros((n, 4, 4)), e, e.copy(), 0.1, 0.0, 0.1, False, True, -1.0, 1.0, 0.0,
        T, np.zeros(arm.n_prefix), np.zeros(n), arm, 0.5, example_params(n),
    )  # fmt: skip
