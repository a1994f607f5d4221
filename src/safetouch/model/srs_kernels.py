"""Compiled (numba) kernels of the closed-form SRS IK and the feasible arm angles.

The same equations as :mod:`safetouch.model.srs` (eqs. 3–5, Shimizu's joint
decomposition) and :mod:`safetouch.model.arm_angles` (joint-limit roots, the wrist rule
of eqs. 6–13, sphere and capsule sectors), written as scalar loops over plain float64
arrays and compiled with ``@njit(cache=True, nogil=True, error_model="numpy")`` (no
ZeroDivisionError checks: every division here has a non-zero divisor by construction).
The numpy / pure-Python implementations there stay the readable reference; the tests
check that both agree.

This module is imported lazily (first IK call), so ``import safetouch`` does not load
numba; each kernel compiles on its first call (or loads from numba's on-disk cache).

**Constants.** :func:`pack` flattens an :class:`~safetouch.model.srs.SRSArm` into one
float64 vector ``C`` (one array argument is cheaper to pass than twenty); the offsets
are the module constants below.

**Per-pose setup** (:func:`_setup`). Shoulder s = R_P s_ref + t_P (prefix product),
wrist w = R_T w_tool + t_T, q_w = w − s, d = |q_w|; circle centre distance
``h = (l_u² − l_f² + d²)/(2d)`` (eq. 3), radius ``r = √(l_u² − h²)`` (eq. 4); reference
directions u = q_w/d, n₀ (downward vertical ⟂ u, +x fallback), b₀ = n₀ × u; elbow
``cos θ₄ = (d² − l_u² − l_f²)/(2 l_u l_f)``. Every joint-angle ingredient (10 quantities
per elbow sign ε) is a sinusoid ``K₀ sin α + K₁ cos α + K₂`` with
``K = (A₂ x_b + A₃ x_n, A₂ x_n − A₃ x_b, A₁ x_u)``: x_u, x_n, x_b the projections of the
quantity's base-frame x vector on u, n₀, b₀, and ``(A₁, A₂, A₃) = (c_x v_u + ε S v_m,
S v_u − ε c_x v_m, −ε v_w)`` with ``c_x = (l_u + l_f cos θ₄)/d``, ``S = l_f sin θ₄ / d``
(see :func:`safetouch.model.srs.coefficients`).

**Joint angles** (:func:`_angles`): shoulder ``θ₁ = atan2(σ q₁, −σ q₂)``,
``θ₂ = φ_s + σ arccos q₀``, ``θ₃ = atan2(σ q₃, σ q₄)``; elbow ``θ₄ = ε arccos(cos θ₄)``;
wrist ``θ₅ = atan2(σ q₆, −σ q₇)``, ``θ₆ = φ_w + σ arccos q₅``, ``θ₇ = atan2(σ q₈, σ q₉)``.

Status codes: kernels return a negative count when the input is malformed or the pose
is unreachable or singular; the Python caller then re-runs the reference path, which
raises the documented exception with its exact message.
"""

from __future__ import annotations

import itertools
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from safetouch.model.lie import FloatArray

# --------------------------------------------------------------------------- constants

S_REF = 0  # (3) shoulder centre at the reference configuration
W_TOOL = 3  # (3) wrist centre in tool coordinates
L_U = 6
L_F = 7
PHI_S = 8  # φ of the shoulder middle joint
PHI_W = 9  # φ of the wrist middle joint
SH_X = 10  # (3×3) shoulder x vectors a, b, a×b (arm frame, moved by R_P)
SH_V = 19  # (3×3) (u_ref·v, m_ref·v, ω₄·v) for the shoulder v = c, b, c×b
WR_V = 28  # (3×5) (u·v, u·(ω₄×v), m·v, m·(ω₄×v), ω₄·v) for the wrist v = a, b, a×b
WR_X = 43  # (3×3) R0ᵀ x for the wrist x = c, b, c×b (tool coordinates)
HAND = 52  # (3) hand direction in tool coordinates
WLIM = 55  # symmetric wrist-pitch limit θ_lim
NPRE = 56  # number of prefix joints p
ANY_SHIFT = 57  # 1.0 if an arm joint limit reaches beyond [−π, π]
HEAD = 58  # then lower (n), upper (n), shift (n), prefix axes (3p), prefix points (3p)

SINGULAR_TOL = 1e-9
RADIUS_TOL = 1e-7
VERTICAL_TOL = 1e-6
LIMIT_TOL = 1e-10
PI = math.pi
TWO_PI = 2.0 * math.pi

# Work vector of one pose (written by _setup).
G_S = 0  # (3) shoulder centre
G_W = 3  # (3) wrist centre
G_D = 6  # d
G_H = 7  # h
G_R = 8  # r
G_U = 9  # (3) u
G_N = 12  # (3) n0
G_B = 15  # (3) b0
G_TH4 = 18  # θ₄ for ε = +1
G_RT = 19  # (9) tool rotation, row-major
G_K = 28  # (2×10×3) sinusoid coefficients
G_SIZE = 88
W_SIZE = 48  # scratch of _setup
Q_SIZE = 23  # joint angles (13) and quantity values (10) of _angles


def pack(arm: object) -> FloatArray:
    """Flatten the constants of an :class:`~safetouch.model.srs.SRSArm` into ``C``."""
    from safetouch.model.srs import ScalarSolver, SRSArm

    assert isinstance(arm, SRSArm)
    sv = ScalarSolver(arm)
    p = arm.n_prefix
    n = p + 7
    lim = float(min(-arm.lower[5], arm.upper[5]))
    any_shift = bool(np.any(arm.lower < -math.pi) or np.any(arm.upper > math.pi))
    head = [
        *sv.s_ref,
        *sv.w_tool,
        sv.l_u,
        sv.l_f,
        sv.phi_s,
        sv.phi_w,
        *[x for v in sv.sh_x for x in v],
        *[x for v in sv.sh_v for x in v],
        *[x for v in sv.wr_v for x in v],
        *[x for v in sv.wr_x for x in v],
        *[float(x) for x in arm.hand_tool],
        lim,
        float(p),
        1.0 if any_shift else 0.0,
    ]
    assert len(head) == HEAD
    tail = [
        *sv.lower,
        *sv.upper,
        *[1.0 if s else 0.0 for s in sv.shift],
        *[x for v in sv.prefix_axes for x in v],
        *[x for v in sv.prefix_points for x in v],
    ]
    assert len(tail) == 3 * n + 6 * p
    out = np.array(head + tail, dtype=np.float64)
    out.flags.writeable = False
    return out


