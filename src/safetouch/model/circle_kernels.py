"""Compiled per-pose geometry of the SRS IK: pose check, prefix, circle, joint angles.

THE implementation (numba) of the steps every IK and arc kernel shares; the equations
are those of :mod:`safetouch.model.srs` (eqs. 3–5, Shimizu's joint decomposition). The
numpy / pure-Python twins live in ``tests/model/reference_srs.py`` as the oracle.

**Per-pose setup** (:func:`setup`). Shoulder s = R_P s_ref + t_P (prefix product),
wrist w = R_T w_tool + t_T, q_w = w − s, d = |q_w|; circle centre distance
``h = (l_u² − l_f² + d²)/(2d)`` (eq. 3), radius ``r = √(l_u² − h²)`` (eq. 4); reference
directions u = q_w/d, n₀ (downward vertical ⟂ u, +x fallback), b₀ = n₀ × u; elbow
``cos θ₄ = (d² − l_u² − l_f²)/(2 l_u l_f)``. Every joint-angle ingredient (10 quantities
per elbow sign ε) is a sinusoid ``K₀ sin α + K₁ cos α + K₂`` with
``K = (A₂ x_b + A₃ x_n, A₂ x_n − A₃ x_b, A₁ x_u)``: x_u, x_n, x_b the projections of the
quantity's base-frame x vector on u, n₀, b₀, and ``(A₁, A₂, A₃) = (c_x v_u + ε S v_m,
S v_u − ε c_x v_m, −ε v_w)`` with ``c_x = (l_u + l_f cos θ₄)/d``, ``S = l_f sin θ₄ / d``.

**Joint angles** (:func:`angles`): shoulder ``θ₁ = atan2(σ q₁, −σ q₂)``,
``θ₂ = φ_s + σ arccos q₀``, ``θ₃ = atan2(σ q₃, σ q₄)``; elbow ``θ₄ = ε arccos(cos θ₄)``;
wrist ``θ₅ = atan2(σ q₆, −σ q₇)``, ``θ₆ = φ_w + σ arccos q₅``, ``θ₇ = atan2(σ q₈, σ q₉)``.

**Status codes** (defined in :mod:`safetouch.model.srs`: ``OK``, ``NON_FINITE``,
``NOT_ROTATION``, ``ON_SHOULDER``, ``UNREACHABLE``...) are returned by the kernels
with the measured value and turned into exceptions by :mod:`safetouch.model.robot`
without solving again.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray
from safetouch.model.srs import (
    BAD_LAST_ROW,
    BAD_PREFIX,
    NON_FINITE,
    NOT_ROTATION,
    OK,
    ON_SHOULDER,
    RADIUS_TOL,
    ROW_TOL,
    SINGULAR_TOL,
    STRAIGHT,
    UNREACHABLE,
    VERTICAL_TOL,
    ArmParams,
)

PI = math.pi
TWO_PI = 2.0 * math.pi
Q_SIZE = 23
"""Length of the :func:`angles` output: 13 joint angles and the 10 quantity values."""


class Geometry(NamedTuple):
    """The redundancy circle and sinusoid coefficients of one pose (:func:`setup`).

    Attributes:
        status: :data:`OK`, :data:`ON_SHOULDER`, :data:`UNREACHABLE` or :data:`STRAIGHT`.
        d: shoulder–wrist distance (m).
        reach: signed distance outside the reachable shell (m), ≤ 0 if reachable.
        h: |q_m|, shoulder to circle centre along u (m).
        r: circle radius (m).
        cos_elbow: cosine of the elbow joint angle.
        th4: elbow angle θ₄ for ε = +1 (rad).
        s, w: shoulder and wrist centre, base frame (m).
        u, n0, b0: unit axis and the α = 0, α = π/2 directions.
        R_P: rows of the prefix rotation.
        K: (2, 10, 3) sinusoid coefficients per elbow index and quantity (valid if OK).
    """

    status: int
    d: float
    reach: float
    h: float
    r: float
    cos_elbow: float
    th4: float
    s: tuple[float, float, float]
    w: tuple[float, float, float]
    u: tuple[float, float, float]
    n0: tuple[float, float, float]
    b0: tuple[float, float, float]
    R_P: tuple[tuple[float, float, float], ...]
    K: FloatArray


# --------------------------------------------------------------------------- input checks


@kernel
def pose_status(T: FloatArray) -> tuple[int, float]:  # pragma: no cover - compiled
    """Finite, last row (0, 0, 0, 1) to ROW_TOL, rotation orthonormal to 1e-6 with
    det > 0: (status, |RᵀR − I|)."""
    for i in range(4):
        for j in range(4):
            if not math.isfinite(T[i, j]):
                return NON_FINITE, 0.0
    if (
        abs(T[3, 0]) > ROW_TOL
        or abs(T[3, 1]) > ROW_TOL
        or abs(T[3, 2]) > ROW_TOL
        or abs(T[3, 3] - 1.0) > ROW_TOL
    ):
        return BAD_LAST_ROW, 0.0
    a0, a1, a2 = T[0, 0], T[1, 0], T[2, 0]
    b0, b1, b2 = T[0, 1], T[1, 1], T[2, 1]
    c0, c1, c2 = T[0, 2], T[1, 2], T[2, 2]
    err = max(
        abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0),
        abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0),
        abs(c0 * c0 + c1 * c1 + c2 * c2 - 1.0),
        abs(a0 * b0 + a1 * b1 + a2 * b2),
        abs(a0 * c0 + a1 * c1 + a2 * c2),
        abs(b0 * c0 + b1 * c1 + b2 * c2),
    )
    det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
    if err > 1e-6 or not det > 0.0:
        return NOT_ROTATION, err
    return OK, 0.0


@kernel
def prefix_of(
    P: ArmParams, T: FloatArray, prefix: FloatArray, mode: int, near: FloatArray, out: FloatArray
) -> int:  # pragma: no cover - compiled
    """The prefix angles into ``out`` (p,): ``prefix`` (mode 0), the trunk rule (mode 1)
    or ``near``'s prefix (mode 2); :data:`BAD_PREFIX` if one is not finite, else OK."""
    p = P.n_prefix
    if mode == 0:
        for i in range(p):
            if not math.isfinite(prefix[i]):
                return BAD_PREFIX
            out[i] = prefix[i]
    elif mode == 1:
        trunk_rule(P, T, out)
    else:
        for i in range(p):
            out[i] = near[i]
    return OK


