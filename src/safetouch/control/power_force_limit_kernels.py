"""Compiled (numba) speed caps of :class:`~safetouch.control.power_force_limit.LinkSpeedLimiter`.

The public wrapper documents the equations (ISO/TS 15066 Annex A, v_max = F_T/√(μ k) with
the effective mass along the motion). This module holds the scalar loops: the point
Jacobians straight from the measured link frames, J M⁻¹ Jᵀ through a Cholesky factor of
M (no explicit inverse), the smallest eigenvalue of that 3 × 3 matrix by Jacobi
rotations, and the per-cycle speed scale — one dispatch per call instead of dozens of
small numpy operations. Also the point-Jacobian products other units of the cycle need:
:func:`joint_torque_add` (τ += J_pᵀ f, the collision monitor's skin compensation) and
:func:`point_speed` (|J_p q̇|, the speed of the skin's contact points in the cycle's
sensing).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safetouch.control.limits import JointLimits
from safetouch.control.limits_kernels import step_bounds_and_scale
from safetouch.control.power_force_limit import (
    LIMITER_MIN_INVERSE_MASS,
    LIMITER_MIN_SPEED,
    LimiterParams,
)
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray


@kernel
def _column(
    frames: FloatArray, axes: FloatArray, j: int, p0: float, p1: float, p2: float
) -> tuple[float, float, float]:
    """Column j of a point Jacobian, v_j + ω_j × p, for the base-frame point p: the
    space-Jacobian column (v_j, ω_j) = (o_j × ω_j, R_j a_j) of link frame j."""
    G = frames[j]
    a = axes[j]
    w0 = G[0, 0] * a[0] + G[0, 1] * a[1] + G[0, 2] * a[2]
    w1 = G[1, 0] * a[0] + G[1, 1] * a[1] + G[1, 2] * a[2]
    w2 = G[2, 0] * a[0] + G[2, 1] * a[1] + G[2, 2] * a[2]
    o0, o1, o2 = G[0, 3], G[1, 3], G[2, 3]
    return (
        (o1 * w2 - o2 * w1) + (w1 * p2 - w2 * p1),
        (o2 * w0 - o0 * w2) + (w2 * p0 - w0 * p2),
        (o0 * w1 - o1 * w0) + (w0 * p1 - w1 * p0),
    )


@kernel
def point_jacobian_into(
    frames: FloatArray, axes: FloatArray, link: int, point: FloatArray, J: FloatArray
) -> tuple[float, float, float]:
    """J (3, n) ← the linear Jacobian of ``point`` (link frame) on ``link``; returns the
    point in the base frame. Column j ≤ link is v_j + ω_j × p with the space-Jacobian
    column (v_j, ω_j) = (o_j × ω_j, R_j a_j); the later columns are zero."""
    n = J.shape[1]
    F = frames[link]
    p0 = F[0, 0] * point[0] + F[0, 1] * point[1] + F[0, 2] * point[2] + F[0, 3]
    p1 = F[1, 0] * point[0] + F[1, 1] * point[1] + F[1, 2] * point[2] + F[1, 3]
    p2 = F[2, 0] * point[0] + F[2, 1] * point[1] + F[2, 2] * point[2] + F[2, 3]
    for j in range(n):
        if j > link:
            J[0, j] = 0.0
            J[1, j] = 0.0
            J[2, j] = 0.0
            continue
        J[0, j], J[1, j], J[2, j] = _column(frames, axes, j, p0, p1, p2)
    return p0, p1, p2


@kernel
def _times(J: FloatArray, qd: FloatArray) -> tuple[float, float, float]:
    """J q̇ for a (3, n) Jacobian."""
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    for j in range(qd.shape[0]):
        v0 += J[0, j] * qd[j]
        v1 += J[1, j] * qd[j]
        v2 += J[2, j] * qd[j]
    return v0, v1, v2


@kernel
def _cholesky_upper(M: FloatArray, L: FloatArray) -> None:
    """L (n, n) lower ← the Cholesky factor of the symmetric M, read from its upper
    triangle only (pinocchio's ``crba`` fills that one)."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = M[j, i]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0


@kernel
def _min_eigenvalue3(A: FloatArray) -> float:
    """Smallest eigenvalue of a symmetric 3 × 3 matrix (cyclic Jacobi rotations)."""
    a = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            a[i, j] = A[i, j]
    for _ in range(50):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(3):  # columns p, q
                    arp = a[r, p]
                    arq = a[r, q]
                    a[r, p] = c * arp - s * arq
                    a[r, q] = s * arp + c * arq
                for r in range(3):  # rows p, q
                    apr = a[p, r]
                    aqr = a[q, r]
                    a[p, r] = c * apr - s * aqr
                    a[q, r] = s * apr + c * aqr
    return min(a[0, 0], a[1, 1], a[2, 2])


@kernel
def refresh_caps(
    frames: FloatArray,
    M: FloatArray,
    qd: FloatArray,
    start: int,
    count: int,
    params: LimiterParams,
    jacobians: FloatArray,
    caps: FloatArray,
    qd_des: FloatArray,
) -> float:
    """Points ``start``, ``start + 1``, … (``count`` of them, modulo k): their Jacobians
    into ``jacobians`` (k, 3, n) and their speed caps into ``caps`` (k,) m/s, at the
    link ``frames`` (n, 4, 4), mass matrix ``M`` (n, n, upper triangle read) and
    joint velocity ``qd`` (n,). See :meth:`LinkSpeedLimiter.update`. Returns
    :func:`speed_scale` of ``qd_des`` (n,) with the refreshed caps (the cycle's limiter
    in one call)."""
    n = M.shape[0]
    k_all = caps.shape[0]
    L = np.empty((n, n))
    _cholesky_upper(M, L)
    Y = np.empty((n, 3))
    A = np.empty((3, 3))
    for c in range(count):
        k = (start + c) % k_all
        J = jacobians[k]
        link = params.links[k]
        point_jacobian_into(frames, params.axes, link, params.points[k], J)
        # A = J M⁻¹ Jᵀ = Yᵀ Y with L Y = Jᵀ (M = L Lᵀ).
        for i in range(n):
            for r in range(3):
                t = J[r, i]
                for m in range(i):
                    t -= L[i, m] * Y[m, r]
                Y[i, r] = t / L[i, i]
        for r in range(3):
            for s in range(r, 3):
                t = 0.0
                for i in range(n):
                    t += Y[i, r] * Y[i, s]
                A[r, s] = t
                A[s, r] = t
        v0, v1, v2 = _times(J, qd)
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if speed > LIMITER_MIN_SPEED:
            u0, u1, u2 = v0 / speed, v1 / speed, v2 / speed
            inv = (
                u0 * (A[0, 0] * u0 + A[0, 1] * u1 + A[0, 2] * u2)
                + u1 * (A[1, 0] * u0 + A[1, 1] * u1 + A[1, 2] * u2)
                + u2 * (A[2, 0] * u0 + A[2, 1] * u1 + A[2, 2] * u2)
            )
        else:  # no direction: the largest effective mass, the most conservative
            inv = _min_eigenvalue3(A)
        m_h = params.human_mass[k]
        if inv <= LIMITER_MIN_INVERSE_MASS:
            mu = m_h  # m_R = inf: μ = (1/m_H + 0)⁻¹
        else:
            mu = 1.0 / (1.0 / m_h + 1.0 / (1.0 / inv))
        caps[k] = params.force[k] / math.sqrt(mu * params.stiffness[k])
    return speed_scale(jacobians, caps, qd_des)


@kernel
def bounds_and_caps(bounds: tuple[Any, ...], at_most_one: bool, refresh: tuple[Any, ...]) -> float:
    """The time scale of one cycle's step with the joint limits and the link speed caps
    in one call (``JointTracking.command``): s_j ←
    :func:`~safetouch.control.limits_kernels.step_bounds_and_scale` of ``bounds`` (its
    arguments q, q̇_prev, q_ik, dt, limits, share, lo, hi, work; work's row 0 becomes
    the full step (q_ik − q)/dt), at most 1 where ``at_most_one``; s_c ←
    :func:`refresh_caps` of ``refresh`` (its arguments frames, M, q̇, start, count,
    params, jacobians, caps) and the speed scale of that full step. Returns
    min(s_j, s_c)."""
    scale = step_bounds_and_scale(*bounds)
    if scale > 1.0 and at_most_one:
        scale = 1.0
    return min(scale, refresh_caps(*refresh, bounds[8][0]))


@kernel
def speed_scale(jacobians: FloatArray, caps: FloatArray, qd: FloatArray) -> float:
    """Largest s ≤ 1 with s·|J_k q̇| ≤ caps_k for every point (1 if none binds; a point
    at rest never binds, a cap of 0 on a moving point gives 0)."""
    worst = 0.0
    for k in range(caps.shape[0]):
        v0, v1, v2 = _times(jacobians[k], qd)
        s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if s > 0.0:
            ratio = s / caps[k]
            if ratio > worst:
                worst = ratio
    return 1.0 if worst <= 1.0 else 1.0 / worst


@kernel
def joint_torque_add(
    frames: FloatArray,
    axes: FloatArray,
    link: int,
    point: FloatArray,
    direction: FloatArray,
    magnitude: float,
    out: FloatArray,
    tangential: FloatArray,
) -> None:
    """out (n,) += J_pᵀ f: the joint torques (N·m) of the force f = ``magnitude`` (N)
    · ``direction`` (3,) (a unit vector) at the base-frame point ``point`` (3,) m on
    ``link``, τ_j = (v_j + ω_j × p)·f for j ≤ link (link frames ``frames`` (n, 4, 4));
    and ``tangential`` (n,) += |f| |c_j − (c_j·d) d| with c_j = v_j + ω_j × p: the
    largest torque on joint j of a force of that size across ``direction`` (N·m), the
    bound of what a sensor of normal forces cannot see."""
    d0, d1, d2 = direction[0], direction[1], direction[2]
    for j in range(link + 1):
        c0, c1, c2 = _column(frames, axes, j, point[0], point[1], point[2])
        cn = c0 * d0 + c1 * d1 + c2 * d2
        out[j] += magnitude * cn
        t0, t1, t2 = c0 - cn * d0, c1 - cn * d1, c2 - cn * d2
        tangential[j] += abs(magnitude) * math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)


