"""Forward kinematics by the product of exponentials (paper eq. 1; Murray et al. 1994).

``g_st(θ) = exp(ξ̂₁θ₁) ··· exp(ξ̂ₙθₙ) g_st(0)`` with revolute twists ξᵢ = (−ωᵢ × qᵢ, ωᵢ).

Two evaluation schemes give the same product (tests check them against each other
and against pinocchio):

* **One configuration** (the control cycle): the axis-frame product below as compiled
  scalar loops (:mod:`safetouch.model.kinematics_kernels`, numba), about 1 µs.
* **A few configurations**: for a unit axis ξ̂³ = −ξ̂, so
  ``exp(ξ̂θ) = I + sinθ ξ̂ + (1 − cosθ) ξ̂²`` (Rodrigues in se(3)); :class:`Chain`
  precomputes ``[I, ξ̂, ξ̂²]`` and the exponentials of all joints come from one small
  matrix product; the chain product is a pairwise tree (⌈log₂ n⌉ numpy calls).
* **Many configurations** (batches; the tool pose in a compiled kernel, link frames in
  numpy): with Bᵢ a constant frame whose z axis is joint i's
  axis through qᵢ, ``exp(ξ̂ᵢθ) = Bᵢ Rz(θ) Bᵢ⁻¹``, so
  ``g_st(θ) = B₁ Rz(θ₁) (B₁⁻¹B₂) Rz(θ₂) ··· Rz(θₙ) (Bₙ⁻¹ g_st(0))``: each joint costs one
  BLAS product with a constant 4×4 matrix over the whole batch plus a plane rotation
  of two columns. sin and cos come from one vectorised ``tan(θ/2)``.

Every function takes ``q`` of shape ``(n,)`` or ``(..., n)`` (rad) and returns arrays
with the same leading shape. The frame of link i (moved by joint i) is the base frame
translated to the joint's support point at the reference configuration,
``M_i = [[I, q_i], [0, 1]]``, so ``T_base_link_i(θ) = exp(ξ̂₁θ₁) ··· exp(ξ̂ᵢθᵢ) M_i``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safetouch import jit
from safetouch.errors import JointInputError
from safetouch.model.description import RobotDescription
from safetouch.model.lie import FloatArray, cross, hat_se3, inverse, revolute_twist

_I4 = np.eye(4)
#: Batches at least this large use the axis-frame scheme.
BATCH_THRESHOLD = 32


def _axis_frame(axis: FloatArray, point: FloatArray) -> FloatArray:
    """A rigid frame with origin ``point`` and z axis ``axis`` (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    B = np.eye(4)
    B[:3, 0], B[:3, 1], B[:3, 2], B[:3, 3] = x, np.cross(z, x), z, point
    return B


@dataclass(frozen=True, eq=False)
class Chain:
    """Precomputed product-of-exponentials data of a serial chain.

    Attributes:
        axes: (n, 3) unit joint axes ωᵢ, base frame, reference configuration.
        twists: (n, 6) joint twists ξᵢ = (vᵢ, ωᵢ).
        X: (n, 3, 16) rows [I, ξ̂ᵢ, ξ̂ᵢ²] flattened: exp(ξ̂ᵢθ) = [1, sinθ, 1 − cosθ] Xᵢ.
        X_tool: (n, 3, 16) the same with g_st(0) folded into the last joint.
        M_links: (n, 4, 4) link frames at the reference configuration.
        M_tool: (4, 4) tool frame at the reference configuration, g_st(0).
        B_first: (4, 4) axis frame B₁ of the first joint.
        C_next_T: (n − 1, 4, 4) (Bᵢ⁻¹ Bᵢ₊₁)ᵀ.
        C_tool_T: (4, 4) (Bₙ⁻¹ g_st(0))ᵀ.
        C_link_T: (n, 4, 4) (Bᵢ⁻¹ Mᵢ)ᵀ.
        points_ref: (3, 4) homogeneous shoulder centre, elbow and wrist centre at the
            reference configuration (base frame).
        point_joint: number of joints that move each of those points (the shoulder
            centre moves with the prefix only, the elbow with the shoulder too, the
            wrist centre with the elbow too).
        point_frame: (3,) index of the link frame that carries each point (0 for a point
            no joint moves; see ``point_joint``).
        points_local: (3, 3) each point in the coordinates of that link frame (m).
    """

    axes: FloatArray
    twists: FloatArray
    X: FloatArray
    X_tool: FloatArray
    M_links: FloatArray
    M_tool: FloatArray
    B_first: FloatArray
    C_next_T: FloatArray
    C_tool_T: FloatArray
    C_link_T: FloatArray
    points_ref: FloatArray
    point_joint: tuple[int, int, int]
    point_frame: NDArray[np.intp]
    points_local: FloatArray

    @property
    def dof(self) -> int:
        """Number of joints n."""
        return int(self.twists.shape[0])

    @classmethod
    def from_description(cls, desc: RobotDescription) -> Chain:
        """Build the chain of a validated robot description."""
        axes = np.array([j.axis for j in desc.joints])
        points = np.array([j.point for j in desc.joints])
        n = len(desc.joints)
        twists = revolute_twist(axes, points)
        X1 = hat_se3(twists)
        X4 = np.stack([np.broadcast_to(_I4, X1.shape), X1, X1 @ X1], axis=1)  # (n, 3, 4, 4)
        M_tool = np.array(desc.T_base_tool_ref)
        X_tool = X4.copy()
        X_tool[-1] = X4[-1] @ M_tool
        M_links = np.array([lk.T_base_link_ref for lk in desc.links])
        B = [_axis_frame(a, p) for a, p in zip(axes, points, strict=True)]
        B_inv = [inverse(b) for b in B]
        C_next_T = np.array([(B_inv[i] @ B[i + 1]).T for i in range(n - 1)]).reshape(-1, 4, 4)
        C_link_T = np.array([(B_inv[i] @ M_links[i]).T for i in range(n)])
        pts = np.ones((3, 4))
        pts[0, :3] = desc.shoulder_ref
        pts[1, :3] = desc.elbow_ref
        pts[2, :3] = desc.wrist_ref
        p = desc.n_prefix
        point_joint = (p, p + 3, p + 4)
        point_frame = np.maximum(np.array(point_joint, dtype=np.intp) - 1, 0)
        chain = cls(
            axes=axes,
            twists=twists,
            X=X4.reshape(n, 3, 16),
            X_tool=X_tool.reshape(n, 3, 16),
            M_links=M_links,
            M_tool=M_tool,
            B_first=B[0],
            C_next_T=np.ascontiguousarray(C_next_T),
            C_tool_T=np.ascontiguousarray((B_inv[-1] @ M_tool).T),
            C_link_T=np.ascontiguousarray(C_link_T),
            points_ref=pts,
            point_joint=point_joint,
            point_frame=point_frame,
            points_local=pts[:, :3] - M_links[point_frame, :3, 3],
        )
        for v in vars(chain).values():
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
        return chain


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


# --- few configurations: se(3) Rodrigues + tree products ---------------------------------


def _exponentials(q: FloatArray, X: FloatArray) -> FloatArray:
    """Joint exponentials in joint-major layout: q (..., n) → (n, N, 4, 4), N = prod(...)."""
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


def _tree_product(E: FloatArray) -> FloatArray:
    """E_1 ··· E_n over the leading axis by a pairwise tree: (n, N, 4, 4) → (N, 4, 4)."""
    while E.shape[0] > 1:
        n = E.shape[0]
        half = E[0 : n - 1 : 2] @ E[1:n:2]
        E = half if n % 2 == 0 else np.concatenate([half, E[n - 1 :]], axis=0)
    return E[0]


def _prefix_products(E: FloatArray) -> FloatArray:
    """Cumulative products P_i = E_1 ··· E_i over the leading axis: (n, N, 4, 4)."""
    n = E.shape[0]
    if E.shape[1] == 1:
        # Hillis–Steele scan: ⌈log₂ n⌉ batched products.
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


# --- many configurations: axis frames + BLAS ---------------------------------------------


def _sincos(q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """sin q and cos q from t = tan(q/2) (one vectorised transcendental instead of two)."""
    t = np.tan(q * 0.5)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return 2.0 * t * inv, (1.0 - t2) * inv


def _rotate_z(P: FloatArray, s: FloatArray, c: FloatArray, tmp: FloatArray) -> None:
    """P ← P Rz(θ) in place, P (4, 3, N) column-major (P[j] = column j's rows 0–2)."""
    p0, p1 = P[0], P[1]
    t0, t1 = tmp[0], tmp[1]
    np.multiply(p0, c, out=t0)
    np.multiply(p1, s, out=t1)
    t0 += t1
    np.multiply(p0, s, out=t1)
    p1 *= c
    p1 -= t1
    p0[...] = t0


def _axis_frame_sweep(
    chain: Chain, q: FloatArray, links: bool
) -> tuple[FloatArray, FloatArray | None]:
    """Tool poses (N, 4, 4) and, if ``links``, link frames (N, n, 4, 4) of q (N, n)."""
    n, N = chain.dof, q.shape[0]
    S, C = _sincos(q.T)
    tmp = np.empty((2, 3, N))
    B = chain.B_first
    P = np.empty((4, 3, N))
    np.multiply.outer(B[:3, 0], C[0], out=P[0])
    P[0] += np.multiply.outer(B[:3, 1], S[0])
    np.multiply.outer(B[:3, 1], C[0], out=P[1])
    P[1] -= np.multiply.outer(B[:3, 0], S[0])
    P[2] = B[:3, 2, None]
    P[3] = B[:3, 3, None]
    frames = np.empty((n, 4, 3, N)) if links else None
    for i in range(n):
        if i > 0:
            P = (chain.C_next_T[i - 1] @ P.reshape(4, 3 * N)).reshape(4, 3, N)
            _rotate_z(P, S[i], C[i], tmp)
        if frames is not None:
            np.matmul(chain.C_link_T[i], P.reshape(4, 3 * N), out=frames[i].reshape(4, 3 * N))
    T = (chain.C_tool_T @ P.reshape(4, 3 * N)).reshape(4, 3, N)
    tool = np.empty((N, 4, 4))
    tool[:, :3, :] = T.transpose(2, 1, 0)
    tool[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
    F = None
    if frames is not None:
        F = np.empty((N, n, 4, 4))
        F[:, :, :3, :] = frames.transpose(3, 0, 2, 1)
        F[:, :, 3, :] = (0.0, 0.0, 0.0, 1.0)
    return tool, F


# --- public functions -------------------------------------------------------------------


KERNELS = "safetouch.model.kinematics_kernels"
"""The compiled FK kernels (loaded on first use by :func:`safetouch.jit.kernels`)."""


_FK_ENTRY: dict[int, tuple[Chain, Callable[..., None]]] = {}
"""id(chain) → (the chain, ``fk_one``'s compiled entry point for its constants' types)."""


def _fk_one(chain: Chain, q: FloatArray, frames: bool) -> tuple[FloatArray, FloatArray]:
    tool = np.empty((4, 4))
    F = np.empty((chain.dof, 4, 4)) if frames else np.empty((1, 4, 4))
    qq = np.ascontiguousarray(q, dtype=np.float64)
    if not qq.flags.writeable:  # the one type the kernel is compiled (warmed up) for
        qq = qq.copy()
    args = (qq, chain.B_first, chain.C_next_T, chain.C_tool_T, chain.C_link_T, tool, F, frames)
    entry = _FK_ENTRY.get(id(chain))
    if entry is None or entry[0] is not chain:
        # The arguments' types never change for a chain (its read-only constants, a
        # writable C-ordered q, fresh outputs, a bool): call the compiled entry point,
        # not numba's dispatch (``safetouch.jit.entry_point``; it runs the kernel once).
        _FK_ENTRY[id(chain)] = (chain, jit.entry_point(jit.kernels(KERNELS).fk_one, *args))
        return tool, F
    entry[1](*args)
    return tool, F


def _fk_many(chain: Chain, q: FloatArray) -> FloatArray:
    """Tool poses of q (N, n): sin/cos by one vectorised tan(θ/2), the axis-frame
    product in a compiled kernel whose inner loops run over the batch."""
    N = q.shape[0]
    S, C = _sincos(np.ascontiguousarray(q.T))
    P = np.empty((4, 3, N))
    jit.kernels(KERNELS).fk_many(
        S, C, chain.B_first, chain.C_next_T, chain.C_tool_T, P, np.empty_like(P)
    )
    tool = np.empty((N, 4, 4))
    tool[:, :3, :] = P.transpose(2, 1, 0)
    tool[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
    return tool


def fk(chain: Chain, q: FloatArray) -> FloatArray:
    """Tool pose T_base_tool(θ), paper eq. (1): (..., n) → (..., 4, 4)."""
    if q.ndim == 1:
        return _fk_one(chain, q, frames=False)[0]
    lead = q.shape[:-1]
    N = int(np.prod(lead)) if lead else 1
    if N >= BATCH_THRESHOLD:
        return _fk_many(chain, q.reshape(N, chain.dof)).reshape(*lead, 4, 4)
    return _tree_product(_exponentials(q, chain.X_tool)).reshape(*lead, 4, 4)


def fk_and_frames(chain: Chain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tool pose (..., 4, 4) and all link frames (..., n, 4, 4) in one sweep."""
    if q.ndim == 1:
        return _fk_one(chain, q, frames=True)
    lead = q.shape[:-1]
    N = int(np.prod(lead)) if lead else 1
    n = chain.dof
    if N >= BATCH_THRESHOLD:
        tool, F = _axis_frame_sweep(chain, q.reshape(N, n), links=True)
        assert F is not None
        return tool.reshape(*lead, 4, 4), F.reshape(*lead, n, 4, 4)
    P = _prefix_products(_exponentials(q, chain.X))  # (n, N, 4, 4)
    tool = P[-1] @ chain.M_tool
    # M_i is a pure translation: P_i M_i only shifts the position column.
    F = P.copy()
    F[..., :3, 3] += (P[..., :3, :3] @ chain.M_links[:, None, :3, 3:4])[..., 0]
    F = np.moveaxis(F, 0, 1)
    return tool.reshape(*lead, 4, 4), F.reshape(*lead, n, 4, 4)


def joint_frames(chain: Chain, q: FloatArray) -> FloatArray:
    """Frames of every link, T_base_link_i(θ): (..., n) → (..., n, 4, 4)."""
    return fk_and_frames(chain, q)[1]


def _space_columns(chain: Chain, F: FloatArray) -> FloatArray:
    """Space-Jacobian columns (..., n, 6) from link frames F (..., n, 4, 4).

    Joint i's exponential fixes its own axis, so the moved twist ξ'ᵢ is the revolute
    twist of the axis ωᵢ' = Rᵢ ωᵢ through qᵢ' = the link frame's origin (Murray eq. 3.54):
    ξ'ᵢ = (−ωᵢ' × qᵢ', ωᵢ').
    """
    w = (F[..., :3, :3] @ chain.axes[:, :, None])[..., 0]
    return np.concatenate([cross(F[..., :3, 3], w), w], axis=-1)


def jacobian_space(chain: Chain, q: FloatArray) -> FloatArray:
    """Space Jacobian J^s(θ): columns ξ'ᵢ = Ad(e^{ξ̂₁θ₁}···e^{ξ̂ᵢ₋₁θᵢ₋₁}) ξᵢ.

    The spatial velocity (v_s, ω_s) = J^s θ̇ is the base-frame twist: ω_s the angular
    velocity, v_s the velocity of the (imaginary) body point at the base origin.

    Returns:
        (..., 6, n), rows (v, ω).
    """
    _, F = fk_and_frames(chain, q)
    return np.swapaxes(_space_columns(chain, F), -1, -2)


def jacobian_body(chain: Chain, q: FloatArray) -> FloatArray:
    """Body Jacobian J^b(θ) = Ad(g_st(θ)⁻¹) J^s(θ): tool-frame twist (v_b, ω_b) = J^b θ̇.

    Returns:
        (..., 6, n), rows (v, ω) in the tool frame; v_b is the tool origin's velocity.
    """
    T, F = fk_and_frames(chain, q)
    cols = _space_columns(chain, F)  # (..., n, 6)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    w = cols[..., 3:]
    # Ad(T⁻¹) = [[Rᵀ, −Rᵀ p̂], [0, Rᵀ]]:  v_b = Rᵀ (v − p × ω),  ω_b = Rᵀ ω
    v = cols[..., :3] - cross(np.broadcast_to(T[..., None, :3, 3], w.shape), w)
    return np.concatenate([Rt @ np.swapaxes(v, -1, -2), Rt @ np.swapaxes(w, -1, -2)], axis=-2)


def points_from_frames(chain: Chain, F: FloatArray) -> FloatArray:
    """Shoulder centre, elbow and wrist centre from link frames F (..., n, 4, 4).

    A point on joint k's axis is fixed by joint k, so each point moves with the joints
    before it: the shoulder centre with the prefix, the elbow with the shoulder too and
    the wrist centre with the elbow too. With link frames F, the point p moves as
    ``F_{k−1} M_{k−1}⁻¹ p``.

    Returns:
        (..., 3, 3): index −2 is (shoulder, elbow, wrist), index −1 is (x, y, z) in m.
    """
    Fk = F[..., chain.point_frame, :, :]  # (..., 3, 4, 4) the carrying frames
    out = (Fk[..., :3, :3] @ chain.points_local[:, :, None])[..., 0] + Fk[..., :3, 3]
    for k, nj in enumerate(chain.point_joint):
        if nj == 0:  # moved by no joint (a robot without prefix joints)
            out[..., k, :] = chain.points_ref[k, :3]
    return out


def arm_points(chain: Chain, q: FloatArray) -> FloatArray:
    """Shoulder centre, elbow and wrist centre of q (..., n): (..., 3, 3), base frame (m)."""
    return points_from_frames(chain, fk_and_frames(chain, q)[1])


def space_columns(chain: Chain, F: FloatArray) -> FloatArray:
    """Space-Jacobian columns (..., n, 6), rows (v, ω), from link frames F (..., n, 4, 4)."""
    return _space_columns(chain, F)
