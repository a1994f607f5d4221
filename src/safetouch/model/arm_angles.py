"""Feasible arm angles: interval arithmetic on the redundancy circle.

For one tool pose the elbow moves on the redundancy circle as the arm angle α varies
(see :mod:`safetouch.model.srs`). This module finds, exactly, the arcs of α where every
constraint holds:

* **Joint limits** (Shimizu et al. 2008, beyond the paper). Each α-dependent joint is of
  tangent type, θ = atan2(σN(α), σD(α)), or cosine type, cos(θ − φ) = f(α), with N, D, f
  of the form ``p sin α + q cos α + c``. A joint reaches a level L (a limit, or ±π where
  atan2 wraps) only where ``N cos L − D sin L = 0`` or ``f = cos(L − φ)``: a sinusoid
  equation with at most two roots, solved in closed form (the same roots as Shimizu's
  quadratics in tan(α/2), without the tan(α/2) = ∞ special case). Singular arm angles
  (N = D = 0) are roots of every level's equation and so are boundaries too. Between
  consecutive candidate roots nothing changes, so one evaluation of the closed-form IK
  at each arc's midpoint decides the arc — the intervals are exact to rounding.
* **The wrist rule** (paper eqs. 6–13): the hand–forearm angle μ must exceed
  π − θ_lim, which forbids a sector κ ± δ. :func:`wrist_rule_sector_paper` transcribes
  the paper's construction; it is exact for θ_lim = π/2 (the paper's case) and only an
  approximation otherwise, so the feasibility computation uses the exact cone form
  :func:`wrist_rule_sector` (derived in ``docs/arm-angle.md``), which reduces to the
  paper's formula at θ_lim = π/2.
* **Obstacles** (paper §2.3.3, fig. 5): a sphere forbids an arc κ_o ± δ_o, in closed form
  (:func:`sphere_sector`); a capsule forbids arcs found by sampling 360 arm angles and
  bisecting every sign change to 1e-10 rad (:func:`capsule_forbidden`; the compiled
  path in :mod:`safetouch.model.srs_kernels` samples Lipschitz-adaptively instead).

This module is the readable numpy reference; ``Robot.feasible_arm_angles`` runs the same
algorithm compiled (:func:`safetouch.model.srs_kernels.feasible_one`, ~10 µs a call).

Intervals are ``(k, 2)`` arrays of ``[start, end]`` (rad) with −π ≤ start < end ≤ π,
sorted and disjoint; an arc across ±π is split in two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from safetouch.model import srs
from safetouch.model.geometry import Capsule, Sphere, segment_distance
from safetouch.model.lie import FloatArray

PI = math.pi
TWO_PI = 2.0 * math.pi
_EMPTY = np.zeros((0, 2))
FULL: FloatArray = np.array([[-PI, PI]])
FULL.flags.writeable = False
CAPSULE_SAMPLES = 360
"""Arm angles sampled per capsule before bisecting the sign changes."""
NO_SPHERES: FloatArray = np.zeros((0, 4))
NO_CAPSULES: FloatArray = np.zeros((0, 7))


# --------------------------------------------------------------------------- intervals


def arc(start: float, width: float) -> FloatArray:
    """The arc from ``start`` counter-clockwise over ``width`` rad, as intervals."""
    if width >= TWO_PI:
        return FULL.copy()
    if width <= 0.0:
        return _EMPTY.copy()
    a = (start + PI) % TWO_PI - PI
    b = a + width
    if b <= PI:
        return np.array([[a, b]])
    return np.array([[-PI, b - TWO_PI], [a, PI]])


def sector(centre: float, half_width: float) -> FloatArray:
    """The sector centre ± half_width (rad) as intervals (empty if half_width ≤ 0)."""
    return arc(centre - half_width, 2.0 * half_width)


def normalize(intervals: FloatArray) -> FloatArray:
    """Sort and merge overlapping or touching intervals inside [−π, π]."""
    iv = np.asarray(intervals, dtype=float).reshape(-1, 2)
    iv = iv[iv[:, 1] > iv[:, 0]]
    if len(iv) == 0:
        return _EMPTY.copy()
    iv = iv[np.argsort(iv[:, 0])]
    out = [list(iv[0])]
    for a, b in iv[1:]:
        if a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out)


def complement(intervals: FloatArray) -> FloatArray:
    """The rest of the circle [−π, π] (boundary points are shared)."""
    iv = normalize(intervals)
    edges = np.concatenate([[-PI], iv.ravel(), [PI]]).reshape(-1, 2)
    return edges[edges[:, 1] > edges[:, 0]]


def intersect(a: FloatArray, b: FloatArray) -> FloatArray:
    """Intersection of two interval sets."""
    out = []
    for s1, e1 in normalize(a):
        for s2, e2 in normalize(b):
            lo, hi = max(s1, s2), min(e1, e2)
            if hi > lo:
                out.append((lo, hi))
    return normalize(np.array(out))


def contains(intervals: FloatArray, alpha: ArrayLike) -> srs.BoolArray:
    """Whether each α (any shape, any range) lies in the intervals (boundaries included)."""
    a = (np.asarray(alpha, dtype=float) + PI) % TWO_PI - PI
    iv = np.asarray(intervals).reshape(-1, 2)
    inside = (a[..., None] >= iv[:, 0]) & (a[..., None] <= iv[:, 1])
    out: srs.BoolArray = np.asarray(inside.any(axis=-1))
    if len(iv) and iv[-1, 1] >= PI:  # −π and π are the same angle
        out |= a == -PI
    return out


def measure(intervals: FloatArray) -> float:
    """Total length (rad) of an interval set."""
    iv = normalize(intervals)
    return float(np.sum(iv[:, 1] - iv[:, 0]))


# --------------------------------------------------------------------------- roots


def sinusoid_roots(P: FloatArray, Q: FloatArray, R: FloatArray) -> FloatArray:
    """All roots α ∈ [−π, π) of ``P sin α + Q cos α + R = 0``, batched over equations.

    ``P sin α + Q cos α = ρ cos(α − β)`` with ρ = √(P² + Q²), β = atan2(P, Q), so
    α = β ± arccos(−R/ρ) where |R| ≤ ρ. Equations with ρ ≈ 0 (α-independent) have no
    isolated roots. Equivalent to Shimizu's quadratic in tan(α/2).

    Returns:
        (k,) roots, unsorted.
    """
    rho = np.hypot(P, Q)
    ok = rho > 1e-14
    x = np.where(ok, -R / np.where(ok, rho, 1.0), 2.0)
    ok &= np.abs(x) <= 1.0
    beta = np.arctan2(P[ok], Q[ok])
    g = np.arccos(x[ok])
    roots = np.concatenate([beta + g, beta - g])
    out: FloatArray = (roots + PI) % TWO_PI - PI
    return out


# Tangent-type joints (arm joint index, numerator quantity, sign, denominator, sign) and
# cosine-type joints (arm joint index, quantity, φ index); see srs.coefficients.
_TANGENT = ((0, 1, 1.0, 2, -1.0), (2, 3, 1.0, 4, 1.0), (4, 6, 1.0, 7, -1.0), (6, 8, 1.0, 9, 1.0))
_COSINE = ((1, 0, 0), (5, 5, 1))


def joint_limit_candidates(
    arm: srs.SRSArm, K: FloatArray, elbows: Sequence[int], joints: Sequence[int] | None = None
) -> FloatArray:
    """Arm angles where some α-dependent joint reaches a limit or wraps at ±π.

    Args:
        arm: the arm constants.
        K: (2, 10, 3) coefficients of one pose (:func:`srs.coefficients`).
        elbows: elbow indices (0: ε = +1, 1: ε = −1) to include.
        joints: arm joint indices (0–6) to include; default all.

    Returns:
        (k,) candidate boundaries in [−π, π).
    """
    P, Q, R = [], [], []
    for e in elbows:
        Ke = K[e]
        for j, n, sn, dq, sd in _TANGENT:
            if joints is not None and j not in joints:
                continue
            for L in (arm.lower[j], arm.upper[j], PI):
                cl, sl = math.cos(L), math.sin(L)
                row = sn * Ke[n] * cl - sd * Ke[dq] * sl
                P.append(row[0])
                Q.append(row[1])
                R.append(row[2])
        for j, fq, pi_ in _COSINE:
            if joints is not None and j not in joints:
                continue
            for L in (arm.lower[j], arm.upper[j], PI):
                row = Ke[fq]
                P.append(row[0])
                Q.append(row[1])
                R.append(row[2] - math.cos(L - float(arm.phi[pi_])))
    if not P:
        return np.zeros(0)
    return sinusoid_roots(np.array(P), np.array(Q), np.array(R))


# --------------------------------------------------------------------------- sectors


def _angle_in_plane(circ: srs.Circle, i: int, v: FloatArray) -> tuple[float, float]:
    """Arm angle of v's component ⟂ u, and that component's length."""
    x = float(v @ circ.n0[i])
    y = float(v @ circ.b0[i])
    return math.atan2(y, x), math.hypot(x, y)


def hand_direction(arm: srs.SRSArm, circ: srs.Circle, i: int = 0) -> FloatArray:
    """Unit hand vector q_h/|q_h| (base frame): the last wrist axis, along the forearm at
    the reference configuration (paper eq. 2's q_h for a hand in line with the forearm)."""
    out: FloatArray = circ.R_T[i] @ arm.hand_tool
    return out


def wrist_limit(arm: srs.SRSArm) -> float:
    """Symmetric wrist-pitch limit θ_lim = min(−lower, upper) of the middle wrist joint."""
    return float(min(-arm.lower[5], arm.upper[5]))


def wrist_rule_sector_paper(
    arm: srs.SRSArm, circ: srs.Circle, i: int = 0, mu_min: float | None = None
) -> tuple[float, float]:
    """Forbidden wrist sector κ ± δ by the paper's construction, eqs. (6)–(13).

    With z' along the shoulder–wrist axis: κ = atan2(q'_h^y, q'_h^x) (eq. 8, in this
    package's α convention), φ = arccos(q_h^z'/|q_h|) (eq. 13), ψ = π − (μ + φ) (eq. 12),
    c = |q_w| − |q_m| (eq. 11), h_r = c tan ψ (eq. 10), δ = arccos(h_r/r) (eq. 9).

    Exact when μ_min = π/2 (the paper's wrist limit); for other limits the planar
    construction is an approximation (use :func:`wrist_rule_sector`).

    Args:
        mu_min: smallest allowed hand–forearm angle μ (rad); default π − θ_lim.

    Returns:
        (κ, δ): centre and half-width (rad); δ = 0 → nothing forbidden, δ = π → all.
    """
    mu = PI - wrist_limit(arm) if mu_min is None else mu_min
    qh = hand_direction(arm, circ, i)
    kappa, _ = _angle_in_plane(circ, i, qh)
    phi = math.acos(max(-1.0, min(1.0, float(qh @ circ.u[i]))))
    psi = PI - (mu + phi)
    c = float(circ.d[i] - circ.h[i])
    cos_psi = math.cos(psi)
    if abs(cos_psi) < 1e-15:
        return kappa, 0.0
    h_r = c * math.tan(psi)
    x = h_r / float(circ.r[i])
    if x >= 1.0:
        return kappa, 0.0
    if x <= -1.0:
        return kappa, PI
    return kappa, math.acos(x)


def wrist_rule_sector(
    arm: srs.SRSArm, circ: srs.Circle, i: int = 0, limit: float | None = None
) -> tuple[float, float]:
    """Forbidden wrist sector κ ± δ, exact for any wrist limit θ_lim.

    The forearm direction at α is (q_w − q_u(α))/l_f; its angle with the hand vector
    (φ from the axis, in-plane direction κ) stays ≤ θ_lim iff
    ``sin φ cos(α − κ) ≤ (c cos φ − l_f cos θ_lim)/r``. So δ = arccos of the right side
    over sin φ. At θ_lim = π/2 this is the paper's eq. (9)–(12).

    Returns:
        (κ, δ) as :func:`wrist_rule_sector_paper`.
    """
    th = wrist_limit(arm) if limit is None else limit
    qh = hand_direction(arm, circ, i)
    kappa, sphi = _angle_in_plane(circ, i, qh)
    cphi = float(qh @ circ.u[i])
    c = float(circ.d[i] - circ.h[i])
    rhs = (c * cphi - arm.l_f * math.cos(th)) / float(circ.r[i])
    if sphi < 1e-12:
        return kappa, (PI if rhs < 0.0 else 0.0)
    x = rhs / sphi
    if x >= 1.0:
        return kappa, 0.0
    if x <= -1.0:
        return kappa, PI
    return kappa, math.acos(x)


def sphere_sector(
    circ: srs.Circle, i: int, centre: FloatArray, clearance: float, l_u: float, l_f: float
) -> tuple[float, float]:
    """Arm angles where upper arm or forearm (segments s–q_u, q_u–w) come nearer than
    ``clearance`` to ``centre``: the sector κ_o ± δ_o (paper fig. 5), in closed form.

    For a segment from apex a (shoulder or wrist centre) to the elbow, a point at
    parameter t is at squared distance ``t²l² − 2t h z_o + K − 2t r ρ_o cos(α − κ_o)``
    + ρ₀² from the obstacle (h: axial offset of the circle centre from a, z_o, ρ_o, κ_o:
    the obstacle's axial, radial and angular coordinates, K = |o − a|² − ρ₀²). The arc
    is κ_o ± arccos(min over t of (t l² + K/t − 2 h z_o)/(2 r ρ_o)), minimum at
    t* = min(1, √K / l). Both segments share κ_o, so the union is one sector.

    Returns:
        (κ_o, δ_o); δ_o = 0 → clear everywhere, δ_o = π → blocked everywhere.
    """
    u, n0, b0 = circ.u[i], circ.n0[i], circ.b0[i]
    r = float(circ.r[i])
    half = 0.0
    kappa = 0.0
    for apex, h_a, L in (
        (circ.s[i], float(circ.h[i]), l_u),
        (circ.w[i], float(circ.h[i] - circ.d[i]), l_f),
    ):
        o = centre - apex
        z = float(o @ u)
        x, y = float(o @ n0), float(o @ b0)
        rho_o = math.hypot(x, y)
        kappa = math.atan2(y, x)
        K = float(o @ o) - clearance * clearance
        if K <= 0.0:
            return kappa, PI
        if rho_o < 1e-12:
            t = min(1.0, max(0.0, h_a * z / (L * L)))
            if t * t * L * L - 2.0 * t * h_a * z + K < 0.0:
                return kappa, PI
            continue
        t = min(1.0, math.sqrt(K) / L)
        g = (t * L * L + K / t - 2.0 * h_a * z) / (2.0 * r * rho_o)
        if g >= 1.0:
            continue
        if g <= -1.0:
            return kappa, PI
        half = max(half, math.acos(g))
    return kappa, half


def arm_clearance(circ: srs.Circle, i: int, alpha: FloatArray, obstacle: Capsule) -> FloatArray:
    """Distance (m) from the upper arm and forearm segments to a capsule's axis, minus its
    radius, at arm angles α (M,) → (M,)."""
    e = circ.elbow(np.asarray(alpha, dtype=float)[None])[0]  # (M, 3)
    s = np.broadcast_to(circ.s[i], e.shape)
    w = np.broadcast_to(circ.w[i], e.shape)
    a = np.broadcast_to(obstacle.a, e.shape)
    b = np.broadcast_to(obstacle.b, e.shape)
    d = np.minimum(segment_distance(s, e, a, b), segment_distance(e, w, a, b))
    out: FloatArray = d - obstacle.radius
    return out


def capsule_forbidden(
    circ: srs.Circle, i: int, capsule: Capsule, margin: float, samples: int = CAPSULE_SAMPLES
) -> FloatArray:
    """Arm angles where the arm comes nearer than ``margin`` to a capsule, as intervals.

    The clearance is sampled at ``samples`` arm angles and every sign change bisected
    to 1e-10 rad. Forbidden arcs narrower than the sample spacing that do not straddle
    a sample can be missed (a grazing obstacle).
    """
    if i != 0:
        raise ValueError("capsule_forbidden works on pose index 0 of a one-pose circle")
    grid = np.linspace(-PI, PI, samples + 1)
    g = arm_clearance(circ, i, grid, capsule) - margin
    bad = g < 0.0
    if bad.all():
        return FULL.copy()
    if not bad.any():
        return _EMPTY.copy()
    k = np.nonzero(bad[:-1] != bad[1:])[0]
    lo = grid[k].copy()
    hi = grid[k + 1].copy()
    lo_bad = bad[k]
    for _ in range(36):
        mid = 0.5 * (lo + hi)
        mb = arm_clearance(circ, i, mid, capsule) - margin < 0.0
        same = mb == lo_bad
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
    roots = 0.5 * (lo + hi)
    edges = np.concatenate([[-PI], roots, [PI]])
    mids = 0.5 * (edges[:-1] + edges[1:])
    mbad = arm_clearance(circ, i, mids, capsule) - margin < 0.0
    return normalize(np.stack([edges[:-1][mbad], edges[1:][mbad]], axis=1))


# --------------------------------------------------------------------------- combination


def feasible(
    arm: srs.SRSArm,
    circ: srs.Circle,
    K: FloatArray,
    th4: FloatArray,
    prefix: FloatArray,
    branch: int | None = None,
    obstacles: Sequence[Sphere | Capsule] = (),
    margin: float = 0.0,
    joint_limits: bool = True,
    wrist_rule: bool = True,
    joints: Sequence[int] | None = None,
) -> FloatArray:
    """Arm-angle intervals where every constraint holds, for pose 0 of ``circ``.

    Args:
        arm: the arm constants.
        circ: a one-pose circle (:func:`srs.circle`), reachable and not singular.
        K, th4: its coefficients (:func:`srs.coefficients`), (1, 2, 10, 3) and (1, 2).
        prefix: (p,) prefix angles (rad).
        branch: branch index 0–7, or None for "at least one branch".
        obstacles: spheres and capsules (base frame).
        margin: clearance (m) the upper arm and forearm segments must keep from every
            obstacle's surface.
        joint_limits: enforce the position limits of the arm joints (and the prefix).
        wrist_rule: enforce the wrist rule (exact form of eqs. 6–13).
        joints: restrict the joint-limit check to these arm joint indices (0–6).

    Returns:
        (k, 2) sorted disjoint intervals (rad).
    """
    branches = list(range(8)) if branch is None else [branch]
    elbows = sorted({(b >> 1) & 1 for b in branches})
    cands = [np.array([-PI])]
    forbidden: list[FloatArray] = []
    if joint_limits:
        if arm.n_prefix and not np.all((prefix >= arm.prefix_lower) & (prefix <= arm.prefix_upper)):
            return _EMPTY.copy()
        cands.append(joint_limit_candidates(arm, K[0], elbows, joints))
    if wrist_rule:
        kap, dl = wrist_rule_sector(arm, circ, 0)
        forbidden.append(sector(kap, dl))
    clearance = float(margin)
    for ob in obstacles:
        if isinstance(ob, Sphere):
            kap, dl = sphere_sector(circ, 0, ob.center, ob.radius + clearance, arm.l_u, arm.l_f)
            forbidden.append(sector(kap, dl))
        elif isinstance(ob, Capsule):
            forbidden.append(capsule_forbidden(circ, 0, ob, clearance))
        else:
            raise TypeError(f"obstacles must be Sphere or Capsule, got {type(ob).__name__}")
    for f in forbidden:
        if len(f):
            cands.append(f.ravel())
    edges = np.unique(np.clip(np.concatenate(cands), -PI, PI))
    edges = np.concatenate([edges, [PI]])
    edges = edges[np.concatenate([[True], np.diff(edges) > 0.0])]
    mids = 0.5 * (edges[:-1] + edges[1:])
    ok = np.ones(len(mids), dtype=bool)
    if joint_limits:
        vals = srs.evaluate(K, mids[None])[0]  # (M, 2, 10)
        q = srs.angles_from_values(vals, np.broadcast_to(th4, (len(mids), 2)), arm.phi)
        q = srs.fit_limits(q[:, branches], arm.lower, arm.upper)
        inl = (q >= arm.lower) & (q <= arm.upper)
        if joints is not None:
            inl = inl[..., list(joints)]
        ok &= inl.all(axis=-1).any(axis=-1)
    for f in forbidden:
        if len(f):
            ok &= ~contains(f, mids)
    return normalize(np.stack([edges[:-1][ok], edges[1:][ok]], axis=1))
