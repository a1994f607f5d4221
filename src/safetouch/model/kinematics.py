"""Forward kinematics by the product of exponentials (paper eq. 1; Murray et al. 1994).

``g_st(θ) = exp(ξ̂₁θ₁) ··· exp(ξ̂ₙθₙ) g_st(0)`` with revolute twists ξᵢ = (−ωᵢ × qᵢ, ωᵢ).

For a revolute joint with unit axis, ξ̂³ = −ξ̂, so each exponential is the closed form
``exp(ξ̂θ) = I + sinθ ξ̂ + (1 − cosθ) ξ̂²`` (Rodrigues in se(3)); :class:`Chain`
precomputes ξ̂ and ξ̂² once, and a call costs two trigonometric evaluations, three
array operations and the products. Every function takes ``q`` of shape ``(n,)`` or
``(..., n)`` (rad) and returns arrays with the same leading shape.

The frame of link i (moved by joint i) is the base frame translated to the joint's
support point at the reference configuration, ``M_i = [[I, q_i], [0, 1]]``, so
``T_base_link_i(θ) = exp(ξ̂₁θ₁) ··· exp(ξ̂ᵢθᵢ) M_i``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from safetouch.errors import JointInputError
from safetouch.model.description import RobotDescription
from safetouch.model.lie import FloatArray, hat_se3, revolute_twist

_I4 = np.eye(4)


@dataclass(frozen=True, eq=False)
class Chain:
    """Precomputed product-of-exponentials data of a serial chain.

    Attributes:
        twists: (n, 6) joint twists ξᵢ = (vᵢ, ωᵢ) in the base frame.
        X: (n, 3, 16) rows [I, ξ̂ᵢ, ξ̂ᵢ²] flattened, so exp(ξ̂ᵢθ) = [1, sinθ, 1 − cosθ] Xᵢ.
        X_tool: (n, 3, 16) the same with g_st(0) folded into the last joint, Xₙ g_st(0).
        M_links: (n, 4, 4) link frames at the reference configuration.
        M_tool: (4, 4) tool frame at the reference configuration, g_st(0).
        points_ref: (3, 4) homogeneous shoulder centre, elbow and wrist centre at the
            reference configuration (base frame).
        point_joint: (3,) number of joints that move each of those points (the
            shoulder centre moves with the prefix only, the elbow with the shoulder
            too, the wrist centre with the elbow too).
    """

    twists: FloatArray
    X: FloatArray
    X_tool: FloatArray
    M_links: FloatArray
    M_tool: FloatArray
    points_ref: FloatArray
    point_joint: tuple[int, int, int]

    @property
    def dof(self) -> int:
        """Number of joints n."""
        return int(self.twists.shape[0])

    @classmethod
    def from_description(cls, desc: RobotDescription) -> Chain:
        """Build the chain of a validated robot description."""
        axes = np.array([j.axis for j in desc.joints])
        points = np.array([j.point for j in desc.joints])
        twists = revolute_twist(axes, points)
        X1 = hat_se3(twists)
        n = len(desc.joints)
        X4 = np.stack([np.broadcast_to(_I4, X1.shape), X1, X1 @ X1], axis=1)  # (n, 3, 4, 4)
        X_tool = X4.copy()
        X_tool[-1] = X4[-1] @ np.asarray(desc.T_base_tool_ref)
        M_links = np.array([lk.T_base_link_ref for lk in desc.links])
        pts = np.ones((3, 4))
        pts[0, :3] = desc.shoulder_ref
        pts[1, :3] = desc.elbow_ref
        pts[2, :3] = desc.wrist_ref
        p = desc.n_prefix
        arrays = [
            twists,
            X4.reshape(n, 3, 16),
            X_tool.reshape(n, 3, 16),
            M_links,
            np.array(desc.T_base_tool_ref),
            pts,
        ]
        for a in arrays:
            a.flags.writeable = False
        tw, X, Xt, M, Mt, pr = arrays
        return cls(tw, X, Xt, M, Mt, pr, point_joint=(p, p + 3, p + 4))


def check_q(q: ArrayLike, dof: int, name: str = "q") -> FloatArray:
    """Validate a joint configuration: float array of shape (..., dof), all finite.

    Raises:
        JointInputError: wrong trailing dimension, a non-numeric value, NaN or inf.
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as e:
        raise JointInputError(f"{name} must be numeric: {e}") from e
    if arr.ndim == 0 or arr.shape[-1] != dof:
        raise JointInputError(f"{name} must have shape ({dof},) or (..., {dof}), got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise JointInputError(
            f"{name} has a non-finite value at index {bad}: {arr[bad]} (NaN/inf not allowed)"
        )
    return arr


