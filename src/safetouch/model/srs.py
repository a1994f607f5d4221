"""Closed-form inverse kinematics of the 7-DoF SRS arm on the redundancy circle.

Paper §2.3.3, eqs. (2)–(5), with the arm-angle parametrisation of Shimizu et al.
(IEEE T-RO 24(5), 2008). The arm sits behind ``n_prefix`` prefix joints (CORA's trunk);
for fixed prefix angles the target is moved into the frame of the arm (the paper's
T_sh^S) and solved there. Everything is written for general joint axes: any signs, any
directions, as long as the shoulder and wrist are spherical (checked by the loader) and
their consecutive axes are perpendicular (checked here).

**Geometry** (base frame). Shoulder centre s (moved by the prefix only), wrist centre
w = T_base_tool · w_tool (fixed by the pose), q_w = w − s, d = |q_w|, upper arm l_u,
forearm l_f. The elbow lies on the redundancy circle with centre
``q_m = (l_u² − l_f² + d²) / (2d²) · q_w`` (eq. 3) and radius
``r = sqrt(l_u² − ((l_u² − l_f² + d²)/(2d))²)`` (eq. 4).

**Arm angle α** (see ``docs/arm-angle.md``). With u = q_w/d, the reference direction
n₀ is the base-frame downward vertical (−z) projected onto the plane ⟂ u; if q_w is
within 1e-6 rad of vertical, the base +x axis projected instead (the one singular
direction of the convention). The elbow is ``q_u = s + q_m + r(cos α n₀ + sin α b₀)``,
``b₀ = n₀ × u`` (eq. 5): α = 0 puts the elbow below the shoulder–wrist axis in the
vertical plane through it, and α grows counter-clockwise as seen from the shoulder
looking towards the wrist (a right-handed rotation about k = −u).

**Joint angles.** All arm configurations at one pose and elbow sign are the α = 0 one
with the upper arm turned about k: the shoulder rotation is
``R_S(α) = R_Pᵀ Rot(k, α) G₀ = A sin α + B cos α + C`` (Shimizu's A_s, B_s, C_s) and
the wrist rotation ``R_W(α) = R₄ᵀ G₀ᵀ Rot(k, −α) R_T R_0ᵀ``. Each spherical joint with
axes (a, b, c), a ⟂ b ⟂ c, is decomposed as Rot(a, θa) Rot(b, θb) Rot(c, θc):

* ``cos(θb − φ) = aᵀ R c`` with φ = atan2(a·(b×c), a·c) — Shimizu's cosine type;
* ``θa = atan2(σ b·Rc, −σ (a×b)·Rc)``, ``θc = atan2(σ b·Rᵀa, σ (c×b)·Rᵀa)`` — tangent
  type, σ = sign sin(θb − φ), the branch.

Every dot product above is ``x·Rot(k, α)v = p sin α + q cos α + c`` — the coefficient
triples are what :mod:`safetouch.model.arm_angles` turns into exact intervals.

**Branches.** Index ``4·[σ_shoulder < 0] + 2·[elbow < 0] + [σ_wrist < 0]``: 8 branches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safetouch.errors import (
    PoseInputError,
    RobotDescriptionError,
    SingularPoseError,
    UnreachableError,
)
from safetouch.model.description import RobotDescription
from safetouch.model.lie import FloatArray

BoolArray = NDArray[np.bool_]
Kernels = Any
"""The compiled-kernel module :mod:`safetouch.model.srs_kernels` (imported lazily)."""
F64 = np.dtype(np.float64)
NO_ARRAY: FloatArray = np.zeros(0)
"""An empty float64 array: "no prefix" / "no near" for the compiled kernels (left
writeable: numba compiles read-only arrays as a separate type)."""

_DOWN = np.array([0.0, 0.0, -1.0])
_FALLBACK = np.array([1.0, 0.0, 0.0])
VERTICAL_TOL = 1e-6
"""Sine of the angle between q_w and the vertical below which the fallback is used."""
SINGULAR_TOL = 1e-9
"""Shoulder–wrist distance d (m) below which a pose is singular."""
RADIUS_TOL = 1e-7
"""Redundancy-circle radius r (m) below which the elbow counts as straight (singular):
rounding alone leaves r ~ 1e-8 m at a straight arm."""
LIMIT_TOL = 1e-10
"""Angles this close (rad) outside a limit count as on it and are clamped onto it."""
_TWO_PI = 2.0 * math.pi
Triple = tuple[float, float, float]

# Branch signs in index order: (shoulder σ, elbow ε, wrist σ).
BRANCH_SIGNS: FloatArray = np.array(
    [[1 - 2 * ((b >> 2) & 1), 1 - 2 * ((b >> 1) & 1), 1 - 2 * (b & 1)] for b in range(8)],
    dtype=float,
)
BRANCH_SIGNS.flags.writeable = False


def branch_index(shoulder: int, elbow: int, wrist: int) -> int:
    """Branch index from the signs (+1/−1) of shoulder, elbow and wrist."""
    return 4 * (shoulder < 0) + 2 * (elbow < 0) + (wrist < 0)


def _unit(v: FloatArray) -> FloatArray:
    out: FloatArray = v / np.linalg.norm(v)
    return out


@dataclass(frozen=True, eq=False)
class SRSArm:
    """Constants of an SRS arm for the closed-form IK, precomputed from a description.

    Vectors are in the arm frame at the reference configuration (the base frame with
    all prefix joints at zero).

    Attributes:
        n_prefix: number of prefix joints p.
        prefix_X: (p, 3, 16) ``[I, ξ̂, ξ̂²]`` of the prefix joints.
        prefix_axes, prefix_points: (p, 3) prefix joint axes and support points.
        prefix_lower, prefix_upper: (p,) prefix limits (rad).
        s_ref, e_ref, w_ref: (3,) shoulder centre, elbow point, wrist centre (m).
        l_u, l_f: upper-arm and forearm length (m).
        w_tool: (3,) wrist centre in tool coordinates (m).
        R0: (3, 3) tool rotation at the reference configuration.
        u_ref: (3,) unit shoulder → wrist at the reference configuration.
        m_ref: (3,) ω₄ × u_ref.
        w4: (3,) elbow axis ω₄.
        sh, wr: (5, 3) rows a, b, c, a×b, c×b of the shoulder and wrist axes.
        phi: (2,) φ offsets of the shoulder and wrist middle joints (rad).
        hand_tool: (3,) hand direction in tool coordinates: the last wrist axis, signed
            to point along the forearm (elbow → wrist) at the reference configuration.
        lower, upper: (7,) arm joint limits (rad).
    """

    n_prefix: int
    prefix_X: FloatArray
    prefix_axes: FloatArray
    prefix_points: FloatArray
    prefix_lower: FloatArray
    prefix_upper: FloatArray
    s_ref: FloatArray
    e_ref: FloatArray
    w_ref: FloatArray
    l_u: float
    l_f: float
    w_tool: FloatArray
    R0: FloatArray
    u_ref: FloatArray
    m_ref: FloatArray
    w4: FloatArray
    sh: FloatArray
    wr: FloatArray
    phi: FloatArray
    hand_tool: FloatArray
    lower: FloatArray
    upper: FloatArray

    @classmethod
    def from_description(cls, desc: RobotDescription, prefix_X: FloatArray) -> SRSArm:
        """Precompute the constants; ``prefix_X`` is ``Chain.X[:n_prefix]``.

        Raises:
            RobotDescriptionError: consecutive shoulder or wrist axes not perpendicular.
        """
        p = desc.n_prefix
        arm = desc.joints[p:]
        rows = []
        for name, js in (("shoulder", arm[0:3]), ("wrist", arm[4:7])):
            a, b, c = (np.array(j.axis) for j in js)
            for x, y in ((a, b), (b, c)):
                if abs(float(x @ y)) > 1e-9:
                    raise RobotDescriptionError(
                        desc.source,
                        "arm.srs",
                        f"the closed-form IK needs consecutive {name} axes perpendicular "
                        f"(got cos = {float(x @ y):.3g})",
                    )
            rows.append(np.array([a, b, c, np.cross(a, b), np.cross(c, b)]))
        sh, wr = rows
        phi = np.array(
            [math.atan2(float(r[0] @ np.cross(r[1], r[2])), float(r[0] @ r[2])) for r in rows]
        )
        T0 = np.asarray(desc.T_base_tool_ref)
        R0 = T0[:3, :3]
        s_ref = np.array(desc.shoulder_ref)
        e_ref = np.array(desc.elbow_ref)
        w_ref = np.array(desc.wrist_ref)
        u_ref = _unit(w_ref - s_ref)
        w4 = np.array(arm[3].axis)
        hand_base = np.array(arm[6].axis)
        if float(hand_base @ u_ref) < 0.0:
            hand_base = -hand_base
        out = cls(
            n_prefix=p,
            prefix_X=np.array(prefix_X, dtype=float),
            prefix_axes=np.array([j.axis for j in desc.joints[:p]]).reshape(p, 3),
            prefix_points=np.array([j.point for j in desc.joints[:p]]).reshape(p, 3),
            prefix_lower=np.array([j.lower for j in desc.joints[:p]]),
            prefix_upper=np.array([j.upper for j in desc.joints[:p]]),
            s_ref=s_ref,
            e_ref=e_ref,
            w_ref=w_ref,
            l_u=float(np.linalg.norm(e_ref - s_ref)),
            l_f=float(np.linalg.norm(w_ref - e_ref)),
            w_tool=R0.T @ (w_ref - T0[:3, 3]),
            R0=R0.copy(),
            u_ref=u_ref,
            m_ref=np.cross(w4, u_ref),
            w4=w4,
            sh=sh,
            wr=wr,
            phi=phi,
            hand_tool=R0.T @ hand_base,
            lower=np.array([j.lower for j in arm]),
            upper=np.array([j.upper for j in arm]),
        )
        for v in vars(out).values():
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
        return out

    @property
    def dof(self) -> int:
        """Number of joints, prefix + 7."""
        return self.n_prefix + 7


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


# --------------------------------------------------------------------------- geometry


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


def reference_frame(q_w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit axis and arm-angle reference directions for shoulder → wrist vectors.

    Args:
        q_w: (N, 3) shoulder → wrist vectors, base frame (non-zero).

    Returns:
        u (N, 3) unit shoulder → wrist; n₀ (N, 3) the α = 0 direction (downward vertical
        projected ⟂ u, or +x projected within 1e-6 rad of vertical); b₀ = n₀ × u, the
        α = π/2 direction.
    """
    u = q_w / np.linalg.norm(q_w, axis=-1, keepdims=True)
    n = _DOWN - (u @ _DOWN)[:, None] * u
    nn = np.linalg.norm(n, axis=-1)
    vertical = nn < VERTICAL_TOL
    if vertical.any():
        f = _FALLBACK - (u[vertical] @ _FALLBACK)[:, None] * u[vertical]
        n[vertical] = f
        nn[vertical] = np.linalg.norm(f, axis=-1)
    n /= nn[:, None]
    return u, n, np.cross(n, u)