# --------------------------------------------------------------------------- input checks


@njit(cache=True, nogil=True, error_model="numpy")
def _pose_ok(T: FloatArray, row_tol: float) -> bool:  # pragma: no cover - compiled
    """Finite, last row (0, 0, 0, 1) to ``row_tol``, rotation orthonormal to 1e-6 with
    det > 0 — the checks of :func:`srs.pose_list` (row_tol 0) / :func:`srs.check_pose`."""
    for i in range(4):
        for j in range(4):
            if not math.isfinite(T[i, j]):
                return False
    if (
        abs(T[3, 0]) > row_tol
        or abs(T[3, 1]) > row_tol
        or abs(T[3, 2]) > row_tol
        or abs(T[3, 3] - 1.0) > row_tol
    ):
        return False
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
    return err <= 1e-6 and det > 0.0


# --------------------------------------------------------------------------- geometry


@njit(cache=True, nogil=True, error_model="numpy")
def _prefix(C: FloatArray, theta: FloatArray, RP: FloatArray) -> None:  # pragma: no cover
    """Prefix product g_P = exp(ξ̂₁θ₁)···exp(ξ̂_pθ_p) (Rodrigues per joint):
    RP[0:9] rotation (row-major), RP[9:12] translation."""
    p = int(C[NPRE])
    n = p + 7
    ax0 = HEAD + 3 * n
    pt0 = ax0 + 3 * p
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    t0 = t1 = t2 = 0.0
    for i in range(p):
        x, y, z = C[ax0 + 3 * i], C[ax0 + 3 * i + 1], C[ax0 + 3 * i + 2]
        px, py, pz = C[pt0 + 3 * i], C[pt0 + 3 * i + 1], C[pt0 + 3 * i + 2]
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
    RP[0], RP[1], RP[2], RP[3], RP[4] = r0, r1, r2, r3, r4
    RP[5], RP[6], RP[7], RP[8] = r5, r6, r7, r8
    RP[9], RP[10], RP[11] = t0, t1, t2


@njit(cache=True, nogil=True, error_model="numpy")
def _trunk_rule(C: FloatArray, T: FloatArray, out: FloatArray) -> None:  # pragma: no cover
    """The paper's "turn the shoulder towards the object" (see ``ScalarSolver.trunk_rule``):
    the first prefix joint turns the shoulder centre towards the wrist centre about its
    axis (Paden–Kahan subproblem 1), clipped to its limits; the others stay at 0."""
    p = int(C[NPRE])
    n = p + 7
    for i in range(p):
        out[i] = 0.0
    if p == 0:
        return
    ax0 = HEAD + 3 * n
    pt0 = ax0 + 3 * p
    ax, ay, az = C[ax0], C[ax0 + 1], C[ax0 + 2]
    px, py, pz = C[pt0], C[pt0 + 1], C[pt0 + 2]
    a0, a1, a2 = C[S_REF] - px, C[S_REF + 1] - py, C[S_REF + 2] - pz
    k = a0 * ax + a1 * ay + a2 * az
    a0, a1, a2 = a0 - k * ax, a1 - k * ay, a2 - k * az
    wx, wy, wz = C[W_TOOL], C[W_TOOL + 1], C[W_TOOL + 2]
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
        out[0] = min(max(th, C[HEAD]), C[HEAD + n])