def _exponentials(q: FloatArray, X: FloatArray) -> FloatArray:
    """Joint exponentials in joint-major layout: q (..., n) → (n, N, 4, 4), N = prod(...).

    ``exp(ξ̂θ) = [1, sinθ, 1 − cosθ] · [I, ξ̂, ξ̂²]``: one small GEMM per joint, so the
    batch dimension stays contiguous for the products that follow.
    """
    n = X.shape[0]
    if q.ndim == 1:
        C = np.empty((n, 1, 3))
        C[:, 0, 0] = 1.0
        C[:, 0, 1] = np.sin(q)
        C[:, 0, 2] = 1.0 - np.cos(q)
        return (C @ X).reshape(n, 1, 4, 4)
    qt = q.reshape(-1, n).T
    N = qt.shape[1]
    C = np.empty((n, N, 3))
    C[..., 0] = 1.0
    np.sin(qt, out=C[..., 1])
    np.cos(qt, out=C[..., 2])
    np.subtract(1.0, C[..., 2], out=C[..., 2])
    return (C @ X).reshape(n, N, 4, 4)


def exponentials(chain: Chain, q: FloatArray) -> FloatArray:
    """Joint exponentials exp(ξ̂ᵢθᵢ): (..., n) → (..., n, 4, 4). ``q`` is not validated."""
    E = _exponentials(q, chain.X)
    return np.moveaxis(E, 0, -3).reshape(*q.shape[:-1], chain.dof, 4, 4)


def _product(E: FloatArray) -> FloatArray:
    """E_1 ··· E_n over the leading axis by a pairwise tree: (n, N, 4, 4) → (N, 4, 4).

    Same number of 4×4 products as a left-to-right loop, in ⌈log₂ n⌉ numpy calls.
    """
    while E.shape[0] > 1:
        n = E.shape[0]
        half = E[0 : n - 1 : 2] @ E[1:n:2]
        E = half if n % 2 == 0 else np.concatenate([half, E[n - 1 :]], axis=0)
    return E[0]


def _prefix_products(E: FloatArray) -> FloatArray:
    """Cumulative products P_i = E_1 ··· E_i over the leading axis: (n, N, 4, 4)."""
    n = E.shape[0]
    if E.shape[1] == 1:
        # One configuration: Hillis–Steele scan, ⌈log₂ n⌉ batched products.
        P = E
        d = 1
        while d < n:
            P = np.concatenate([P[:d], P[:-d] @ P[d:]], axis=0)
            d *= 2
        return P
    P = np.empty_like(E)
    P[0] = E[0]
    for i in range(1, n):
        np.matmul(P[i - 1], E[i], out=P[i])
    return P


def _leading(P: FloatArray, q: FloatArray) -> FloatArray:
    """(n, N, 4, 4) joint-major → (..., n, 4, 4) with q's leading shape."""
    return np.moveaxis(P, 0, -3).reshape(*q.shape[:-1], P.shape[0], 4, 4)


def fk(chain: Chain, q: FloatArray) -> FloatArray:
    """Tool pose T_base_tool(θ), paper eq. (1): (..., n) → (..., 4, 4).

    g_st(0) is folded into the last joint's exponential (``chain.X_tool``).
    """
    return _product(_exponentials(q, chain.X_tool)).reshape(*q.shape[:-1], 4, 4)


