"""Reference (oracle) implementation of the closed-form SRS IK, for the tests only.

The readable numpy batch solver (:func:`solve_batch`) and the pure-Python
:class:`ScalarSolver`, the same equations as the compiled kernels of
:mod:`safetouch.model.ik_kernels` / :mod:`safetouch.model.circle_kernels` (which are THE
implementation in ``src``). Tests compare kernel against oracle; FK and pinocchio are the
oracles of both. Moved here from ``safetouch.model.srs`` (issue 10).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

import safetouch
from safetouch.errors import (
    NoSolutionError,
    PoseInputError,
    SingularPoseError,
    UnreachableError,
)
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray
from safetouch.model.srs import (
    LIMIT_TOL,
    RADIUS_TOL,
    SINGULAR_TOL,
    VERTICAL_TOL,
    BatchSolution,
    Circle,
    SRSArm,
    reference_frame,
)

_FALLBACK = np.array([1.0, 0.0, 0.0])
_TWO_PI = 2.0 * math.pi
Triple = tuple[float, float, float]

# --------------------------------------------------------------------------- input checks


def check_pose(T: ArrayLike, batch: bool = False) -> FloatArray:
    """Validate a tool pose T_base_tool: (4, 4) (or (N, 4, 4) with ``batch``).

    Raises:
        PoseInputError: wrong shape, NaN/inf, rotation not orthonormal (tol 1e-6) or a
            last row other than (0, 0, 0, 1).
    """
    try:
        arr = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as e:
        raise PoseInputError(f"pose must be a numeric 4×4 matrix: {e}") from e
    want = "(N, 4, 4)" if batch else "(4, 4)"
    if arr.shape[-2:] != (4, 4) or arr.ndim != (3 if batch else 2):
        raise PoseInputError(f"pose must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise PoseInputError("pose has a non-finite entry")
    c0, c1, c2 = arr[..., :3, 0], arr[..., :3, 1], arr[..., :3, 2]
    err = 0.0
    for x, y, ref in ((c0, c0, 1.0), (c1, c1, 1.0), (c2, c2, 1.0), (c0, c1, 0.0), (c0, c2, 0.0)):
        err = max(err, float(np.abs(np.sum(x * y, axis=-1) - ref).max(initial=0.0)))
    err = max(err, float(np.abs(np.sum(c1 * c2, axis=-1)).max(initial=0.0)))
    det = np.sum(np.cross(c0, c1) * c2, axis=-1)
    if err > 1e-6 or (det <= 0).any():
        raise PoseInputError(f"pose rotation is not a rotation matrix (|RᵀR − I| = {err:.2g})")
    if np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(initial=0.0) > 1e-12:
        raise PoseInputError("pose last row must be (0, 0, 0, 1)")
    return arr


def pose_list(T: ArrayLike) -> list[list[float]]:
    """Validate one pose cheaply in plain Python and return it as nested lists (4×4).

    Same checks as :func:`check_pose` (shape, finite, orthonormal rotation with det +1 to
    1e-6, last row (0, 0, 0, 1)) at a fraction of the cost, for the 1 kHz control path.

    Raises:
        PoseInputError: as :func:`check_pose`.
    """
    if isinstance(T, np.ndarray) and T.shape == (4, 4) and T.dtype == np.float64:
        L = T.tolist()
    else:
        L = check_pose(T).tolist()
    r0, r1, r2, r3 = L
    if not math.isfinite(sum(r0) + sum(r1) + sum(r2) + sum(r3)):
        raise PoseInputError("pose has a non-finite entry")
    if r3 != [0.0, 0.0, 0.0, 1.0]:
        raise PoseInputError("pose last row must be (0, 0, 0, 1)")
    a0, a1, a2 = r0[0], r1[0], r2[0]
    b0, b1, b2 = r0[1], r1[1], r2[1]
    c0, c1, c2 = r0[2], r1[2], r2[2]
    err = max(
        abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0),
        abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0),
        abs(c0 * c0 + c1 * c1 + c2 * c2 - 1.0),
        abs(a0 * b0 + a1 * b1 + a2 * b2),
        abs(a0 * c0 + a1 * c1 + a2 * c2),
        abs(b0 * c0 + b1 * c1 + b2 * c2),
    )
    det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
    if err > 1e-6 or det <= 0.0:
        raise PoseInputError(f"pose rotation is not a rotation matrix (|RᵀR − I| = {err:.2g})")
    return L


def prefix_transform(arm: SRSArm, theta: FloatArray) -> FloatArray:
    """Product of the prefix exponentials g_P = exp(ξ̂₁θ₁)···exp(ξ̂_pθ_p): (N, p) → (N, 4, 4)."""
    N = theta.shape[0]
    out = np.broadcast_to(np.eye(4), (N, 4, 4)).copy()
    for i in range(arm.n_prefix):
        C = np.empty((N, 3))
        C[:, 0] = 1.0
        C[:, 1] = np.sin(theta[:, i])
        C[:, 2] = 1.0 - np.cos(theta[:, i])
        out = out @ (C @ arm.prefix_X[i]).reshape(N, 4, 4)
    return out


def circle(arm: SRSArm, T: FloatArray, prefix: FloatArray) -> Circle:
    """Redundancy circle (eqs. 3–4) of poses T (N, 4, 4) at prefix angles (N, p)."""
    gP = prefix_transform(arm, prefix)
    R_P = gP[:, :3, :3]
    s = R_P @ arm.s_ref + gP[:, :3, 3]
    R_T = T[:, :3, :3]
    w = R_T @ arm.w_tool + T[:, :3, 3]
    q_w = w - s
    d = np.linalg.norm(q_w, axis=-1)
    l_u, l_f = arm.l_u, arm.l_f
    reach = np.maximum(d - (l_u + l_f), abs(l_u - l_f) - d)
    dd = np.where(d > SINGULAR_TOL, d, 1.0)
    u, n0, b0 = reference_frame(np.where(d[:, None] > SINGULAR_TOL, q_w, _FALLBACK))
    h = (l_u * l_u - l_f * l_f + dd * dd) / (2.0 * dd)  # |q_m|, eq. (3)
    r = np.sqrt(np.maximum(l_u * l_u - h * h, 0.0))  # eq. (4)
    cos_elbow = np.clip((dd * dd - l_u * l_u - l_f * l_f) / (2.0 * l_u * l_f), -1.0, 1.0)
    return Circle(
        s=s,
        w=w,
        d=d,
        u=u,
        n0=n0,
        b0=b0,
        centre=s + h[:, None] * u,
        h=h,
        r=r,
        cos_elbow=cos_elbow,
        reach=reach,
        R_P=R_P,
        R_T=R_T,
        T=T,
    )


def check_circle(circ: Circle, i: int = 0) -> None:
    """Raise for pose i of ``circ`` if it is out of reach or singular.

    Raises:
        UnreachableError: the wrist centre is outside the reachable shell.
        SingularPoseError: wrist centre on the shoulder, or straight elbow (r ≈ 0).
    """
    d = float(circ.d[i])
    if d <= SINGULAR_TOL:
        raise SingularPoseError(f"wrist centre on the shoulder centre (d = {d:.3g} m)", d)
    reach = float(circ.reach[i])
    if reach > 0.0:
        raise UnreachableError(
            f"pose out of reach by {reach:.6g} m (shoulder–wrist distance {d:.6g} m)", reach
        )
    r = float(circ.r[i])
    if r <= RADIUS_TOL:
        raise SingularPoseError(
            f"elbow straight or fully folded: redundancy circle radius r = {r:.3g} m, "
            "the arm angle is undefined",
            r,
        )


# --------------------------------------------------------------------------- coefficients


def _rows_times(Y: FloatArray, R: FloatArray) -> FloatArray:
    """(Y R)[n] for stacks of 3×3 matrices, element-wise (numpy's batched matmul is slow
    for tiny matrices): row k of the result is Rᵀ y_k."""
    out: FloatArray = (Y[:, :, :, None] * R[:, None, :, :]).sum(axis=2)
    return out


def coefficients(arm: SRSArm, circ: Circle) -> tuple[FloatArray, FloatArray]:
    """Sinusoid coefficients of every joint-angle ingredient, for both elbow signs.

    Each quantity is ``x·Rot(k, α)(G₀ v)`` for a base-frame vector x and an arm-frame
    vector v (see the module docstring). With the reference triad (x_r, y_r, z_r) of the
    elbow sign, G₀ v = u α₁ + n₀ α₂ − b₀ α₃ where α₁ = x_r·v, α₂ = y_r·v, α₃ = z_r·v, so
    the sin, cos and constant coefficients are ``α₂ x_b + α₃ x_n``, ``α₂ x_n − α₃ x_b``
    and ``α₁ x_u`` with x_u, x_n, x_b the projections of x on u, n₀, b₀ — element-wise
    array arithmetic only (no batched 3×3 products).

    Returns:
        K: (N, 2, 10, 3) — for elbow index e (0: ε = +1, 1: ε = −1) and quantity j,
            the value is ``K[..., 0] sin α + K[..., 1] cos α + K[..., 2]``; quantities
            0–4 are the shoulder's f, b·Rc, (a×b)·Rc, b·Rᵀa, (c×b)·Rᵀa, 5–9 the wrist's.
        theta4: (N, 2) elbow joint angle for ε = +1, −1 (rad).
    """
    c4 = circ.cos_elbow
    s4 = np.sqrt(np.maximum(1.0 - c4 * c4, 0.0))
    eps = np.array([1.0, -1.0])
    th4 = np.arccos(c4)[:, None] * eps  # (N, 2)
    dd = np.where(circ.d > SINGULAR_TOL, circ.d, 1.0)
    cx = ((arm.l_u + arm.l_f * c4) / dd)[:, None, None]  # (N, 1, 1)
    S = (arm.l_f * s4 / dd)[:, None, None]
    e = eps[None, :, None]  # (1, 2, 1)
    sh, wr = arm.sh, arm.wr
    uref, mref, w4 = arm.u_ref, arm.m_ref, arm.w4
    # Shoulder v vectors (c, c, c, b, c×b): constant in the arm frame.
    vs = sh[[2, 2, 2, 1, 4]]
    Uv, Mv, Wv = vs @ uref, vs @ mref, vs @ w4  # (5,)
    a1s = cx * Uv + e * S * Mv
    a2s = S * Uv - e * cx * Mv
    a3s = np.broadcast_to(-e * Wv, a1s.shape)
    # Wrist v vectors R4·(a, b, a×b, a, a): u_ref·R4v = c4 A1 + ε s4 A2 (ω4 ⟂ u_ref, m_ref).
    vw = wr[[0, 1, 3, 0, 0]]
    wv = np.cross(w4, vw)
    cc = c4[:, None, None]
    es = e * s4[:, None, None]
    Uw = cc * (vw @ uref) + es * (wv @ uref)  # (N, 2, 5)
    Mw = cc * (vw @ mref) + es * (wv @ mref)
    a1w = cx * Uw + e * S * Mw
    a2w = S * Uw - e * cx * Mw
    a3w = np.broadcast_to(-e * (vw @ w4), a1w.shape)
    A1 = np.concatenate([a1s, a1w], axis=-1)  # (N, 2, 10)
    A2 = np.concatenate([a2s, a2w], axis=-1)
    A3 = np.concatenate([a3s, a3w], axis=-1)
    # x vectors: shoulder R_P·(a, b, a×b, a, a); wrist H·(c, c, c, b, c×b), H = R_T R0ᵀ.
    # Their projections x·y = x_ref·(Mᵀ y) for y ∈ {u, n0, b0}.
    Y = np.stack([circ.u, circ.n0, circ.b0], axis=1)  # (N, 3, 3): rows u, n0, b0
    N = Y.shape[0]
    Ysh = Y if arm.n_prefix == 0 else _rows_times(Y, circ.R_P)  # rows R_Pᵀ y
    Ywr = (_rows_times(Y, circ.R_T).reshape(3 * N, 3) @ arm.R0.T).reshape(N, 3, 3)
    Xsh = sh[[0, 1, 3, 0, 0]]
    Xwr = wr[[2, 2, 2, 1, 4]]
    proj = np.concatenate([Ysh @ Xsh.T, Ywr @ Xwr.T], axis=-1)  # (N, 3, 10)
    xu = proj[:, None, 0]
    xn = proj[:, None, 1]
    xb = proj[:, None, 2]
    K = np.empty((*A1.shape, 3))
    K[..., 0] = A2 * xb + A3 * xn
    K[..., 1] = A2 * xn - A3 * xb
    K[..., 2] = A1 * xu
    return K, th4


def wrap(theta: FloatArray) -> FloatArray:
    """Angles wrapped to [−π, π)."""
    out: FloatArray = (theta + math.pi) % _TWO_PI - math.pi
    return out


def fit_limits(q: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """Shift angles by ±2π where that brings them inside [lower, upper] (joints > π)."""
    up = (q < lower) & (q + _TWO_PI <= upper)
    dn = (q > upper) & (q - _TWO_PI >= lower)
    return q + _TWO_PI * up - _TWO_PI * dn


def angles_from_values(vals: FloatArray, th4: FloatArray, phi: FloatArray) -> FloatArray:
    """Arm joint angles of all 8 branches from the 10 quantities.

    Args:
        vals: (..., 2, 10) quantity values per elbow sign.
        th4: (..., 2) elbow angles.
        phi: (2,) middle-joint offsets.

    Returns:
        (..., 8, 7) arm joint angles (rad), branch index order, before ``fit_limits``.
    """
    lead = vals.shape[:-2]
    out = np.empty((*lead, 2, 2, 2, 7))  # (shoulder σ, elbow, wrist σ, joint)
    for e in range(2):
        v = vals[..., e, :]
        fs = np.arccos(np.clip(v[..., 0], -1.0, 1.0))
        fw = np.arccos(np.clip(v[..., 5], -1.0, 1.0))
        a1 = np.arctan2(v[..., 1], -v[..., 2])
        a3 = np.arctan2(v[..., 3], v[..., 4])
        a5 = np.arctan2(v[..., 6], -v[..., 7])
        a7 = np.arctan2(v[..., 8], v[..., 9])
        b1 = np.arctan2(-v[..., 1], v[..., 2])
        b3 = np.arctan2(-v[..., 3], -v[..., 4])
        b5 = np.arctan2(-v[..., 6], v[..., 7])
        b7 = np.arctan2(-v[..., 8], -v[..., 9])
        for si, (t1, t2, t3) in enumerate(((a1, phi[0] + fs, a3), (b1, phi[0] - fs, b3))):
            o = out[..., si, e, :, :]
            o[..., 0] = t1[..., None]
            o[..., 1] = t2[..., None]
            o[..., 2] = t3[..., None]
            o[..., 3] = th4[..., e, None]
            o[..., 0, 4] = a5
            o[..., 0, 5] = phi[1] + fw
            o[..., 0, 6] = a7
            o[..., 1, 4] = b5
            o[..., 1, 5] = phi[1] - fw
            o[..., 1, 6] = b7
    out[..., [1, 5]] = wrap(out[..., [1, 5]])
    return out.reshape(*lead, 8, 7)


def evaluate(K: FloatArray, alpha: FloatArray) -> FloatArray:
    """Quantity values at α: K (N, 2, 10, 3), α (N,) or (N, M) → (N, 2, 10) or (N, M, 2, 10)."""
    a = np.asarray(alpha, dtype=float)
    if a.ndim == 1:
        basis = np.stack([np.sin(a), np.cos(a), np.ones_like(a)], axis=-1)  # (N, 3)
        out: FloatArray = np.einsum("nejk,nk->nej", K, basis)
        return out
    basis = np.stack([np.sin(a), np.cos(a), np.ones_like(a)], axis=-1)  # (N, M, 3)
    out = np.einsum("nejk,nmk->nmej", K, basis)
    return out


# --------------------------------------------------------------------------- solvers


def _prefix_array(arm: SRSArm, prefix: ArrayLike | None, N: int) -> FloatArray:
    p = arm.n_prefix
    if prefix is None:
        return np.zeros((N, p))
    arr = np.asarray(prefix, dtype=float)
    if arr.shape == (p,):
        arr = np.broadcast_to(arr, (N, p))
    if arr.shape != (N, p):
        raise PoseInputError(f"prefix must have shape ({p},) or ({N}, {p}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise PoseInputError("prefix has a non-finite value")
    return arr


def solve_batch(
    arm: SRSArm, T: FloatArray, alpha: FloatArray, prefix: ArrayLike | None = None
) -> BatchSolution:
    """Closed-form IK of N poses, all 8 branches, vectorised.

    Args:
        arm: the arm constants.
        T: (N, 4, 4) tool poses T_base_tool (validated by the caller).
        alpha: (N,) arm angles (rad).
        prefix: None (zeros), (p,) or (N, p) prefix angles (rad).

    Returns:
        A :class:`BatchSolution`.
    """
    N = T.shape[0]
    P = _prefix_array(arm, prefix, N)
    circ = circle(arm, T, P)
    K, th4 = coefficients(arm, circ)
    vals = evaluate(K, alpha)
    qa = angles_from_values(vals, th4, arm.phi)  # (N, 8, 7)
    if np.any(arm.lower < -math.pi) or np.any(arm.upper > math.pi):
        qa = fit_limits(qa, arm.lower, arm.upper)
    near_lim = (qa >= arm.lower - LIMIT_TOL) & (qa <= arm.upper + LIMIT_TOL)
    qa = np.where(near_lim, np.clip(qa, arm.lower, arm.upper), qa)
    ok = (circ.reach <= 0.0) & (circ.r > RADIUS_TOL) & (circ.d > SINGULAR_TOL)
    ok &= np.isfinite(qa).all(axis=(1, 2))
    p = arm.n_prefix
    q = np.empty((N, 8, p + 7))
    q[:, :, :p] = P[:, None, :]
    q[:, :, p:] = np.where(ok[:, None, None], qa, 0.0)
    within = ok[:, None] & np.all((qa >= arm.lower) & (qa <= arm.upper), axis=-1)
    if p:
        within &= np.all((P >= arm.prefix_lower) & (P <= arm.prefix_upper), axis=-1)[:, None]
    return BatchSolution(q=q, reachable=ok, within_limits=within)


# --------------------------------------------------------------------------- scalar solver


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class ScalarSolver:
    """Single-pose closed-form IK in plain Python floats, all 8 branches.

    The same equations as :func:`solve_batch` (see the module docstring), arranged so
    that a solve costs a few hundred float operations and no numpy calls: every dot
    product of a constant vector with the reference triad (x_r, y_r, z_r) is
    precomputed, the elbow sign enters as ±1 factors, and the α dependence through
    ρ(α) = cos α n₀ + sin α b₀ and u × ρ(α) = sin α n₀ − cos α b₀.
    """

    def __init__(self, arm: SRSArm) -> None:
        self.arm = arm
        self.p = arm.n_prefix
        self.l_u = arm.l_u
        self.l_f = arm.l_f

        def t(v: FloatArray) -> tuple[float, float, float]:
            return (float(v[0]), float(v[1]), float(v[2]))

        self.s_ref = t(arm.s_ref)
        self.w_tool = t(arm.w_tool)
        uref, mref, w4 = arm.u_ref, arm.m_ref, arm.w4
        sh, wr = arm.sh, arm.wr
        # Shoulder: arm-frame x vectors (a, b, a×b) — moved by R_P at solve time.
        self.sh_x = [t(sh[0]), t(sh[1]), t(sh[3])]
        # Shoulder v vectors c, b, c×b: (u_ref·v, m_ref·v, ω4·v).
        self.sh_v = [
            (float(uref @ v), float(mref @ v), float(w4 @ v)) for v in (sh[2], sh[1], sh[4])
        ]
        # Wrist v vectors a, b, a×b before R4: u_ref·R4v = c4·A1 + ε s4·A2, etc.
        self.wr_v = []
        for v in (wr[0], wr[1], wr[3]):
            wv = np.cross(w4, v)
            self.wr_v.append(
                (
                    float(uref @ v),
                    float(uref @ wv),
                    float(mref @ v),
                    float(mref @ wv),
                    float(w4 @ v),
                )
            )
        # Wrist x vectors c, b, c×b in tool coordinates: H x = R_T (R0ᵀ x).
        self.wr_x = [t(arm.R0.T @ v) for v in (wr[2], wr[1], wr[4])]
        self.phi_s = float(arm.phi[0])
        self.phi_w = float(arm.phi[1])
        self.lower = [float(x) for x in (*arm.prefix_lower, *arm.lower)]
        self.upper = [float(x) for x in (*arm.prefix_upper, *arm.upper)]
        # Joints whose limits reach beyond [−π, π): their angle may need a ±2π shift.
        self.shift = [
            lo < -math.pi or hi > math.pi for lo, hi in zip(self.lower, self.upper, strict=True)
        ]
        self.prefix_axes = [t(a) for a in arm.prefix_axes]
        self.prefix_points = [t(q) for q in arm.prefix_points]

    def _prefix(self, theta: list[float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Rotation R_P (row-major, 9 floats) and translation of the prefix product."""
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
        t0 = t1 = t2 = 0.0
        for (x, y, z), (px, py, pz), th in zip(
            self.prefix_axes, self.prefix_points, theta, strict=True
        ):
            c = math.cos(th)
            s = math.sin(th)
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

    def common(self, T: list[list[float]], alpha: float, prefix: list[float]) -> tuple[Any, ...]:
        """The elbow-independent part of the solve at arm angle α (pass to :meth:`elbow`).

        Args:
            T: tool pose T_base_tool as nested lists (4×4).
            alpha: arm angle (rad).
            prefix: (p,) prefix angles (rad).

        Returns:
            An opaque tuple; ``th4 = common[8]`` is the elbow angle for ε = +1.

        Raises:
            UnreachableError, SingularPoseError: see :func:`check_circle`.
        """
        sx_, sy_, sz_ = self.s_ref
        if self.p:
            (m0, m1, m2, m3, m4, m5, m6, m7, m8), (p0, p1, p2) = self._prefix(prefix)
            s0 = m0 * sx_ + m1 * sy_ + m2 * sz_ + p0
            s1 = m3 * sx_ + m4 * sy_ + m5 * sz_ + p1
            s2 = m6 * sx_ + m7 * sy_ + m8 * sz_ + p2
            xs = [
                (
                    m0 * a + m1 * b + m2 * c,
                    m3 * a + m4 * b + m5 * c,
                    m6 * a + m7 * b + m8 * c,
                )
                for a, b, c in self.sh_x
            ]
        else:
            s0, s1, s2 = sx_, sy_, sz_
            xs = self.sh_x
        T0, T1, T2 = T[0], T[1], T[2]
        a00, a01, a02, a03 = T0
        a10, a11, a12, a13 = T1
        a20, a21, a22, a23 = T2
        a, b, c = self.w_tool
        qx = a00 * a + a01 * b + a02 * c + a03 - s0
        qy = a10 * a + a11 * b + a12 * c + a13 - s1
        qz = a20 * a + a21 * b + a22 * c + a23 - s2
        d2 = qx * qx + qy * qy + qz * qz
        d = math.sqrt(d2)
        l_u, l_f = self.l_u, self.l_f
        if d <= SINGULAR_TOL:
            raise SingularPoseError(f"wrist centre on the shoulder centre (d = {d:.3g} m)", d)
        reach = max(d - (l_u + l_f), abs(l_u - l_f) - d)
        if reach > 0.0:
            raise UnreachableError(
                f"pose out of reach by {reach:.6g} m (shoulder–wrist distance {d:.6g} m)",
                reach,
            )
        h = (l_u * l_u - l_f * l_f + d2) / (2.0 * d)
        r2 = l_u * l_u - h * h
        r = math.sqrt(r2) if r2 > 0.0 else 0.0
        if r <= RADIUS_TOL:
            raise SingularPoseError(
                f"elbow straight or fully folded: redundancy circle radius r = {r:.3g} m, "
                "the arm angle is undefined",
                r,
            )
        ux, uy, uz = qx / d, qy / d, qz / d
        # n0: downward vertical projected ⟂ u (fallback +x near vertical).
        nx, ny, nz = uz * ux, uz * uy, uz * uz - 1.0
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        if nn < VERTICAL_TOL:
            nx, ny, nz = 1.0 - ux * ux, -ux * uy, -ux * uz
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx / nn, ny / nn, nz / nn
        bx, by, bz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
        ca = math.cos(alpha)
        sa = math.sin(alpha)
        # ρ(α) and u × ρ(α)
        rx, ry, rz = ca * nx + sa * bx, ca * ny + sa * by, ca * nz + sa * bz
        zx, zy, zz = sa * nx - ca * bx, sa * ny - ca * by, sa * nz - ca * bz
        # Projections (x·u, x·ρ, x·(u×ρ)) of the shoulder x vectors ...
        (x0, x1, x2), (y0, y1, y2), (w0, w1, w2) = xs
        pa = (x0 * ux + x1 * uy + x2 * uz, x0 * rx + x1 * ry + x2 * rz, x0 * zx + x1 * zy + x2 * zz)
        pb = (y0 * ux + y1 * uy + y2 * uz, y0 * rx + y1 * ry + y2 * rz, y0 * zx + y1 * zy + y2 * zz)
        pab = (
            w0 * ux + w1 * uy + w2 * uz,
            w0 * rx + w1 * ry + w2 * rz,
            w0 * zx + w1 * zy + w2 * zz,
        )
        # ... and of the wrist x vectors H x = R_T (R0ᵀ x).
        wx = []
        for x0, x1, x2 in self.wr_x:
            hx = a00 * x0 + a01 * x1 + a02 * x2
            hy = a10 * x0 + a11 * x1 + a12 * x2
            hz = a20 * x0 + a21 * x1 + a22 * x2
            wx.append(
                (
                    hx * ux + hy * uy + hz * uz,
                    hx * rx + hy * ry + hz * rz,
                    hx * zx + hy * zy + hz * zz,
                )
            )
        pc, pwb, pcb = wx
        c4 = (d2 - l_u * l_u - l_f * l_f) / (2.0 * l_u * l_f)
        c4 = 1.0 if c4 > 1.0 else (-1.0 if c4 < -1.0 else c4)
        s4 = math.sqrt(1.0 - c4 * c4)
        th4 = math.acos(c4)
        cx = (l_u + l_f * c4) / d
        S = l_f * s4 / d
        return (pa, pb, pab, pc, pwb, pcb, c4, s4, th4, cx, S)

    def elbow(self, common: tuple[Any, ...], e: float) -> tuple[Triple, Triple, Triple, Triple]:
        """Shoulder (σ = +1, −1) and wrist (σ = +1, −1) triples for elbow sign e = ±1."""
        pa, pb, pab, pc, pwb, pcb, c4, s4, _, cx, S = common
        (sc_u, sc_m, sc_w), (sb_u, sb_m, sb_w), (scb_u, scb_m, scb_w) = self.sh_v
        wa, wb, wab = self.wr_v
        phi_s, phi_w = self.phi_s, self.phi_w
        atan2, acos = math.atan2, math.acos
        pi = math.pi
        two_pi = _TWO_PI
        eS = e * S
        ecx = e * cx
        # v-dependent factors (x_r·v, y_r·v, z_r·v) of each v vector
        k0, k1, k2 = cx * sc_u + eS * sc_m, S * sc_u - ecx * sc_m, -e * sc_w
        f_s = pa[0] * k0 + pa[1] * k1 + pa[2] * k2
        nb_s = pb[0] * k0 + pb[1] * k1 + pb[2] * k2
        nab_s = pab[0] * k0 + pab[1] * k1 + pab[2] * k2
        k0, k1, k2 = cx * sb_u + eS * sb_m, S * sb_u - ecx * sb_m, -e * sb_w
        mb_s = pa[0] * k0 + pa[1] * k1 + pa[2] * k2
        k0, k1, k2 = cx * scb_u + eS * scb_m, S * scb_u - ecx * scb_m, -e * scb_w
        mcb_s = pa[0] * k0 + pa[1] * k1 + pa[2] * k2
        es4 = e * s4
        A1, A2, B1, B2, C = wa
        vu, vm = c4 * A1 + es4 * A2, c4 * B1 + es4 * B2
        k0, k1, k2 = cx * vu + eS * vm, S * vu - ecx * vm, -e * C
        f_w = pc[0] * k0 + pc[1] * k1 + pc[2] * k2
        mb_w = pwb[0] * k0 + pwb[1] * k1 + pwb[2] * k2
        mcb_w = pcb[0] * k0 + pcb[1] * k1 + pcb[2] * k2
        A1, A2, B1, B2, C = wb
        vu, vm = c4 * A1 + es4 * A2, c4 * B1 + es4 * B2
        nb_w = pc[0] * (cx * vu + eS * vm) + pc[1] * (S * vu - ecx * vm) - pc[2] * e * C
        A1, A2, B1, B2, C = wab
        vu, vm = c4 * A1 + es4 * A2, c4 * B1 + es4 * B2
        nab_w = pc[0] * (cx * vu + eS * vm) + pc[1] * (S * vu - ecx * vm) - pc[2] * e * C
        acs = acos(1.0 if f_s > 1.0 else (-1.0 if f_s < -1.0 else f_s))
        acw = acos(1.0 if f_w > 1.0 else (-1.0 if f_w < -1.0 else f_w))
        return (
            (
                atan2(nb_s, -nab_s),
                (phi_s + acs + pi) % two_pi - pi,
                atan2(mb_s, mcb_s),
            ),
            (
                atan2(-nb_s, nab_s),
                (phi_s - acs + pi) % two_pi - pi,
                atan2(-mb_s, -mcb_s),
            ),
            (
                atan2(nb_w, -nab_w),
                (phi_w + acw + pi) % two_pi - pi,
                atan2(mb_w, mcb_w),
            ),
            (
                atan2(-nb_w, nab_w),
                (phi_w - acw + pi) % two_pi - pi,
                atan2(-mb_w, -mcb_w),
            ),
        )

    def trunk_rule(self, T: list[list[float]]) -> list[float]:
        """The paper's rule "turn the shoulder towards the object" (p ≥ 1 prefix joints).

        The first prefix joint turns so that the shoulder centre (other prefix joints at
        0), seen along its axis, points at the target's wrist centre — Paden–Kahan
        subproblem 1 on the trunk axis — clipped to its limits; the others stay at 0.
        If either point lies on the trunk axis the trunk stays at 0.
        """
        out = [0.0] * self.p
        ax, ay, az = self.prefix_axes[0]
        px, py, pz = self.prefix_points[0]
        sx, sy, sz = self.s_ref
        a0, a1, a2 = sx - px, sy - py, sz - pz
        k = a0 * ax + a1 * ay + a2 * az
        a0, a1, a2 = a0 - k * ax, a1 - k * ay, a2 - k * az
        wx, wy, wz = self.w_tool
        T0, T1, T2 = T[0], T[1], T[2]
        b0 = T0[0] * wx + T0[1] * wy + T0[2] * wz + T0[3] - px
        b1 = T1[0] * wx + T1[1] * wy + T1[2] * wz + T1[3] - py
        b2 = T2[0] * wx + T2[1] * wy + T2[2] * wz + T2[3] - pz
        k = b0 * ax + b1 * ay + b2 * az
        b0, b1, b2 = b0 - k * ax, b1 - k * ay, b2 - k * az
        if math.hypot(a0, a1, a2) > 1e-9 and math.hypot(b0, b1, b2) > 1e-9:
            cr = ax * (a1 * b2 - a2 * b1) + ay * (a2 * b0 - a0 * b2) + az * (a0 * b1 - a1 * b0)
            th = math.atan2(cr, a0 * b0 + a1 * b1 + a2 * b2)
            out[0] = min(max(th, self.lower[0]), self.upper[0])
        return out

    def _group(self, v: Triple, j0: int) -> tuple[Triple, bool]:
        """Shift a joint triple by ±2π into its limits where possible; whether all fit."""
        lo, hi = self.lower, self.upper
        a, b, c = v
        if not self.shift[j0]:
            if (
                lo[j0] <= a <= hi[j0]
                and lo[j0 + 1] <= b <= hi[j0 + 1]
                and (lo[j0 + 2] <= c <= hi[j0 + 2])
            ):
                return v, True
            # Within LIMIT_TOL of a limit (rounding of a configuration at its limit):
            # clamp onto the limit.
            t = LIMIT_TOL
            if (
                lo[j0] - t <= a <= hi[j0] + t
                and lo[j0 + 1] - t <= b <= hi[j0 + 1] + t
                and lo[j0 + 2] - t <= c <= hi[j0 + 2] + t
            ):
                return (
                    min(max(a, lo[j0]), hi[j0]),
                    min(max(b, lo[j0 + 1]), hi[j0 + 1]),
                    min(max(c, lo[j0 + 2]), hi[j0 + 2]),
                ), True
            return v, False
        out = list(v)
        ok = True
        for k in range(3):
            j = j0 + k
            x = out[k]
            if x < lo[j]:
                if x + _TWO_PI <= hi[j]:
                    out[k] = x + _TWO_PI
                elif x >= lo[j] - LIMIT_TOL:
                    out[k] = lo[j]
                else:
                    ok = False
            elif x > hi[j]:
                if x - _TWO_PI >= lo[j]:
                    out[k] = x - _TWO_PI
                elif x <= hi[j] + LIMIT_TOL:
                    out[k] = hi[j]
                else:
                    ok = False
        return (out[0], out[1], out[2]), ok

    def solve(
        self,
        T: list[list[float]],
        alpha: float,
        prefix: list[float],
        within_limits: bool = True,
        near: list[float] | None = None,
    ) -> list[list[float]]:
        """Closed-form IK of one pose: the branches, in branch-index order.

        Joint limits are separable by joint group (shoulder triple, elbow, wrist
        triple), so each group is tested once for the 8 branches.

        Args:
            T: tool pose T_base_tool as nested lists (4×4).
            alpha: arm angle (rad).
            prefix: (p,) prefix angles (rad).
            within_limits: keep only branches inside every joint limit.
            near: if given, return only the branch closest to it (squared joint
                distance over the arm joints; the prefix is fixed). Exact branch and
                bound: the other elbow sign is skipped when its elbow term alone costs
                more than the best branch found.

        Returns:
            Full configurations (prefix + arm, rad); with ``near``, at most one.

        Raises:
            UnreachableError, SingularPoseError: see :func:`check_circle`.
        """
        com = self.common(T, alpha, prefix)
        th4 = com[8]
        p = self.p
        lo4, hi4 = self.lower[p + 3], self.upper[p + 3]
        if near is None:
            groups = []
            for e in (1.0, -1.0):
                t4 = e * th4
                sp, sm, wp, wm = self.elbow(com, e)
                e_ok = lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL
                t4 = min(max(t4, lo4), hi4) if e_ok else t4
                groups.append(
                    (
                        t4,
                        e_ok,
                        (self._group(sp, p), self._group(sm, p)),
                        (self._group(wp, p + 4), self._group(wm, p + 4)),
                    )
                )
            out = []
            for si in range(2):
                for t4, e_ok, shs, wrs in groups:
                    sv, s_ok = shs[si]
                    for wv, w_ok in wrs:
                        if within_limits and not (s_ok and e_ok and w_ok):
                            continue
                        out.append([*prefix, *sv, t4, *wv])
            return out
        n = near
        n4 = n[p + 3]
        best: list[float] | None = None
        best_cost = math.inf
        for e in (1.0, -1.0) if n4 >= 0.0 else (-1.0, 1.0):
            t4 = e * th4
            ce = (t4 - n4) * (t4 - n4)
            if ce >= best_cost or (within_limits and not lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL):
                continue
            if within_limits:
                t4 = min(max(t4, lo4), hi4)
            sp, sm, wp, wm = self.elbow(com, e)
            bs: Triple | None = None
            bc = math.inf
            for v in (sp, sm):
                sv, ok = self._group(v, p)
                if within_limits and not ok:
                    continue
                c = (sv[0] - n[p]) ** 2 + (sv[1] - n[p + 1]) ** 2 + (sv[2] - n[p + 2]) ** 2
                if c < bc:
                    bs, bc = sv, c
            bw: Triple | None = None
            bwc = math.inf
            for v in (wp, wm):
                wv, ok = self._group(v, p + 4)
                if within_limits and not ok:
                    continue
                c = (wv[0] - n[p + 4]) ** 2 + (wv[1] - n[p + 5]) ** 2 + (wv[2] - n[p + 6]) ** 2
                if c < bwc:
                    bw, bwc = wv, c
            if bs is not None and bw is not None and ce + bc + bwc < best_cost:
                best_cost = ce + bc + bwc
                best = [*prefix, *bs, t4, *bw]
        return [] if best is None else [best]