@njit(cache=True, nogil=True, error_model="numpy")
def _setup(
    C: FloatArray, T: FloatArray, prefix: FloatArray, G: FloatArray, W: FloatArray
) -> int:  # pragma: no cover
    """Redundancy circle (eqs. 3–4), reference frame and sinusoid coefficients of one
    pose into the work vector G (W: scratch of W_SIZE floats). Returns 0, or 1 (wrist on
    shoulder), 2 (out of reach), 3 (straight elbow, r ≈ 0)."""
    p = int(C[NPRE])
    RP = W[0:12]
    _prefix(C, prefix, RP)
    sx_, sy_, sz_ = C[S_REF], C[S_REF + 1], C[S_REF + 2]
    s0 = RP[0] * sx_ + RP[1] * sy_ + RP[2] * sz_ + RP[9]
    s1 = RP[3] * sx_ + RP[4] * sy_ + RP[5] * sz_ + RP[10]
    s2 = RP[6] * sx_ + RP[7] * sy_ + RP[8] * sz_ + RP[11]
    a, b, c = C[W_TOOL], C[W_TOOL + 1], C[W_TOOL + 2]
    w0 = T[0, 0] * a + T[0, 1] * b + T[0, 2] * c + T[0, 3]
    w1 = T[1, 0] * a + T[1, 1] * b + T[1, 2] * c + T[1, 3]
    w2 = T[2, 0] * a + T[2, 1] * b + T[2, 2] * c + T[2, 3]
    qx, qy, qz = w0 - s0, w1 - s1, w2 - s2
    d2 = qx * qx + qy * qy + qz * qz
    d = math.sqrt(d2)
    l_u, l_f = C[L_U], C[L_F]
    if d <= SINGULAR_TOL:
        return 1
    if max(d - (l_u + l_f), abs(l_u - l_f) - d) > 0.0:
        return 2
    h = (l_u * l_u - l_f * l_f + d2) / (2.0 * d)  # eq. (3)
    r2 = l_u * l_u - h * h
    r = math.sqrt(r2) if r2 > 0.0 else 0.0  # eq. (4)
    if r <= RADIUS_TOL:
        return 3
    ux, uy, uz = qx / d, qy / d, qz / d
    nx, ny, nz = uz * ux, uz * uy, uz * uz - 1.0
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn < VERTICAL_TOL:
        nx, ny, nz = 1.0 - ux * ux, -ux * uy, -ux * uz
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    bx, by, bz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    G[G_S], G[G_S + 1], G[G_S + 2] = s0, s1, s2
    G[G_W], G[G_W + 1], G[G_W + 2] = w0, w1, w2
    G[G_D], G[G_H], G[G_R] = d, h, r
    G[G_U], G[G_U + 1], G[G_U + 2] = ux, uy, uz
    G[G_N], G[G_N + 1], G[G_N + 2] = nx, ny, nz
    G[G_B], G[G_B + 1], G[G_B + 2] = bx, by, bz
    for i in range(3):
        for j in range(3):
            G[G_RT + 3 * i + j] = T[i, j]
    # Projections (x·u, x·n0, x·b0) of the 6 base-frame x vectors: shoulder R_P x
    # (x = a, b, a×b), wrist R_T (R0ᵀ x) (x = c, b, c×b).
    for k in range(6):
        o = (SH_X if k < 3 else WR_X) + 3 * (k % 3)
        v0, v1, v2 = C[o], C[o + 1], C[o + 2]
        if k < 3:
            if p:
                y0 = RP[0] * v0 + RP[1] * v1 + RP[2] * v2
                y1 = RP[3] * v0 + RP[4] * v1 + RP[5] * v2
                y2 = RP[6] * v0 + RP[7] * v1 + RP[8] * v2
            else:
                y0, y1, y2 = v0, v1, v2
        else:
            y0 = T[0, 0] * v0 + T[0, 1] * v1 + T[0, 2] * v2
            y1 = T[1, 0] * v0 + T[1, 1] * v1 + T[1, 2] * v2
            y2 = T[2, 0] * v0 + T[2, 1] * v1 + T[2, 2] * v2
        W[12 + 3 * k] = y0 * ux + y1 * uy + y2 * uz  # X[k] = (x·u, x·n0, x·b0)
        W[13 + 3 * k] = y0 * nx + y1 * ny + y2 * nz
        W[14 + 3 * k] = y0 * bx + y1 * by + y2 * bz
    c4 = (d2 - l_u * l_u - l_f * l_f) / (2.0 * l_u * l_f)
    c4 = 1.0 if c4 > 1.0 else (-1.0 if c4 < -1.0 else c4)
    s4 = math.sqrt(1.0 - c4 * c4)
    G[G_TH4] = math.acos(c4)
    cx = (l_u + l_f * c4) / d
    S = l_f * s4 / d
    for ei in range(2):
        e = 1.0 if ei == 0 else -1.0
        # (A₁, A₂, A₃) of the 6 arm-frame v vectors: shoulder c, b, c×b; wrist R₄(a, b, a×b).
        for k in range(6):
            if k < 3:
                o = SH_V + 3 * k
                vu, vm, vw = C[o], C[o + 1], C[o + 2]
            else:
                o = WR_V + 5 * (k - 3)
                vu = c4 * C[o] + e * s4 * C[o + 1]
                vm = c4 * C[o + 2] + e * s4 * C[o + 3]
                vw = C[o + 4]
            W[30 + 3 * k] = cx * vu + e * S * vm  # A[k] = (A₁, A₂, A₃)
            W[31 + 3 * k] = S * vu - e * cx * vm
            W[32 + 3 * k] = -e * vw
        for j in range(10):
            # quantity j = (x index, v index): shoulder f, b·Rc, (a×b)·Rc, a·Rb, a·R(c×b);
            # wrist f, c·Rb, c·R(a×b), b·Ra, (c×b)·Ra.
            if j < 3:
                xi, vi = j, 0
            elif j < 5:
                xi, vi = 0, j - 2
            elif j < 8:
                xi, vi = 3, j - 2
            else:
                xi, vi = j - 4, 3
            xu, xn, xb = W[12 + 3 * xi], W[13 + 3 * xi], W[14 + 3 * xi]
            a1, a2, a3 = W[30 + 3 * vi], W[31 + 3 * vi], W[32 + 3 * vi]
            o = G_K + 30 * ei + 3 * j
            G[o] = a2 * xb + a3 * xn
            G[o + 1] = a2 * xn - a3 * xb
            G[o + 2] = a1 * xu
    return 0


@njit(cache=True, nogil=True, error_model="numpy")
def _wrap(x: float) -> float:  # pragma: no cover
    """x wrapped to [−π, π) (as ``srs.wrap``, for x within 2π of that range)."""
    if x >= PI:
        x -= TWO_PI
        return x if x >= -PI else (x + PI) % TWO_PI - PI
    if x < -PI:
        x += TWO_PI
        return x if x < PI else (x + PI) % TWO_PI - PI
    return x


@njit(cache=True, nogil=True, error_model="numpy")
def _flip(theta: float, y: float, x: float) -> float:  # pragma: no cover
    """atan2(y, x) for (y, x) = −(the arguments of θ = atan2(−y, −x)): the other
    branch σ = −1 of a tangent-type joint is θ ∓ π — one libm call saved per joint
    (equal to within one ulp of π; the sign-of-zero cases θ = ±0 call atan2)."""
    if theta > 0.0:
        return theta - PI
    if theta < 0.0:
        return theta + PI
    return math.atan2(y, x)


@njit(cache=True, nogil=True, error_model="numpy")
def _angles(
    C: FloatArray, G: FloatArray, ei: int, sa: float, ca: float, Q: FloatArray
) -> None:  # pragma: no cover
    """Arm joint angles of the 4 branches of elbow index ei at (sin α, cos α):
    Q[0:3] shoulder σ = +1, Q[3:6] shoulder σ = −1, Q[6:9] wrist σ = +1, Q[9:12] wrist
    σ = −1 (before any limit fitting), Q[12] the elbow θ₄ = ε arccos(cos θ₄); Q[13:23]
    the 10 quantity values."""
    o = G_K + 30 * ei
    v = Q[13:23]
    for j in range(10):
        v[j] = sa * G[o + 3 * j] + ca * G[o + 3 * j + 1] + G[o + 3 * j + 2]
    fs = v[0]
    fs = 1.0 if fs > 1.0 else (-1.0 if fs < -1.0 else fs)
    fw = v[5]
    fw = 1.0 if fw > 1.0 else (-1.0 if fw < -1.0 else fw)
    acs = math.acos(fs)
    acw = math.acos(fw)
    phs, phw = C[PHI_S], C[PHI_W]
    Q[0] = math.atan2(v[1], -v[2])
    Q[1] = _wrap(phs + acs)
    Q[2] = math.atan2(v[3], v[4])
    Q[3] = _flip(Q[0], -v[1], v[2])
    Q[4] = _wrap(phs - acs)
    Q[5] = _flip(Q[2], -v[3], -v[4])
    Q[6] = math.atan2(v[6], -v[7])
    Q[7] = _wrap(phw + acw)
    Q[8] = math.atan2(v[8], v[9])
    Q[9] = _flip(Q[6], -v[6], v[7])
    Q[10] = _wrap(phw - acw)
    Q[11] = _flip(Q[8], -v[8], -v[9])
    Q[12] = G[G_TH4] if ei == 0 else -G[G_TH4]