# --------------------------------------------------------------------------- geometry


@kernel
def prefix_product(
    P: ArmParams, theta: FloatArray
) -> tuple[tuple[float, ...], tuple[float, float, float]]:  # pragma: no cover - compiled
    """Prefix product g_P = exp(ξ̂₁θ₁)···exp(ξ̂_pθ_p) (Rodrigues per joint): rotation
    (9 floats, row-major) and translation."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    t0 = t1 = t2 = 0.0
    for i in range(P.n_prefix):
        x, y, z = P.prefix_axes[i, 0], P.prefix_axes[i, 1], P.prefix_axes[i, 2]
        px, py, pz = P.prefix_points[i, 0], P.prefix_points[i, 1], P.prefix_points[i, 2]
        c = math.cos(theta[i])
        s = math.sin(theta[i])
        v = 1.0 - c
        e0, e1, e2 = c + x * x * v, x * y * v - z * s, x * z * v + y * s
        e3, e4, e5 = y * x * v + z * s, c + y * y * v, y * z * v - x * s
        e6, e7, e8 = z * x * v - y * s, z * y * v + x * s, c + z * z * v
        # exp(ξθ) = [E, (I − E) q]
        f0 = px - (e0 * px + e1 * py + e2 * pz)
        f1 = py - (e3 * px + e4 * py + e5 * pz)
        f2 = pz - (e6 * px + e7 * py + e8 * pz)
        t0, t1, t2 = (
            t0 + r0 * f0 + r1 * f1 + r2 * f2,
            t1 + r3 * f0 + r4 * f1 + r5 * f2,
            t2 + r6 * f0 + r7 * f1 + r8 * f2,
        )
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = (
            r0 * e0 + r1 * e3 + r2 * e6,
            r0 * e1 + r1 * e4 + r2 * e7,
            r0 * e2 + r1 * e5 + r2 * e8,
            r3 * e0 + r4 * e3 + r5 * e6,
            r3 * e1 + r4 * e4 + r5 * e7,
            r3 * e2 + r4 * e5 + r5 * e8,
            r6 * e0 + r7 * e3 + r8 * e6,
            r6 * e1 + r7 * e4 + r8 * e7,
            r6 * e2 + r7 * e5 + r8 * e8,
        )
    return (r0, r1, r2, r3, r4, r5, r6, r7, r8), (t0, t1, t2)


@kernel
def trunk_rule(P: ArmParams, T: FloatArray, out: FloatArray) -> None:  # pragma: no cover
    """The paper's "turn the shoulder towards the object" (p ≥ 1 prefix joints).

    The first prefix joint turns so that the shoulder centre (other prefix joints at 0),
    seen along its axis, points at the target's wrist centre — Paden–Kahan subproblem 1
    on the trunk axis — clipped to its limits; the others stay at 0. If either point
    lies on the trunk axis the trunk stays at 0.
    """
    p = P.n_prefix
    for i in range(p):
        out[i] = 0.0
    if p == 0:
        return
    ax, ay, az = P.prefix_axes[0, 0], P.prefix_axes[0, 1], P.prefix_axes[0, 2]
    px, py, pz = P.prefix_points[0, 0], P.prefix_points[0, 1], P.prefix_points[0, 2]
    a0, a1, a2 = P.s_ref[0] - px, P.s_ref[1] - py, P.s_ref[2] - pz
    k = a0 * ax + a1 * ay + a2 * az
    a0, a1, a2 = a0 - k * ax, a1 - k * ay, a2 - k * az
    wx, wy, wz = P.w_tool[0], P.w_tool[1], P.w_tool[2]
    b0 = T[0, 0] * wx + T[0, 1] * wy + T[0, 2] * wz + T[0, 3] - px
    b1 = T[1, 0] * wx + T[1, 1] * wy + T[1, 2] * wz + T[1, 3] - py
    b2 = T[2, 0] * wx + T[2, 1] * wy + T[2, 2] * wz + T[2, 3] - pz
    k = b0 * ax + b1 * ay + b2 * az
    b0, b1, b2 = b0 - k * ax, b1 - k * ay, b2 - k * az
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if na > 1e-9 and nb > 1e-9:
        cr = ax * (a1 * b2 - a2 * b1) + ay * (a2 * b0 - a0 * b2) + az * (a0 * b1 - a1 * b0)
        th = math.atan2(cr, a0 * b0 + a1 * b1 + a2 * b2)
        out[0] = min(max(th, P.lower[0]), P.upper[0])


@kernel
def setup(P: ArmParams, T: FloatArray, prefix: FloatArray) -> Geometry:  # pragma: no cover
    """Redundancy circle (eqs. 3–4), reference frame and sinusoid coefficients of one
    pose (see the module docstring). The circle is filled in even when the status is
    not OK (r = 0 out of reach; the +x fallback for d ≈ 0); K only when OK."""
    RP, tP = prefix_product(P, prefix)
    sx_, sy_, sz_ = P.s_ref[0], P.s_ref[1], P.s_ref[2]
    s0 = RP[0] * sx_ + RP[1] * sy_ + RP[2] * sz_ + tP[0]
    s1 = RP[3] * sx_ + RP[4] * sy_ + RP[5] * sz_ + tP[1]
    s2 = RP[6] * sx_ + RP[7] * sy_ + RP[8] * sz_ + tP[2]
    a, b, c = P.w_tool[0], P.w_tool[1], P.w_tool[2]
    w0 = T[0, 0] * a + T[0, 1] * b + T[0, 2] * c + T[0, 3]
    w1 = T[1, 0] * a + T[1, 1] * b + T[1, 2] * c + T[1, 3]
    w2 = T[2, 0] * a + T[2, 1] * b + T[2, 2] * c + T[2, 3]
    qx, qy, qz = w0 - s0, w1 - s1, w2 - s2
    d2 = qx * qx + qy * qy + qz * qz
    d = math.sqrt(d2)
    l_u, l_f = P.l_u, P.l_f
    reach = max(d - (l_u + l_f), abs(l_u - l_f) - d)
    status = OK
    dd = d
    if d <= SINGULAR_TOL:
        status = ON_SHOULDER
        dd = 1.0
        qx, qy, qz = 1.0, 0.0, 0.0
    elif reach > 0.0:
        status = UNREACHABLE
    h = (l_u * l_u - l_f * l_f + dd * dd) / (2.0 * dd)  # eq. (3)
    r2 = l_u * l_u - h * h
    r = math.sqrt(r2) if r2 > 0.0 else 0.0  # eq. (4)
    if status == OK and r <= RADIUS_TOL:
        status = STRAIGHT
    nq = math.sqrt(qx * qx + qy * qy + qz * qz)
    ux, uy, uz = qx / nq, qy / nq, qz / nq
    nx, ny, nz = uz * ux, uz * uy, uz * uz - 1.0
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn < VERTICAL_TOL:
        nx, ny, nz = 1.0 - ux * ux, -ux * uy, -ux * uz
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    bx, by, bz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    c4 = (dd * dd - l_u * l_u - l_f * l_f) / (2.0 * l_u * l_f)
    c4 = 1.0 if c4 > 1.0 else (-1.0 if c4 < -1.0 else c4)
    K = np.empty((2, 10, 3))
    if status == OK:
        # Projections (x·u, x·n0, x·b0) of the 6 base-frame x vectors: shoulder R_P x
        # (x = a, b, a×b), wrist R_T (R0ᵀ x) (x = c, b, c×b).
        X = np.empty((6, 3))
        for k in range(6):
            if k < 3:
                v0, v1, v2 = P.sh_x[k, 0], P.sh_x[k, 1], P.sh_x[k, 2]
                y0 = RP[0] * v0 + RP[1] * v1 + RP[2] * v2
                y1 = RP[3] * v0 + RP[4] * v1 + RP[5] * v2
                y2 = RP[6] * v0 + RP[7] * v1 + RP[8] * v2
            else:
                v0, v1, v2 = P.wr_x[k - 3, 0], P.wr_x[k - 3, 1], P.wr_x[k - 3, 2]
                y0 = T[0, 0] * v0 + T[0, 1] * v1 + T[0, 2] * v2
                y1 = T[1, 0] * v0 + T[1, 1] * v1 + T[1, 2] * v2
                y2 = T[2, 0] * v0 + T[2, 1] * v1 + T[2, 2] * v2
            X[k, 0] = y0 * ux + y1 * uy + y2 * uz
            X[k, 1] = y0 * nx + y1 * ny + y2 * nz
            X[k, 2] = y0 * bx + y1 * by + y2 * bz
        s4 = math.sqrt(1.0 - c4 * c4)
        cx = (l_u + l_f * c4) / d
        S = l_f * s4 / d
        A = np.empty((6, 3))
        for ei in range(2):
            e = 1.0 if ei == 0 else -1.0
            # (A₁, A₂, A₃) of the 6 arm-frame v vectors: shoulder c, b, c×b; wrist
            # R₄(a, b, a×b).
            for k in range(6):
                if k < 3:
                    vu, vm, vw = P.sh_v[k, 0], P.sh_v[k, 1], P.sh_v[k, 2]
                else:
                    o = P.wr_v[k - 3]
                    vu = c4 * o[0] + e * s4 * o[1]
                    vm = c4 * o[2] + e * s4 * o[3]
                    vw = o[4]
                A[k, 0] = cx * vu + e * S * vm
                A[k, 1] = S * vu - e * cx * vm
                A[k, 2] = -e * vw
            for j in range(10):
                # quantity j = (x index, v index): shoulder f, b·Rc, (a×b)·Rc, a·Rb,
                # a·R(c×b); wrist f, c·Rb, c·R(a×b), b·Ra, (c×b)·Ra.
                if j < 3:
                    xi, vi = j, 0
                elif j < 5:
                    xi, vi = 0, j - 2
                elif j < 8:
                    xi, vi = 3, j - 2
                else:
                    xi, vi = j - 4, 3
                xu, xn, xb = X[xi, 0], X[xi, 1], X[xi, 2]
                a1, a2, a3 = A[vi, 0], A[vi, 1], A[vi, 2]
                K[ei, j, 0] = a2 * xb + a3 * xn
                K[ei, j, 1] = a2 * xn - a3 * xb
                K[ei, j, 2] = a1 * xu
    return Geometry(
        status,
        d,
        reach,
        h,
        r,
        c4,
        math.acos(c4),
        (s0, s1, s2),
        (w0, w1, w2),
        (ux, uy, uz),
        (nx, ny, nz),
        (bx, by, bz),
        ((RP[0], RP[1], RP[2]), (RP[3], RP[4], RP[5]), (RP[6], RP[7], RP[8])),
        K,
    )


@kernel
def geometry_value(g: Geometry) -> float:  # pragma: no cover - compiled
    """The measured value of a geometry status: reach (UNREACHABLE), d (ON_SHOULDER),
    r (STRAIGHT)."""
    if g.status == UNREACHABLE:
        return g.reach
    if g.status == ON_SHOULDER:
        return g.d
    return g.r


@kernel
def wrap(x: float) -> float:  # pragma: no cover - compiled
    """x wrapped to [−π, π) (for x within 2π of that range; else by the modulo)."""
    if x >= PI:
        x -= TWO_PI
        return x if x >= -PI else (x + PI) % TWO_PI - PI
    if x < -PI:
        x += TWO_PI
        return x if x < PI else (x + PI) % TWO_PI - PI
    return x


@kernel
def _flip(theta: float, y: float, x: float) -> float:  # pragma: no cover - compiled
    """atan2(y, x) for (y, x) = −(the arguments of θ = atan2(−y, −x)): the other
    branch σ = −1 of a tangent-type joint is θ ∓ π — one libm call saved per joint
    (equal to within one ulp of π; the sign-of-zero cases θ = ±0 call atan2)."""
    if theta > 0.0:
        return theta - PI
    if theta < 0.0:
        return theta + PI
    return math.atan2(y, x)


@kernel
def _spherical_joint(
    v: FloatArray, k: int, phi: float, Q: FloatArray, o: int
) -> None:  # pragma: no cover - compiled
    """The three angles of the shoulder (``k = 0``, ``o = 0``) or the wrist (``k = 5``,
    ``o = 6``) for both of its branches, from its five quantity values ``v[k:k+5]``:
    ``Q[o:o+3]`` for σ = +1, ``Q[o+3:o+6]`` for σ = −1. The middle angle is
    ``wrap(φ ± arccos(clip(v[k], −1, 1)))`` (φ the joint's offset angle ``phi``), the
    outer two ``atan2`` of the quantity pairs and, for σ = −1, their flips."""
    f = v[k]
    f = 1.0 if f > 1.0 else (-1.0 if f < -1.0 else f)
    ac = math.acos(f)
    Q[o] = math.atan2(v[k + 1], -v[k + 2])
    Q[o + 1] = wrap(phi + ac)
    Q[o + 2] = math.atan2(v[k + 3], v[k + 4])
    Q[o + 3] = _flip(Q[o], -v[k + 1], v[k + 2])
    Q[o + 4] = wrap(phi - ac)
    Q[o + 5] = _flip(Q[o + 2], -v[k + 3], -v[k + 4])


@kernel
def angles(
    K: FloatArray,
    th4: float,
    phi_s: float,
    phi_w: float,
    ei: int,
    sa: float,
    ca: float,
    Q: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Arm joint angles of the 4 branches of elbow index ei at (sin α, cos α), from the
    geometry's quantity coefficients ``K = g.K``, elbow angle ``th4 = g.th4`` and the
    arm's offset angles ``phi_s = P.phi_s``, ``phi_w = P.phi_w``: Q[0:3] shoulder
    σ = +1, Q[3:6] shoulder σ = −1, Q[6:9] wrist σ = +1, Q[9:12] wrist σ = −1 (before any
    limit fitting), Q[12] the elbow θ₄ = ε arccos(cos θ₄); Q[13:23] the 10 quantity
    values. (Plain numbers, not the ``ArmParams`` and ``Geometry`` records: numba
    lowers a record argument field by field in every function that takes it, which
    cost this small kernel ~5 s of compile.)"""
    v = Q[13:23]
    for j in range(10):
        v[j] = sa * K[ei, j, 0] + ca * K[ei, j, 1] + K[ei, j, 2]
    _spherical_joint(v, 0, phi_s, Q, 0)
    _spherical_joint(v, 5, phi_w, Q, 6)
    Q[12] = th4 if ei == 0 else -th4


# --------------------------------------------------------------------------- public


@kernel
def circle_one(
    T: FloatArray, prefix: FloatArray, mode: int, P: ArmParams
) -> tuple[int, float, FloatArray, Geometry]:  # pragma: no cover - compiled
    """The redundancy circle of one pose (``Robot.redundancy_circle``): (status, value,
    prefix used, geometry); status is a pose or prefix error, or the geometry's own."""
    pre = np.empty(P.n_prefix)
    st, val = pose_status(T)
    if st == OK:
        st = prefix_of(P, T, prefix, mode, prefix, pre)
    if st != OK:
        pre[:] = 0.0
        return st, val, pre, setup(P, np.eye(4), pre)
    g = setup(P, T, pre)
    return g.status, 0.0, pre, g


@kernel
def trunk_rule_one(
    T: FloatArray, P: ArmParams
) -> tuple[int, float, FloatArray]:  # pragma: no cover
    """``Robot.choose_prefix``: (pose status, value, the trunk rule's prefix angles)."""
    pre = np.zeros(P.n_prefix)
    st, val = pose_status(T)
    if st == OK:
        trunk_rule(P, T, pre)
    return st, val, pre


@warm_up_hook
def warm_up() -> None:
    """Compile ``circle_one`` and ``trunk_rule_one`` (one compile serves every robot:
    the :class:`ArmParams` field types do not depend on the number of joints)."""
    from safetouch.model.srs import example_params

    P = example_params()
    T = np.eye(4)
    T[:3, 3] = (0.2, 0.3, 0.1)
    circle_one(T, np.zeros(P.n_prefix), 0, P)
    trunk_rule_one(T, P)