@dataclass(frozen=True, eq=False)
class Circle:
    """The redundancy circle of N poses (eqs. 3–4), base frame.

    Attributes:
        s: (N, 3) shoulder centre (m).
        w: (N, 3) wrist centre (m).
        d: (N,) shoulder–wrist distance |q_w| (m).
        u, n0, b0: (N, 3) axis and α = 0, α = π/2 directions.
        centre: (N, 3) circle centre s + q_m (m).
        h: (N,) |q_m|, shoulder to circle centre along u (m).
        r: (N,) circle radius (m).
        cos_elbow: (N,) cosine of the elbow joint angle.
        reach: (N,) signed distance outside the reachable shell (m), ≤ 0 if reachable.
        R_P: (N, 3, 3) rotation of the prefix.
        R_T: (N, 3, 3) tool rotation.
        T: (N, 4, 4) the poses.
    """

    s: FloatArray
    w: FloatArray
    d: FloatArray
    u: FloatArray
    n0: FloatArray
    b0: FloatArray
    centre: FloatArray
    h: FloatArray
    r: FloatArray
    cos_elbow: FloatArray
    reach: FloatArray
    R_P: FloatArray
    R_T: FloatArray
    T: FloatArray

    def elbow(self, alpha: FloatArray) -> FloatArray:
        """Elbow on the circle at α (eq. 5): α (N,) or (N, M) → (N, 3) or (N, M, 3) (m)."""
        a = np.asarray(alpha, dtype=float)
        if a.ndim == 1:
            return self.centre + self.r[:, None] * (
                np.cos(a)[:, None] * self.n0 + np.sin(a)[:, None] * self.b0
            )
        c = self.centre[:, None, :]
        rr = self.r[:, None, None]
        return c + rr * (
            np.cos(a)[..., None] * self.n0[:, None, :] + np.sin(a)[..., None] * self.b0[:, None, :]
        )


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