# --------------------------------------------------------------------------- single solve


@njit(cache=True, nogil=True, error_model="numpy")
def _group(
    C: FloatArray, Q: FloatArray, q0: int, j0: int, out: FloatArray
) -> bool:  # pragma: no cover
    """``ScalarSolver._group``: the joint triple Q[q0:q0+3] of joints j0.. shifted by ±2π
    into the limits where possible (or clamped within LIMIT_TOL) into out[0:3]; whether
    all three fit."""
    n = int(C[NPRE]) + 7
    lo0, hi0, sh0 = HEAD, HEAD + n, HEAD + 2 * n
    a, b, c = Q[q0], Q[q0 + 1], Q[q0 + 2]
    out[0], out[1], out[2] = a, b, c
    if C[sh0 + j0] == 0.0:
        l0, l1, l2 = C[lo0 + j0], C[lo0 + j0 + 1], C[lo0 + j0 + 2]
        h0, h1, h2 = C[hi0 + j0], C[hi0 + j0 + 1], C[hi0 + j0 + 2]
        if l0 <= a <= h0 and l1 <= b <= h1 and l2 <= c <= h2:
            return True
        t = LIMIT_TOL
        if l0 - t <= a <= h0 + t and l1 - t <= b <= h1 + t and l2 - t <= c <= h2 + t:
            out[0] = min(max(a, l0), h0)
            out[1] = min(max(b, l1), h1)
            out[2] = min(max(c, l2), h2)
            return True
        return False
    ok = True
    for k in range(3):
        j = j0 + k
        x = out[k]
        lo, hi = C[lo0 + j], C[hi0 + j]
        if x < lo:
            if x + TWO_PI <= hi:
                out[k] = x + TWO_PI
            elif x >= lo - LIMIT_TOL:
                out[k] = lo
            else:
                ok = False
        elif x > hi:
            if x - TWO_PI >= lo:
                out[k] = x - TWO_PI
            elif x <= hi + LIMIT_TOL:
                out[k] = hi
            else:
                ok = False
    return ok


@njit(cache=True, nogil=True, error_model="numpy")
def ik_one(
    T: FloatArray,
    alpha: float,
    prefix: FloatArray,
    prefix_mode: int,
    near: FloatArray,
    C: FloatArray,
    within_limits: bool,
    out: FloatArray,
) -> int:  # pragma: no cover - compiled
    """Closed-form IK of one pose (``ScalarSolver.solve``): the branches in branch-index
    order into ``out`` (8, n), or with ``near`` (n,) non-empty the closest one into
    ``out[0]``.

    Args:
        prefix_mode: 0 ``prefix`` given, 1 the trunk rule, 2 ``near``'s prefix.

    Returns:
        Number of configurations written; −1 for bad input, an unreachable or singular
        pose (the caller re-runs the reference path for the exact error).
    """
    p = int(C[NPRE])
    n = p + 7
    if not _pose_ok(T, 0.0):
        return -1
    has_near = near.shape[0] > 0
    if has_near:
        for i in range(n):
            if not math.isfinite(near[i]):
                return -1
    pre = np.empty(p)
    if prefix_mode == 0:
        for i in range(p):
            if not math.isfinite(prefix[i]):
                return -1
            pre[i] = prefix[i]
    elif prefix_mode == 1:
        _trunk_rule(C, T, pre)
    else:
        for i in range(p):
            pre[i] = near[i]
    G = np.empty(G_SIZE)
    W = np.empty(W_SIZE)
    if _setup(C, T, pre, G, W) != 0:
        return -1
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    lo4, hi4 = C[HEAD + p + 3], C[HEAD + n + p + 3]
    Q = np.empty(Q_SIZE)
    g = np.empty(3)
    if not has_near:
        # Per elbow sign: shoulder σ± and wrist σ± triples, shifted / clamped, and fits.
        sv = np.empty((2, 2, 3))
        sok = np.empty((2, 2), dtype=np.bool_)
        wv = np.empty((2, 2, 3))
        wok = np.empty((2, 2), dtype=np.bool_)
        t4s = np.empty(2)
        eok = np.empty(2, dtype=np.bool_)
        for ei in range(2):
            _angles(C, G, ei, sa, ca, Q)
            t4 = Q[12]
            e_ok = lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL
            t4s[ei] = min(max(t4, lo4), hi4) if e_ok else t4
            eok[ei] = e_ok
            for si in range(2):
                sok[ei, si] = _group(C, Q, 3 * si, p, g)
                sv[ei, si, 0], sv[ei, si, 1], sv[ei, si, 2] = g[0], g[1], g[2]
                wok[ei, si] = _group(C, Q, 6 + 3 * si, p + 4, g)
                wv[ei, si, 0], wv[ei, si, 1], wv[ei, si, 2] = g[0], g[1], g[2]
        cnt = 0
        for si in range(2):
            for ei in range(2):
                for wi in range(2):
                    if within_limits and not (sok[ei, si] and eok[ei] and wok[ei, wi]):
                        continue
                    for i in range(p):
                        out[cnt, i] = pre[i]
                    out[cnt, p], out[cnt, p + 1], out[cnt, p + 2] = (
                        sv[ei, si, 0],
                        sv[ei, si, 1],
                        sv[ei, si, 2],
                    )
                    out[cnt, p + 3] = t4s[ei]
                    out[cnt, p + 4], out[cnt, p + 5], out[cnt, p + 6] = (
                        wv[ei, wi, 0],
                        wv[ei, wi, 1],
                        wv[ei, wi, 2],
                    )
                    cnt += 1
        return cnt
    # near: exact branch and bound over the elbow sign, best shoulder and wrist triple.
    n4 = near[p + 3]
    best_cost = math.inf
    found = False
    bs = np.empty(3)
    bw = np.empty(3)
    for k in range(2):
        ei = k if n4 >= 0.0 else 1 - k
        t4 = G[G_TH4] if ei == 0 else -G[G_TH4]
        ce = (t4 - n4) * (t4 - n4)
        if ce >= best_cost or (within_limits and not lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL):
            continue
        if within_limits:
            t4 = min(max(t4, lo4), hi4)
        _angles(C, G, ei, sa, ca, Q)
        bc = math.inf
        s_found = False
        for si in range(2):
            ok = _group(C, Q, 3 * si, p, g)
            if within_limits and not ok:
                continue
            c = (g[0] - near[p]) ** 2 + (g[1] - near[p + 1]) ** 2 + (g[2] - near[p + 2]) ** 2
            if c < bc:
                bc = c
                bs[0], bs[1], bs[2] = g[0], g[1], g[2]
                s_found = True
        bwc = math.inf
        w_found = False
        for wi in range(2):
            ok = _group(C, Q, 6 + 3 * wi, p + 4, g)
            if within_limits and not ok:
                continue
            c = (g[0] - near[p + 4]) ** 2 + (g[1] - near[p + 5]) ** 2 + (g[2] - near[p + 6]) ** 2
            if c < bwc:
                bwc = c
                bw[0], bw[1], bw[2] = g[0], g[1], g[2]
                w_found = True
        if s_found and w_found and ce + bc + bwc < best_cost:
            best_cost = ce + bc + bwc
            found = True
            for i in range(p):
                out[0, i] = pre[i]
            out[0, p], out[0, p + 1], out[0, p + 2] = bs[0], bs[1], bs[2]
            out[0, p + 3] = t4
            out[0, p + 4], out[0, p + 5], out[0, p + 6] = bw[0], bw[1], bw[2]
    return 1 if found else 0


