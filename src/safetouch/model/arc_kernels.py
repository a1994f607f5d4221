"""Compiled feasible arm angles: exact arcs of α where every constraint holds.

THE implementation of ``Robot.feasible_arm_angles`` (numba); the readable numpy twin is
the oracle in ``tests/model/reference_arm_angles.py``. For one tool pose the elbow moves
on the redundancy circle as α varies (:mod:`safetouch.model.circle_kernels`):

* **Joint limits** (Shimizu et al. 2008, beyond the paper). Each α-dependent joint is of
  tangent type, θ = atan2(σN(α), σD(α)), or cosine type, cos(θ − φ) = f(α), with N, D, f
  of the form ``p sin α + q cos α + c``. A joint reaches a level L (a limit, or ±π where
  atan2 wraps) only where ``N cos L − D sin L = 0`` or ``f = cos(L − φ)``: a sinusoid
  equation ``P sin α + Q cos α + R = 0`` with roots ``α = β ± arccos(−R/ρ)``,
  ρ = √(P² + Q²), β = atan2(P, Q) (Shimizu's quadratics in tan(α/2), without the
  tan(α/2) = ∞ special case). Between consecutive candidate roots nothing changes, so
  one evaluation of the closed-form IK at each arc's midpoint decides the arc — the
  intervals are exact to rounding.
* **The wrist rule** (paper eqs. 6–13, exact cone form derived in ``docs/arm-angle.md``):
  the forearm direction at α is (q_w − q_u(α))/l_f; its angle with the hand vector (φ
  from the axis, in-plane direction κ) stays ≤ θ_lim iff
  ``sin φ cos(α − κ) ≤ (c cos φ − l_f cos θ_lim)/r``, c = d − h: the forbidden sector is
  κ ± arccos of the right side over sin φ. At θ_lim = π/2 this is the paper's eq. (9)–(12).
* **Spheres** (paper fig. 5) forbid κ_o ± δ_o in closed form (:func:`_sphere`).
* **Capsules** forbid the arcs where the gap (segment distance of upper arm and forearm
  to the capsule axis, minus radius and margin) is negative, found by Lipschitz-adaptive
  scanning and bisection (:func:`_capsule`) — the one capsule algorithm; the tests'
  oracle is dense sampling.

Intervals are ``(k, 2)`` arrays of ``[start, end]`` (rad) with −π ≤ start < end ≤ π,
sorted and disjoint; an arc across ±π is split in two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from safetouch.errors import ModelInputError
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.circle_kernels import (
    PI,
    Q_SIZE,
    TWO_PI,
    Geometry,
    angles,
    geometry_value,
    pose_status,
    prefix_of,
    setup,
    wrap,
)
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray
from safetouch.model.srs import OK, ArmParams

CAPSULE_SAMPLES = 360
"""The capsule scan never steps coarser than 2π / CAPSULE_SAMPLES."""
NO_SPHERES: FloatArray = np.zeros((0, 4))
"""An empty (m, 4) sphere table (centre, radius + margin)."""
NO_CAPSULES: FloatArray = np.zeros((0, 7))
"""An empty (k, 7) capsule table (axis ends a, b and radius)."""


def obstacle_tables(
    obstacles: Sequence[Sphere | Capsule], margin: float
) -> tuple[FloatArray, FloatArray]:
    """The obstacles as :func:`feasible_one` takes them: the sphere table (m, 4), centre
    and radius + ``margin`` (m), and the capsule table (k, 7), axis ends a, b and radius
    (C-ordered float64; :data:`NO_SPHERES` / :data:`NO_CAPSULES` where there are none).
    Build them once per obstacle set where the arcs are recomputed periodically.

    Raises:
        ModelInputError: an obstacle that is neither a Sphere nor a Capsule.
    """
    sph: list[list[float]] = []
    cap: list[list[float]] = []
    for ob in obstacles:
        if isinstance(ob, Sphere):
            c = ob.center
            sph.append([c[0], c[1], c[2], ob.radius + margin])
        elif isinstance(ob, Capsule):
            a, b = ob.a, ob.b
            cap.append([a[0], a[1], a[2], b[0], b[1], b[2], ob.radius])
        else:
            raise ModelInputError(f"obstacles must be Sphere or Capsule, got {type(ob).__name__}")
    return (
        np.array(sph, dtype=np.float64) if sph else NO_SPHERES,
        np.array(cap, dtype=np.float64) if cap else NO_CAPSULES,
    )


@kernel
def _add_sector(centre: float, half: float, F: FloatArray, nf: int) -> int:  # pragma: no cover
    """Append the arc centre ± half (split at ±π) to F; new count."""
    width = 2.0 * half
    if width >= TWO_PI:
        F[nf, 0], F[nf, 1] = -PI, PI
        return nf + 1
    if width <= 0.0:
        return nf
    a = wrap(centre - half)
    b = a + width
    if b <= PI:
        F[nf, 0], F[nf, 1] = a, b
        return nf + 1
    F[nf, 0], F[nf, 1] = -PI, b - TWO_PI
    F[nf + 1, 0], F[nf + 1, 1] = a, PI
    return nf + 2


@kernel
def _roots(P: float, Qc: float, R: float, out: FloatArray, k: int) -> int:  # pragma: no cover
    """Roots of P sin α + Q cos α + R = 0: α = β ± arccos(−R/ρ), ρ = √(P² + Q²),
    β = atan2(P, Q); appended to out from k; new count (none if ρ ≈ 0 or |R| > ρ)."""
    rho = math.hypot(P, Qc)
    if not rho > 1e-14:
        return k
    x = -R / rho
    if abs(x) > 1.0:
        return k
    beta = math.atan2(P, Qc)
    g = math.acos(x)
    out[k] = wrap(beta + g)
    out[k + 1] = wrap(beta - g)
    return k + 2


@kernel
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
    """Distance between segments p0–p1 and q0–q1 (Ericson §5.1.9), the kernel twin of
    :func:`safetouch.model.geometry.segment_distance`."""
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
    if not e > tiny:  # q0–q1 a point: t = 0, s = p0–p1's closest point to it
        s = -c / max(a, tiny)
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


@kernel
def _capsule_gap(
    g: Geometry, cap: FloatArray, margin: float, alpha: float
) -> float:  # pragma: no cover
    """Gap: distance (m) of the upper arm s–e(α) and
    forearm e(α)–w to the capsule axis a–b, minus its radius and the margin; e(α) by
    eq. (5). Negative: the capsule forbids α."""
    h, r = g.h, g.r
    s, w, u, n0, b0 = g.s, g.w, g.u, g.n0, g.b0
    ca, sa = math.cos(alpha), math.sin(alpha)
    ex = s[0] + h * u[0] + r * (ca * n0[0] + sa * b0[0])
    ey = s[1] + h * u[1] + r * (ca * n0[1] + sa * b0[1])
    ez = s[2] + h * u[2] + r * (ca * n0[2] + sa * b0[2])
    ax, ay, az, bx, by, bz = cap[0], cap[1], cap[2], cap[3], cap[4], cap[5]
    d1 = _seg_dist(s[0], s[1], s[2], ex, ey, ez, ax, ay, az, bx, by, bz)
    d2 = _seg_dist(ex, ey, ez, w[0], w[1], w[2], ax, ay, az, bx, by, bz)
    return min(d1, d2) - cap[6] - margin


@kernel
def _capsule(
    g: Geometry, cap: FloatArray, margin: float, samples: int, F: FloatArray, nf: int
) -> int:  # pragma: no cover
    """The arcs where the arm comes nearer than ``margin`` to a capsule (Lipschitz-adaptive
    scan), appended to F; new count.

    Every point of the arm moves at most r |Δα| when α changes by Δα (upper-arm point
    s + t(e − s) at speed t r, forearm point at (1 − t) r), so the gap g(α) (see
    :func:`_capsule_gap`) is r-Lipschitz and cannot change sign within |g(α)|/r of α.
    The scan therefore steps by max(0.99 |g|/r, 2π/samples): never coarser than a
    uniform grid of ``samples`` angles, and a handful of evaluations for an
    obstacle that is clear of (or engulfs) the arm. Every sign change is bisected
    (40 halvings, < 1e-11 rad); the arcs between roots are decided at their midpoints.
    """
    r = g.r
    h_min = TWO_PI / samples
    edges = np.empty(samples + 3)
    edges[0] = -PI
    ne = 1
    a = -PI
    ga = _capsule_gap(g, cap, margin, a)
    any_bad = ga < 0.0
    any_good = not any_bad
    while a < PI:
        b = min(a + max(0.99 * abs(ga) / r, h_min), PI)
        gb = _capsule_gap(g, cap, margin, b)
        if (gb < 0.0) != (ga < 0.0):
            lo, hi = a, b
            lo_bad = ga < 0.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if (_capsule_gap(g, cap, margin, mid) < 0.0) == lo_bad:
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
        if b > a and _capsule_gap(g, cap, margin, 0.5 * (a + b)) < 0.0:
            if nf > start and a <= F[nf - 1, 1]:
                F[nf - 1, 1] = max(F[nf - 1, 1], b)
            else:
                F[nf, 0], F[nf, 1] = a, b
                nf += 1
    return nf


@kernel
def _sphere(
    g: Geometry, sph: FloatArray, l_u: float, l_f: float, F: FloatArray, nf: int
) -> int:  # pragma: no cover
    """The closed-form sector κ_o ± δ_o where the upper arm or forearm comes nearer than
    sph[3] (radius + margin) to the centre sph[0:3] (paper fig. 5), appended to F.

    For a segment from apex a (shoulder or wrist centre) to the elbow, a point at
    parameter t is at squared distance ``t²l² − 2t h z_o + K − 2t r ρ_o cos(α − κ_o)``
    + ρ₀² from the obstacle (h: axial offset of the circle centre from a, z_o, ρ_o, κ_o:
    the obstacle's axial, radial and angular coordinates, K = |o − a|² − ρ₀²). The arc
    is κ_o ± arccos(min over t of (t l² + K/t − 2 h z_o)/(2 r ρ_o)), minimum at
    t* = min(1, √K / l). Both segments share κ_o, so the union is one sector.
    """
    r = g.r
    u, n0, b0 = g.u, g.n0, g.b0
    half = 0.0
    kappa = 0.0
    for seg in range(2):
        if seg == 0:
            ax, ay, az = g.s
            h_a, L = g.h, l_u
        else:
            ax, ay, az = g.w
            h_a, L = g.h - g.d, l_f
        ox, oy, oz = sph[0] - ax, sph[1] - ay, sph[2] - az
        z = ox * u[0] + oy * u[1] + oz * u[2]
        x = ox * n0[0] + oy * n0[1] + oz * n0[2]
        y = ox * b0[0] + oy * b0[1] + oz * b0[2]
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
        x = (t * L * L + K / t - 2.0 * h_a * z) / (2.0 * r * rho_o)
        if x >= 1.0:
            continue
        if x <= -1.0:
            return _add_sector(kappa, PI, F, nf)
        half = max(half, math.acos(x))
    return _add_sector(kappa, half, F, nf)


@kernel
def _wrist_rule(
    P: ArmParams, g: Geometry, T: FloatArray, F: FloatArray, nf: int
) -> int:  # pragma: no cover
    """The wrist rule (exact cone form of eqs. 6–13, see the module docstring): forbidden
    κ ± δ with δ = arccos((c cos φ − l_f cos θ_lim)/(r sin φ)), c = d − h, appended to F."""
    hx, hy, hz = P.hand[0], P.hand[1], P.hand[2]
    q0 = T[0, 0] * hx + T[0, 1] * hy + T[0, 2] * hz
    q1 = T[1, 0] * hx + T[1, 1] * hy + T[1, 2] * hz
    q2 = T[2, 0] * hx + T[2, 1] * hy + T[2, 2] * hz
    u, n0, b0 = g.u, g.n0, g.b0
    x = q0 * n0[0] + q1 * n0[1] + q2 * n0[2]
    y = q0 * b0[0] + q1 * b0[1] + q2 * b0[2]
    kappa = math.atan2(y, x)
    sphi = math.hypot(x, y)
    cphi = q0 * u[0] + q1 * u[1] + q2 * u[2]
    c = g.d - g.h
    rhs = (c * cphi - P.l_f * math.cos(P.wrist_limit)) / g.r
    if sphi < 1e-12:
        return _add_sector(kappa, PI if rhs < 0.0 else 0.0, F, nf)
    xr = rhs / sphi
    if xr >= 1.0:
        return nf
    if xr <= -1.0:
        return _add_sector(kappa, PI, F, nf)
    return _add_sector(kappa, math.acos(xr), F, nf)


@kernel
def _sorted(x: FloatArray, n: int) -> FloatArray:  # pragma: no cover - compiled
    """``np.sort(x[:n])`` (NaNs last, as numpy orders them), by Shell sort.

    numba's ``np.sort`` is a generic quicksort that costs ~4 s of compile; ``n`` here is a
    few dozen candidate angles, where this sorts as fast.
    """
    out = np.empty(n)
    m = 0
    tail = n
    for i in range(n):  # the NaNs to the end, the numbers in front
        v = x[i]
        if v != v:
            tail -= 1
            out[tail] = v
        else:
            out[m] = v
            m += 1
    gap = m // 2
    while gap > 0:
        for i in range(gap, m):
            v = out[i]
            j = i
            while j >= gap and out[j - gap] > v:
                out[j] = out[j - gap]
                j -= gap
            out[j] = v
        gap //= 2
    return out


# Tangent-type joints (arm joint, numerator quantity, sign, denominator, sign) and
# cosine-type joints (arm joint, quantity, 0: φ_s / 1: φ_w).
_TAN = np.array([[0, 1, 1, 2, -1], [2, 3, 1, 4, 1], [4, 6, 1, 7, -1], [6, 8, 1, 9, 1]])
_COS = np.array([[1, 0, 0], [5, 5, 1]])


@kernel
def feasible_one(
    T: FloatArray,
    prefix: FloatArray,
    prefix_mode: int,
    P: ArmParams,
    branch: int,
    spheres: FloatArray,
    capsules: FloatArray,
    margin: float,
    joint_limits: bool,
    wrist_rule: bool,
) -> tuple[int, float, float, FloatArray]:  # pragma: no cover - compiled
    """The arm-angle intervals of one pose where every constraint holds.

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
        (status, value, value2, (k, 2) intervals): status OK, or a pose, prefix or
        geometry status code of :mod:`~safetouch.model.circle_kernels` with its values.
    """
    empty = np.zeros((0, 2))
    p = P.n_prefix
    st, val = pose_status(T)
    if st != OK:
        return st, val, 0.0, empty
    pre = np.empty(p)
    st = prefix_of(P, T, prefix, prefix_mode, prefix, pre)
    if st != OK:
        return st, 0.0, 0.0, empty
    g = setup(P, T, pre)
    if g.status != OK:
        return g.status, geometry_value(g), g.d, empty
    lower, upper = P.lower, P.upper
    if joint_limits:
        for i in range(p):
            if not lower[i] <= pre[i] <= upper[i]:
                return OK, 0.0, 0.0, empty
    ns, nc = spheres.shape[0], capsules.shape[0]
    nmax = 4 + 2 * ns + (CAPSULE_SAMPLES + 2) * nc
    F = np.empty((nmax, 2))
    # counters start typed (np.int64), not as literals: numba compiles a callee once
    # more for each literal argument it first sees (``_roots``, ``_add_sector``)
    nf = np.int64(0)
    if wrist_rule:
        nf = _wrist_rule(P, g, T, F, nf)
    for i in range(ns):
        nf = _sphere(g, spheres[i], P.l_u, P.l_f, F, nf)
    for i in range(nc):
        nf = _capsule(g, capsules[i], margin, CAPSULE_SAMPLES, F, nf)
    cand = np.empty(1 + 2 * 2 * 6 * 3 + 2 * nf + 1)
    cand[0] = -PI
    nc_ = np.int64(1)
    e_lo = 0 if branch < 0 or (branch >> 1) & 1 == 0 else 1
    e_hi = 1 if branch < 0 or (branch >> 1) & 1 == 1 else 0
    K = g.K
    if joint_limits:
        for ei in range(e_lo, e_hi + 1):
            for t in range(4):
                j, nq, sn, dq, sd = _TAN[t, 0], _TAN[t, 1], _TAN[t, 2], _TAN[t, 3], _TAN[t, 4]
                for li in range(3):
                    L = lower[p + j] if li == 0 else (upper[p + j] if li == 1 else PI)
                    cl, sl = math.cos(L), math.sin(L)
                    P_ = sn * K[ei, nq, 0] * cl - sd * K[ei, dq, 0] * sl
                    Q_ = sn * K[ei, nq, 1] * cl - sd * K[ei, dq, 1] * sl
                    R_ = sn * K[ei, nq, 2] * cl - sd * K[ei, dq, 2] * sl
                    nc_ = _roots(P_, Q_, R_, cand, nc_)
            for t in range(2):
                j, fq = _COS[t, 0], _COS[t, 1]
                phi = P.phi_s if _COS[t, 2] == 0 else P.phi_w
                for li in range(3):
                    L = lower[p + j] if li == 0 else (upper[p + j] if li == 1 else PI)
                    R_ = K[ei, fq, 2] - math.cos(L - phi)
                    nc_ = _roots(K[ei, fq, 0], K[ei, fq, 1], R_, cand, nc_)
    for i in range(nf):
        cand[nc_] = F[i, 0]
        cand[nc_ + 1] = F[i, 1]
        nc_ += 2
    for i in range(nc_):
        cand[i] = min(max(cand[i], -PI), PI)
    cs = _sorted(cand, nc_)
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
                angles(g.K, g.th4, P.phi_s, P.phi_w, ei, sa, ca, Q)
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
                            lo, hi = lower[p + k], upper[p + k]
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
    return OK, 0.0, 0.0, out[:no].copy()


@warm_up_hook
def warm_up() -> None:
    """Compile ``feasible_one`` for the argument types ``Robot`` passes (given and
    trunk-rule prefix, with and without obstacles)."""
    from safetouch.model.srs import example_params

    P = example_params()
    T = np.eye(4)
    T[:3, 3] = (0.2, 0.3, 0.1)
    sph = np.array([[0.1, 0.1, 0.1, 0.05]])
    cap = np.array([[0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.05]])
    feasible_one(T, np.zeros(1), 0, P, -1, NO_SPHERES, NO_CAPSULES, 0.0, True, True)
    feasible_one(T, np.zeros(0), 1, P, 3, sph, cap, 0.01, True, True)