def arm_angle_of_points(points: FloatArray) -> FloatArray:
    """Arm angle α of shoulder/elbow/wrist points (..., 3, 3) → (...) in (−π, π] (rad)."""
    P = points.reshape(-1, 3, 3)
    s, e, w = P[:, 0], P[:, 1], P[:, 2]
    _, n0, b0 = reference_frame(w - s)
    rho = e - s
    out: FloatArray = np.arctan2(np.sum(rho * b0, axis=-1), np.sum(rho * n0, axis=-1))
    return out.reshape(points.shape[:-2])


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


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """All 8 branches of the IK of N poses.

    Attributes:
        q: (N, 8, n) full configurations (prefix + arm, rad); zeros where not ``reachable``.
        reachable: (N,) pose reachable and not singular.
        within_limits: (N, 8) reachable and every joint inside its limits.
    """

    q: FloatArray
    reachable: BoolArray
    within_limits: BoolArray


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


# --------------------------------------------------------------------------- eq. (2)


def _rot(axis: FloatArray, angle: float) -> FloatArray:
    k = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out: FloatArray = np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)
    return out


def pose_from_approach(
    position: ArrayLike,
    elevation: float,
    azimuth: float,
    roll: float = 0.0,
    hand_axis: ArrayLike = (0.0, 1.0, 0.0),
) -> FloatArray:
    """Tool pose from a hand position and direction — the paper's 5-DoF form, eq. (2).

    The hand vector points along ``q_h ∝ R_z(azimuth) R_x(elevation) ê_y``:
    ``(−sin φ cos θ, cos φ cos θ, sin θ)`` — azimuth φ counter-clockwise about the base
    z axis from +y, elevation θ above the horizontal plane. (The paper prints
    ``R_y(θ_h) ê_y``, which leaves ê_y unchanged; the rotation about x is the evident
    intent.) ``roll`` turns the hand about its own axis, the sixth degree of freedom.

    Args:
        position: (3,) tool point in the base frame (m).
        elevation: θ_h (rad).
        azimuth: φ_h (rad).
        roll: rotation about the hand axis (rad).
        hand_axis: (3,) the hand direction in tool coordinates: (0, 1, 0) for CORA,
            (0, 0, 1) for the iiwa flange.

    Returns:
        (4, 4) T_base_tool.

    Raises:
        PoseInputError: non-finite input or a zero hand axis.
    """
    p = np.asarray(position, dtype=float)
    h = np.asarray(hand_axis, dtype=float)
    vals = [elevation, azimuth, roll]
    if p.shape != (3,) or h.shape != (3,) or not (np.isfinite(p).all() and np.isfinite(h).all()):
        raise PoseInputError("position and hand_axis must be finite 3-vectors")
    if not all(math.isfinite(float(v)) for v in vals):
        raise PoseInputError(f"angles must be finite, got {vals}")
    nh = float(np.linalg.norm(h))
    if nh < 1e-12:
        raise PoseInputError("hand_axis must be non-zero")
    h = h / nh
    ey = np.array([0.0, 1.0, 0.0])
    # A: tool hand axis → ê_y by the minimal rotation (half-turn about x if opposite).
    c = float(h @ ey)
    ax = np.cross(h, ey)
    if np.linalg.norm(ax) < 1e-12:
        A = np.eye(3) if c > 0 else _rot(np.array([1.0, 0.0, 0.0]), math.pi)
    else:
        A = _rot(ax / np.linalg.norm(ax), math.atan2(float(np.linalg.norm(ax)), c))
    R = (
        _rot(np.array([0.0, 0.0, 1.0]), float(azimuth))
        @ _rot(np.array([1.0, 0.0, 0.0]), float(elevation))
        @ _rot(ey, float(roll))
        @ A
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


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