# --------------------------------------------------------------------------- batch


@njit(cache=True, nogil=True, error_model="numpy")
def ik_many(
    T: FloatArray,
    alpha: FloatArray,
    prefix: FloatArray,
    trunk_rule: bool,
    C: FloatArray,
    q: FloatArray,
    reachable: np.ndarray,
    within: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """``srs.solve_batch`` over N poses: all 8 branches into q (N, 8, n), flags into
    reachable (N,) and within (N, 8). Angles are fitted by ±2π where a limit reaches
    beyond ±π, clamped onto a limit within LIMIT_TOL, zero where not reachable.

    ``prefix`` (N, p) is used as given, or overwritten by the trunk rule. Returns 0, or
    −1 if a pose or prefix is malformed (the caller re-validates for the exact error).
    """
    N = T.shape[0]
    p = int(C[NPRE])
    n = p + 7
    lo0, hi0 = HEAD, HEAD + n
    any_shift = C[ANY_SHIFT] != 0.0
    for i in range(N):
        if not _pose_ok(T[i], 1e-12):
            return -1
        for k in range(p):
            if not math.isfinite(prefix[i, k]):
                return -1
    G = np.empty(G_SIZE)
    W = np.empty(W_SIZE)
    Q = np.empty(Q_SIZE)
    fit = np.empty(13, dtype=np.bool_)
    pre = np.empty(p)
    lo = C[lo0 + p : lo0 + p + 7].copy()
    hi = C[hi0 + p : hi0 + p + 7].copy()
    qf = q.reshape(N * 8, n)
    for i in range(N):
        if trunk_rule:
            # srs.choose_prefix_batch: the trunk rule, clipped to the limits.
            _trunk_rule(C, T[i], pre)
            if p:
                pre[0] = min(max(pre[0], C[lo0]), C[hi0])
            for k in range(p):
                prefix[i, k] = pre[k]
        else:
            for k in range(p):
                pre[k] = prefix[i, k]
        pre_ok = True
        for k in range(p):
            if not C[lo0 + k] <= pre[k] <= C[hi0 + k]:
                pre_ok = False
        for b in range(8):
            for k in range(p):
                qf[8 * i + b, k] = pre[k]
        ok = _setup(C, T[i], pre, G, W) == 0
        reachable[i] = ok
        if not ok:
            for b in range(8):
                within[i, b] = False
                for k in range(7):
                    qf[8 * i + b, p + k] = 0.0
            continue
        sa = math.sin(alpha[i])
        ca = math.cos(alpha[i])
        for ei in range(2):
            _angles(C, G, ei, sa, ca, Q)
            # Fit (±2π where a limit reaches beyond ±π) and clamp (within LIMIT_TOL) each
            # of the 13 angles once (Q layout of _angles); then assemble the 4 branches.
            for k in range(13):
                j = _Q_JOINT[k]
                x = Q[k]
                if any_shift:
                    if x < lo[j] and x + TWO_PI <= hi[j]:
                        x += TWO_PI
                    elif x > hi[j] and x - TWO_PI >= lo[j]:
                        x -= TWO_PI
                fit[k] = lo[j] - LIMIT_TOL <= x <= hi[j] + LIMIT_TOL
                Q[k] = min(max(x, lo[j]), hi[j]) if fit[k] else x
            for si in range(2):
                s_ok = pre_ok and fit[3 * si] and fit[3 * si + 1] and fit[3 * si + 2] and fit[12]
                for wi in range(2):
                    b = 4 * si + 2 * ei + wi
                    r = 8 * i + b
                    qf[r, p], qf[r, p + 1], qf[r, p + 2] = Q[3 * si], Q[3 * si + 1], Q[3 * si + 2]
                    qf[r, p + 3] = Q[12]
                    qf[r, p + 4], qf[r, p + 5] = Q[6 + 3 * wi], Q[7 + 3 * wi]
                    qf[r, p + 6] = Q[8 + 3 * wi]
                    within[i, b] = s_ok and fit[6 + 3 * wi] and fit[7 + 3 * wi] and fit[8 + 3 * wi]
    return 0


PARALLEL_MIN = 4096
"""Batches at least this large are split over the CPU cores (Python threads; the
kernels release the GIL)."""
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def _workers() -> int:
    try:
        return min(len(os.sched_getaffinity(0)), 8)
    except AttributeError:  # pragma: no cover - not Linux
        return min(os.cpu_count() or 1, 8)


def ik_many_threaded(
    T: FloatArray,
    alpha: FloatArray,
    prefix: FloatArray,
    trunk_rule: bool,
    C: FloatArray,
    q: FloatArray,
    reachable: np.ndarray,
    within: np.ndarray,
) -> int:
    """:func:`ik_many`, split into one contiguous slice of poses per core for large
    batches (each slice is independent; the results are identical)."""
    global _pool
    N = T.shape[0]
    workers = _workers()
    if N < PARALLEL_MIN or workers < 2:
        return int(ik_many(T, alpha, prefix, trunk_rule, C, q, reachable, within))
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(workers, thread_name_prefix="safetouch-ik")
        pool = _pool
    bounds = np.linspace(0, N, workers + 1).astype(int)
    futures = [
        pool.submit(
            ik_many,
            T[a:b],
            alpha[a:b],
            prefix[a:b],
            trunk_rule,
            C,
            q[a:b],
            reachable[a:b],
            within[a:b],
        )
        for a, b in itertools.pairwise(bounds)
    ]
    return min(int(f.result()) for f in futures)


# --------------------------------------------------------------------------- intervals


@njit(cache=True, nogil=True, error_model="numpy")
def _add_sector(centre: float, half: float, F: FloatArray, nf: int) -> int:  # pragma: no cover
    """``arm_angles.sector``: append the arc centre ± half (split at ±π) to F; new count."""
    width = 2.0 * half
    if width >= TWO_PI:
        F[nf, 0], F[nf, 1] = -PI, PI
        return nf + 1
    if width <= 0.0:
        return nf
    a = _wrap(centre - half)
    b = a + width
    if b <= PI:
        F[nf, 0], F[nf, 1] = a, b
        return nf + 1
    F[nf, 0], F[nf, 1] = -PI, b - TWO_PI
    F[nf + 1, 0], F[nf + 1, 1] = a, PI
    return nf + 2


@njit(cache=True, nogil=True, error_model="numpy")
def _roots(P: float, Qc: float, R: float, out: FloatArray, k: int) -> int:  # pragma: no cover
    """``arm_angles.sinusoid_roots`` of P sin α + Q cos α + R = 0: α = β ± arccos(−R/ρ),
    ρ = √(P² + Q²), β = atan2(P, Q); appended to out from k; new count."""
    rho = math.hypot(P, Qc)
    if not rho > 1e-14:
        return k
    x = -R / rho
    if abs(x) > 1.0:
        return k
    beta = math.atan2(P, Qc)
    g = math.acos(x)
    out[k] = _wrap(beta + g)
    out[k + 1] = _wrap(beta - g)
    return k + 2


@njit(cache=True, nogil=True, error_model="numpy")
def _seg_dist(
    p0x: float,
    p0y: float,
    p0z: float,
    p1x: float,
    p1y: float,
    p1z: float,
    q0x: float,
    q0y: float,
    q0z: float,
    q1x: float,
    q1y: float,
    q1z: float,
) -> float:  # pragma: no cover
    """``geometry.segment_distance`` for one pair of segments (Ericson §5.1.9)."""
    d1x, d1y, d1z = p1x - p0x, p1y - p0y, p1z - p0z
    d2x, d2y, d2z = q1x - q0x, q1y - q0y, q1z - q0z
    rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    tiny = 1e-300
    denom = a * e - b * b
    s = (b * f - c * e) / max(denom, tiny) if denom > 1e-14 * max(a * e, tiny) else 0.0
    if not a > tiny:
        s = 0.0
    s = min(max(s, 0.0), 1.0)
    t = (b * s + f) / max(e, tiny) if e > tiny else 0.0
    if t < 0.0 or t > 1.0:
        t = min(max(t, 0.0), 1.0)
        s = min(max((t * b - c) / max(a, tiny), 0.0), 1.0) if a > tiny else 0.0
    dx = p0x + s * d1x - q0x - t * d2x
    dy = p0y + s * d1y - q0y - t * d2y
    dz = p0z + s * d1z - q0z - t * d2z
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, nogil=True, error_model="numpy")
def _capsule_gap(
    G: FloatArray, cap: FloatArray, margin: float, alpha: float
) -> float:  # pragma: no cover
    """``arm_angles.arm_clearance`` − margin: distance (m) of the upper arm s–e(α) and
    forearm e(α)–w to the capsule axis a–b, minus its radius and the margin; e(α) by
    eq. (5). Negative: the capsule forbids α."""
    h, r = G[G_H], G[G_R]
    ca, sa = math.cos(alpha), math.sin(alpha)
    ex = G[G_S] + h * G[G_U] + r * (ca * G[G_N] + sa * G[G_B])
    ey = G[G_S + 1] + h * G[G_U + 1] + r * (ca * G[G_N + 1] + sa * G[G_B + 1])
    ez = G[G_S + 2] + h * G[G_U + 2] + r * (ca * G[G_N + 2] + sa * G[G_B + 2])
    ax, ay, az, bx, by, bz = cap[0], cap[1], cap[2], cap[3], cap[4], cap[5]
    d1 = _seg_dist(G[G_S], G[G_S + 1], G[G_S + 2], ex, ey, ez, ax, ay, az, bx, by, bz)
    d2 = _seg_dist(ex, ey, ez, G[G_W], G[G_W + 1], G[G_W + 2], ax, ay, az, bx, by, bz)
    return min(d1, d2) - cap[6] - margin