def choose_prefix_batch(arm: SRSArm, T: FloatArray) -> FloatArray:
    """The trunk rule of :func:`choose_prefix` for N poses (N, 4, 4) → (N, p)."""
    N = T.shape[0]
    out = np.zeros((N, arm.n_prefix))
    if arm.n_prefix == 0:
        return out
    ax = arm.prefix_axes[0]
    q1 = arm.prefix_points[0]
    s0 = arm.s_ref - q1
    w = T[:, :3, :3] @ arm.w_tool + T[:, :3, 3] - q1
    a = s0 - (s0 @ ax) * ax
    b = w - (w @ ax)[:, None] * ax
    th = np.arctan2(np.cross(a, b) @ ax, b @ a)
    ok = (np.linalg.norm(a) > 1e-9) & (np.linalg.norm(b, axis=-1) > 1e-9)
    out[:, 0] = np.clip(np.where(ok, th, 0.0), arm.prefix_lower[0], arm.prefix_upper[0])
    return out


# --------------------------------------------------------------------------- Robot paths


@functools.cache
def solver_for(arm: SRSArm) -> ScalarSolver:
    """The :class:`ScalarSolver` of ``arm`` (an arm is hashed by identity), built once: its
    constants cost ~50 numpy calls, more than a solve."""
    return ScalarSolver(arm)