@kernel
def point_speed(
    frames: FloatArray, axes: FloatArray, link: int, point: FloatArray, qd: FloatArray
) -> float:
    """|J_p q̇| (m/s): the speed of the base-frame point ``point`` (3,) m fixed on
    ``link`` at joint velocity ``qd`` (n,), Σ_{j ≤ link} (v_j + ω_j × p) q̇_j."""
    p0, p1, p2 = point[0], point[1], point[2]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for j in range(link + 1):
        c0, c1, c2 = _column(frames, axes, j, p0, p1, p2)
        s0 += c0 * qd[j]
        s1 += c1 * qd[j]
        s2 += c2 * qd[j]
    return math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)


@warm_up_hook
def _warm_up() -> None:
    n = 2
    frames = np.zeros((n, 4, 4))
    for i in range(n):
        frames[i] = np.eye(4)
    axes = np.ascontiguousarray(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]))
    params = LimiterParams(
        axes,
        np.zeros(1, dtype=np.int64),
        np.array([[0.1, 0.0, 0.0]]),
        np.ones(1),
        np.ones(1),
        np.ones(1),
    )
    jac = np.zeros((1, 3, n))
    caps = np.zeros(1)
    # pinocchio's crba returns M C-ordered (the limiter makes sure of it).
    refresh_caps(frames, np.eye(n), np.zeros(n), 0, 1, params, jac, caps, np.zeros(n))
    speed_scale(jac, caps, np.zeros(n))
    o = np.ones(n)
    limits = JointLimits(-o, o.copy(), o.copy(), o.copy())
    z = np.zeros(n)
    bounds = (z, z, z, 1e-3, limits, 1.0, z.copy(), z.copy(), np.zeros((3, n)))
    bounds_and_caps(bounds, True, (frames, np.eye(n), z, 0, 1, params, jac, caps))
    joint_torque_add(frames, axes, 1, np.zeros(3), np.zeros(3), 0.0, np.zeros(n), np.zeros(n))
    point_speed(frames, axes, 1, np.zeros(3), np.zeros(n))