@njit(cache=True, nogil=True, error_model="numpy")
def _capsule(
    G: FloatArray, cap: FloatArray, margin: float, samples: int, F: FloatArray, nf: int
) -> int:  # pragma: no cover
    """``arm_angles.capsule_forbidden`` with Lipschitz-adaptive sampling; the forbidden
    arcs appended to F; new count.

    Every point of the arm moves at most r |Δα| when α changes by Δα (upper-arm point
    s + t(e − s) at speed t r, forearm point at (1 − t) r), so the gap g(α) (see
    :func:`_capsule_gap`) is r-Lipschitz and cannot change sign within |g(α)|/r of α.
    The scan therefore steps by max(0.99 |g|/r, 2π/samples): never coarser than the
    reference's uniform grid of ``samples`` angles, and a handful of evaluations for an
    obstacle that is clear of (or engulfs) the arm. Every sign change is bisected
    (40 halvings, < 1e-11 rad); the arcs between roots are decided at their midpoints.
    """
    r = G[G_R]
    h_min = TWO_PI / samples
    edges = np.empty(samples + 3)
    edges[0] = -PI
    ne = 1
    a = -PI
    ga = _capsule_gap(G, cap, margin, a)
    any_bad = ga < 0.0
    any_good = not any_bad
    while a < PI:
        b = min(a + max(0.99 * abs(ga) / r, h_min), PI)
        gb = _capsule_gap(G, cap, margin, b)
        if (gb < 0.0) != (ga < 0.0):
            lo, hi = a, b
            lo_bad = ga < 0.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if (_capsule_gap(G, cap, margin, mid) < 0.0) == lo_bad:
                    lo = mid
                else:
                    hi = mid
            if ne < samples + 2:
                edges[ne] = 0.5 * (lo + hi)
                ne += 1
        if gb < 0.0:
            any_bad = True
        else:
            any_good = True
        a, ga = b, gb
    if not any_good:
        F[nf, 0], F[nf, 1] = -PI, PI
        return nf + 1
    if not any_bad:
        return nf
    edges[ne] = PI
    ne += 1
    # Forbidden arcs between consecutive roots, merged where they touch.
    start = nf
    for i in range(ne - 1):
        a, b = edges[i], edges[i + 1]
        if b > a and _capsule_gap(G, cap, margin, 0.5 * (a + b)) < 0.0:
            if nf > start and a <= F[nf - 1, 1]:
                F[nf - 1, 1] = max(F[nf - 1, 1], b)
            else:
                F[nf, 0], F[nf, 1] = a, b
                nf += 1
    return nf