def _prefix_for(
    robot: safetouch.Robot, T: list[list[float]], prefix: ArrayLike | None
) -> list[float]:
    p = robot.n_prefix
    if prefix is None:
        return solver_for(robot.srs).trunk_rule(T) if p else []
    arr = np.asarray(prefix, dtype=float).reshape(-1)
    if arr.shape != (p,) or not np.isfinite(arr).all():
        raise PoseInputError(f"prefix must be {p} finite angles, got {prefix!r}")
    return [float(x) for x in arr]


def ik_reference(
    robot: safetouch.Robot,
    pose: ArrayLike,
    arm_angle: float,
    prefix: ArrayLike | None = None,
    near: ArrayLike | None = None,
    within_limits: bool = True,
) -> FloatArray:
    """``Robot.ik`` by the pure-Python :class:`ScalarSolver` (the old reference path)."""
    solver = solver_for(robot.srs)
    Tl = pose_list(pose)
    alpha = float(arm_angle)
    if not math.isfinite(alpha):
        raise PoseInputError(f"arm_angle must be finite, got {arm_angle!r}")
    if near is None:
        pre = _prefix_for(robot, Tl, prefix)
        sols = solver.solve(Tl, alpha, pre, within_limits=within_limits)
        return np.array(sols).reshape(len(sols), robot.dof)
    nl = kin.check_q(near, robot.dof, "near").tolist()
    pre = nl[: robot.n_prefix] if prefix is None else _prefix_for(robot, Tl, prefix)
    sols = solver.solve(Tl, alpha, pre, within_limits=within_limits, near=nl)
    if not sols:
        raise NoSolutionError(
            f"no IK branch at arm angle {alpha:.6g} rad is within the joint limits"
        )
    return np.array(sols[0])


def ik_batch_reference(
    robot: safetouch.Robot, poses: ArrayLike, arm_angles: ArrayLike, prefix: ArrayLike | None = None
) -> BatchSolution:
    """``Robot.ik_batch`` by the numpy :func:`solve_batch`."""
    T = check_pose(poses, batch=True)
    a = np.broadcast_to(np.asarray(arm_angles, dtype=float), (T.shape[0],))
    if not np.isfinite(a).all():
        raise PoseInputError("arm_angles has a non-finite value")
    if prefix is None:
        prefix = choose_prefix_batch(robot.srs, T)
    return solve_batch(robot.srs, T, a, prefix)


def circle_of(robot: safetouch.Robot, pose: ArrayLike, prefix: ArrayLike | None = None) -> Circle:
    """``Robot.redundancy_circle`` by the numpy :func:`circle`."""
    T = check_pose(pose)
    pre = np.array(_prefix_for(robot, T.tolist(), prefix)).reshape(1, robot.n_prefix)
    return circle(robot.srs, T[None], pre)