def joint_frames(chain: Chain, q: FloatArray) -> FloatArray:
    """Frames of every link, T_base_link_i(θ): (..., n) → (..., n, 4, 4)."""
    P = _prefix_products(_exponentials(q, chain.X))
    # M_i is a pure translation: P_i M_i only shifts the position column.
    out = P.copy()
    out[..., :3, 3] += (P[..., :3, :3] @ chain.M_links[:, None, :3, 3:4])[..., 0]
    return _leading(out, q)


def _adjoint_apply(P: FloatArray, xi: FloatArray) -> FloatArray:
    """Ad_P ξ for transforms P (..., 4, 4) and twists ξ (..., 6) → (..., 6)."""
    R = P[..., :3, :3]
    p = P[..., :3, 3]
    w = (R @ xi[..., 3:, None])[..., 0]
    v = (R @ xi[..., :3, None])[..., 0] + np.cross(p, w)
    return np.concatenate([v, w], axis=-1)


def jacobian_space(chain: Chain, q: FloatArray) -> FloatArray:
    """Space Jacobian J^s(θ): columns ξ'ᵢ = Ad(e^{ξ̂₁θ₁}···e^{ξ̂ᵢ₋₁θᵢ₋₁}) ξᵢ.

    The spatial velocity (v_s, ω_s) = J^s θ̇ is the base-frame twist: ω_s the angular
    velocity, v_s the velocity of the (imaginary) body point at the base origin.

    Returns:
        (..., 6, n), rows (v, ω).
    """
    P = _leading(_prefix_products(_exponentials(q, chain.X)), q)
    return jacobian_space_from_prefix(chain, P)


def jacobian_body(chain: Chain, q: FloatArray) -> FloatArray:
    """Body Jacobian J^b(θ) = Ad(g_st(θ)⁻¹) J^s(θ): tool-frame twist (v_b, ω_b) = J^b θ̇.

    Returns:
        (..., 6, n), rows (v, ω) in the tool frame; v_b is the tool origin's velocity.
    """
    P = _leading(_prefix_products(_exponentials(q, chain.X)), q)
    T = P[..., -1, :, :] @ chain.M_tool
    Js = jacobian_space_from_prefix(chain, P)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    p = T[..., :3, 3]
    v = Js[..., :3, :]
    w = Js[..., 3:, :]
    # Ad(T⁻¹) = [[Rᵀ, −Rᵀ p̂], [0, Rᵀ]]:  v_b = Rᵀ (v − p × ω),  ω_b = Rᵀ ω
    v_minus = v - np.cross(p[..., None, :], np.swapaxes(w, -1, -2)).swapaxes(-1, -2)
    return np.concatenate([Rt @ v_minus, Rt @ w], axis=-2)


def jacobian_space_from_prefix(chain: Chain, P: FloatArray) -> FloatArray:
    """Space Jacobian from already computed prefix products P (..., n, 4, 4)."""
    Pprev = np.empty_like(P)
    Pprev[..., 0, :, :] = _I4
    Pprev[..., 1:, :, :] = P[..., :-1, :, :]
    return np.swapaxes(_adjoint_apply(Pprev, chain.twists), -1, -2)


def arm_points(chain: Chain, q: FloatArray) -> FloatArray:
    """Shoulder centre, elbow and wrist centre in the base frame.

    A point on joint k's axis is fixed by joint k, so each point moves with the joints
    before it: the shoulder centre with the prefix, the elbow with the shoulder too and
    the wrist centre with the elbow too.

    Returns:
        (..., 3, 3): index −2 is (shoulder, elbow, wrist), index −1 is (x, y, z) in m.
    """
    P = _leading(_prefix_products(_exponentials(q, chain.X)), q)
    out = np.empty((*q.shape[:-1], 3, 3))
    for k, nj in enumerate(chain.point_joint):
        p = chain.points_ref[k]
        if nj == 0:
            out[..., k, :] = p[:3]
        else:
            out[..., k, :] = P[..., nj - 1, :3, :] @ p
    return out