@njit(cache=True, nogil=True, error_model="numpy")
def _sphere(
    G: FloatArray, sph: FloatArray, l_u: float, l_f: float, F: FloatArray, nf: int
) -> int:  # pragma: no cover
    """``arm_angles.sphere_sector``: the closed-form sector κ_o ± δ_o where the upper arm
    or forearm comes nearer than sph[3] (radius + margin) to the centre sph[0:3]."""
    r = G[G_R]
    half = 0.0
    kappa = 0.0
    for seg in range(2):
        if seg == 0:
            ax, ay, az = G[G_S], G[G_S + 1], G[G_S + 2]
            h_a, L = G[G_H], l_u
        else:
            ax, ay, az = G[G_W], G[G_W + 1], G[G_W + 2]
            h_a, L = G[G_H] - G[G_D], l_f
        ox, oy, oz = sph[0] - ax, sph[1] - ay, sph[2] - az
        z = ox * G[G_U] + oy * G[G_U + 1] + oz * G[G_U + 2]
        x = ox * G[G_N] + oy * G[G_N + 1] + oz * G[G_N + 2]
        y = ox * G[G_B] + oy * G[G_B + 1] + oz * G[G_B + 2]
        rho_o = math.hypot(x, y)
        kappa = math.atan2(y, x)
        K = ox * ox + oy * oy + oz * oz - sph[3] * sph[3]
        if K <= 0.0:
            return _add_sector(kappa, PI, F, nf)
        if rho_o < 1e-12:
            t = min(1.0, max(0.0, h_a * z / (L * L)))
            if t * t * L * L - 2.0 * t * h_a * z + K < 0.0:
                return _add_sector(kappa, PI, F, nf)
            continue
        t = min(1.0, math.sqrt(K) / L)
        g = (t * L * L + K / t - 2.0 * h_a * z) / (2.0 * r * rho_o)
        if g >= 1.0:
            continue
        if g <= -1.0:
            return _add_sector(kappa, PI, F, nf)
        half = max(half, math.acos(g))
    return _add_sector(kappa, half, F, nf)


@njit(cache=True, nogil=True, error_model="numpy")
def _wrist_rule(C: FloatArray, G: FloatArray, F: FloatArray, nf: int) -> int:  # pragma: no cover
    """``arm_angles.wrist_rule_sector`` (exact cone form of eqs. 6–13): forbidden
    κ ± δ with δ = arccos((c cos φ − l_f cos θ_lim)/(r sin φ)), c = d − h."""
    hx, hy, hz = C[HAND], C[HAND + 1], C[HAND + 2]
    R = G_RT
    q0 = G[R] * hx + G[R + 1] * hy + G[R + 2] * hz
    q1 = G[R + 3] * hx + G[R + 4] * hy + G[R + 5] * hz
    q2 = G[R + 6] * hx + G[R + 7] * hy + G[R + 8] * hz
    x = q0 * G[G_N] + q1 * G[G_N + 1] + q2 * G[G_N + 2]
    y = q0 * G[G_B] + q1 * G[G_B + 1] + q2 * G[G_B + 2]
    kappa = math.atan2(y, x)
    sphi = math.hypot(x, y)
    cphi = q0 * G[G_U] + q1 * G[G_U + 1] + q2 * G[G_U + 2]
    c = G[G_D] - G[G_H]
    rhs = (c * cphi - C[L_F] * math.cos(C[WLIM])) / G[G_R]
    if sphi < 1e-12:
        return _add_sector(kappa, PI if rhs < 0.0 else 0.0, F, nf)
    xr = rhs / sphi
    if xr >= 1.0:
        return nf
    if xr <= -1.0:
        return _add_sector(kappa, PI, F, nf)
    return _add_sector(kappa, math.acos(xr), F, nf)


# Arm joint of each entry of the _angles layout Q[0:13].
_Q_JOINT = np.array([0, 1, 2, 0, 1, 2, 4, 5, 6, 4, 5, 6, 3])

# Tangent-type joints (arm joint, numerator quantity, sign, denominator, sign) and
# cosine-type joints (arm joint, quantity, φ offset) — arm_angles._TANGENT / _COSINE.
_TAN = np.array([[0, 1, 1, 2, -1], [2, 3, 1, 4, 1], [4, 6, 1, 7, -1], [6, 8, 1, 9, 1]])
_COS = np.array([[1, 0, PHI_S], [5, 5, PHI_W]])


@njit(cache=True, nogil=True, error_model="numpy")
def feasible_one(
    T: FloatArray,
    prefix: FloatArray,
    prefix_mode: int,
    C: FloatArray,
    branch: int,
    spheres: FloatArray,
    capsules: FloatArray,
    margin: float,
    joint_limits: bool,
    wrist_rule: bool,
    capsule_samples: int,
) -> tuple[int, FloatArray]:  # pragma: no cover - compiled
    """``arm_angles.feasible`` of one pose: the arm-angle intervals where every
    constraint holds.

    Candidate boundaries: the joint-limit roots (every α-dependent joint at each of its
    limits and at ±π where atan2 wraps — a sinusoid equation each), the wrist-rule
    sector, the sphere sectors and the capsule arcs. Between consecutive candidates
    nothing changes, so the arc is decided at its midpoint by the closed-form IK.

    Args:
        prefix_mode: 0 ``prefix`` given, 1 the trunk rule.
        branch: 0–7, or −1 for "at least one branch".
        spheres: (m, 4) centre and radius + margin.
        capsules: (k, 7) axis ends a, b and radius.

    Returns:
        (status, (k, 2) intervals); status −1: bad input, unreachable or singular.
    """
    empty = np.zeros((0, 2))
    p = int(C[NPRE])
    n = p + 7
    if not _pose_ok(T, 1e-12):
        return -1, empty
    pre = np.empty(p)
    if prefix_mode == 0:
        for i in range(p):
            if not math.isfinite(prefix[i]):
                return -1, empty
            pre[i] = prefix[i]
    else:
        _trunk_rule(C, T, pre)
    G = np.empty(G_SIZE)
    W = np.empty(W_SIZE)
    if _setup(C, T, pre, G, W) != 0:
        return -1, empty
    lo0, hi0 = HEAD, HEAD + n
    if joint_limits:
        for i in range(p):
            if not C[lo0 + i] <= pre[i] <= C[hi0 + i]:
                return 0, empty
    ns, nc = spheres.shape[0], capsules.shape[0]
    nmax = 4 + 2 * ns + (capsule_samples + 2) * nc
    F = np.empty((nmax, 2))
    nf = 0
    if wrist_rule:
        nf = _wrist_rule(C, G, F, nf)
    for i in range(ns):
        nf = _sphere(G, spheres[i], C[L_U], C[L_F], F, nf)
    for i in range(nc):
        nf = _capsule(G, capsules[i], margin, capsule_samples, F, nf)
    cand = np.empty(1 + 2 * 2 * 6 * 3 + 2 * nf + 1)
    cand[0] = -PI
    nc_ = 1
    e_lo = 0 if branch < 0 or (branch >> 1) & 1 == 0 else 1
    e_hi = 1 if branch < 0 or (branch >> 1) & 1 == 1 else 0
    if joint_limits:
        for ei in range(e_lo, e_hi + 1):
            o = G_K + 30 * ei
            for t in range(4):
                j, nq, sn, dq, sd = _TAN[t, 0], _TAN[t, 1], _TAN[t, 2], _TAN[t, 3], _TAN[t, 4]
                for li in range(3):
                    L = C[lo0 + p + j] if li == 0 else (C[hi0 + p + j] if li == 1 else PI)
                    cl, sl = math.cos(L), math.sin(L)
                    kn, kd = o + 3 * nq, o + 3 * dq
                    P_ = sn * G[kn] * cl - sd * G[kd] * sl
                    Q_ = sn * G[kn + 1] * cl - sd * G[kd + 1] * sl
                    R_ = sn * G[kn + 2] * cl - sd * G[kd + 2] * sl
                    nc_ = _roots(P_, Q_, R_, cand, nc_)
            for t in range(2):
                j, fq, po = _COS[t, 0], _COS[t, 1], _COS[t, 2]
                for li in range(3):
                    L = C[lo0 + p + j] if li == 0 else (C[hi0 + p + j] if li == 1 else PI)
                    P_, Q_ = G[o + 3 * fq], G[o + 3 * fq + 1]
                    R_ = G[o + 3 * fq + 2] - math.cos(L - C[po])
                    nc_ = _roots(P_, Q_, R_, cand, nc_)
    for i in range(nf):
        cand[nc_] = F[i, 0]
        cand[nc_ + 1] = F[i, 1]
        nc_ += 2
    for i in range(nc_):
        cand[i] = min(max(cand[i], -PI), PI)
    cs = np.sort(cand[:nc_])
    edges = np.empty(nc_ + 1)
    ne = 0
    for i in range(nc_):
        if ne == 0 or cs[i] > edges[ne - 1]:
            edges[ne] = cs[i]
            ne += 1
    if edges[ne - 1] < PI:
        edges[ne] = PI
        ne += 1
    out = np.empty((ne, 2))
    no = 0
    Q = np.empty(Q_SIZE)
    for i in range(ne - 1):
        a, b = edges[i], edges[i + 1]
        mid = 0.5 * (a + b)
        ok = True
        if joint_limits:
            ok = False
            sa, ca = math.sin(mid), math.cos(mid)
            for ei in range(e_lo, e_hi + 1):
                if ok:
                    break
                _angles(C, G, ei, sa, ca, Q)
                for si in range(2):
                    for wi in range(2):
                        bb = 4 * si + 2 * ei + wi
                        if branch >= 0 and bb != branch:
                            continue
                        inl = True
                        for k in range(7):
                            if k < 3:
                                x = Q[3 * si + k]
                            elif k == 3:
                                x = Q[12]
                            else:
                                x = Q[6 + 3 * wi + k - 4]
                            lo, hi = C[lo0 + p + k], C[hi0 + p + k]
                            if x < lo and x + TWO_PI <= hi:
                                x += TWO_PI
                            elif x > hi and x - TWO_PI >= lo:
                                x -= TWO_PI
                            if not lo <= x <= hi:
                                inl = False
                                break
                        if inl:
                            ok = True
        if ok:
            for f in range(nf):
                if F[f, 0] <= mid <= F[f, 1]:
                    ok = False
                    break
        if ok:
            if no > 0 and a <= out[no - 1, 1]:
                out[no - 1, 1] = max(out[no - 1, 1], b)
            else:
                out[no, 0], out[no, 1] = a, b
                no += 1
    return 0, out[:no].copy()
