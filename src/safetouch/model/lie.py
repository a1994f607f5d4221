"""Lie-group maps for rotations and rigid motions (Murray, Li & Sastry 1994, ch. 2).

Every function accepts any leading batch shape ``(...)`` and works on the trailing
dimensions named in its docstring. Twists are ordered ``ξ = (v, ω)`` as in Murray et
al. and pinocchio: linear part first, then angular.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_EPS = 1e-12
_NEXT = np.array([1, 2, 0])  # component indices shifted by one, and by two
_PREV = np.array([2, 0, 1])


def hat(w: ArrayLike) -> FloatArray:
    """so(3) hat map: ``hat(w) @ x == cross(w, x)``.

    Args:
        w: (..., 3) angular vector.

    Returns:
        (..., 3, 3) skew-symmetric matrix ω̂.
    """
    w = np.asarray(w, dtype=float)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def vee(W: ArrayLike) -> FloatArray:
    """Inverse of :func:`hat`: (..., 3, 3) skew matrix → (..., 3) vector."""
    W = np.asarray(W, dtype=float)
    return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)


def cross(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """a × b over the last axis, broadcasting; faster than ``np.cross`` on small arrays."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape == (3,) and b.shape == (3,):  # one pair: scalar arithmetic
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))
    # (a₁b₂ − a₂b₁, a₂b₀ − a₀b₂, a₀b₁ − a₁b₀) as two cyclic shifts of the components
    return a.take(_NEXT, -1) * b.take(_PREV, -1) - a.take(_PREV, -1) * b.take(_NEXT, -1)


def norm3(v: FloatArray) -> float:
    """Euclidean norm of one small vector, without ``np.linalg.norm``'s overhead."""
    return math.sqrt(float(v @ v))


def hat_se3(xi: ArrayLike) -> FloatArray:
    """se(3) hat map of a twist ξ = (v, ω): (..., 6) → (..., 4, 4) ``[[ω̂, v], [0, 0]]``."""
    xi = np.asarray(xi, dtype=float)
    out = np.zeros((*xi.shape[:-1], 4, 4))
    out[..., :3, :3] = hat(xi[..., 3:])
    out[..., :3, 3] = xi[..., :3]
    return out


def vee_se3(X: ArrayLike) -> FloatArray:
    """Inverse of :func:`hat_se3`: (..., 4, 4) → (..., 6) twist (v, ω)."""
    X = np.asarray(X, dtype=float)
    return np.concatenate([X[..., :3, 3], vee(X[..., :3, :3])], axis=-1)


def exp_so3(w: ArrayLike) -> FloatArray:
    """Rodrigues' formula ``exp(ω̂) = I + sinθ/θ ω̂ + (1 − cosθ)/θ² ω̂²``, θ = |ω|.

    Args:
        w: (..., 3) rotation vector (axis times angle, rad).

    Returns:
        (..., 3, 3) rotation matrix. Exact to rounding also for tiny θ (Taylor series).
    """
    w = np.asarray(w, dtype=float)
    if w.shape == (3,):
        return _exp_so3_one(float(w[0]), float(w[1]), float(w[2]))
    theta2 = np.sum(w * w, axis=-1)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    W = hat(w)
    return np.eye(3) + a[..., None, None] * W + b[..., None, None] * (W @ W)


def log_so3(R: ArrayLike) -> FloatArray:
    """Inverse of :func:`exp_so3`: (..., 3, 3) rotation → (..., 3) rotation vector, |ω| ≤ π.

    Robust near θ = 0 and θ = π (where the axis comes from the symmetric part of R).
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        return _log_so3_one(R)
    cos_t = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    skew = vee(R - np.swapaxes(R, -1, -2)) / 2.0  # = sinθ · axis
    sin_t = np.linalg.norm(skew, axis=-1)
    theta = np.arctan2(sin_t, cos_t)  # accurate at both ends, unlike arccos
    small = theta < 1e-6
    near_pi = theta > np.pi - 1e-3
    scale = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, sin_t + _EPS))
    out = skew * scale[..., None]
    if np.any(near_pi):
        # sym(R) = cosθ I + (1 − cosθ) a aᵀ: the axis from its largest column,
        # the sign from the skew part (which vanishes at θ = π).
        Rp, cp, tp, sp = R[near_pi], cos_t[near_pi], theta[near_pi], skew[near_pi]
        sym = (Rp + np.swapaxes(Rp, -1, -2)) / 2.0
        B = (sym - cp[:, None, None] * np.eye(3)) / (1.0 - cp)[:, None, None]
        diag = np.clip(np.diagonal(B, axis1=-2, axis2=-1), 0.0, None)
        rows = np.arange(len(cp))
        k = np.argmax(diag, axis=-1)
        axis = B[rows, k] / np.sqrt(diag[rows, k])[:, None]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.where(np.sum(axis * sp, axis=-1) < 0.0, -1.0, 1.0)
        out = np.array(out)
        out[near_pi] = axis * (sign * tp)[:, None]
    return out


def _exp_so3_one(x: float, y: float, z: float) -> FloatArray:
    """Rodrigues for one rotation vector, in scalar arithmetic (the control-cycle path)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def _log_so3_one(R: FloatArray) -> FloatArray:
    """log of one rotation in scalar arithmetic; falls back to the batched form near π."""
    r = R.tolist()
    c = (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0
    sx, sy, sz = (r[2][1] - r[1][2]) / 2.0, (r[0][2] - r[2][0]) / 2.0, (r[1][0] - r[0][1]) / 2.0
    s = math.sqrt(sx * sx + sy * sy + sz * sz)
    theta = math.atan2(s, max(-1.0, min(1.0, c)))
    if theta > math.pi - 1e-3:
        return log_so3(R[None])[0]
    k = 1.0 + theta * theta / 6.0 if theta < 1e-6 else theta / s
    return np.array([sx * k, sy * k, sz * k])


def exp_se3(xi: ArrayLike, theta: ArrayLike = 1.0) -> FloatArray:
    """Exponential of a twist, ``exp(ξ̂ θ)`` (Murray et al. eq. 2.36).

    Args:
        xi: (..., 6) twist (v, ω). ω need not be unit.
        theta: (...) magnitude multiplying the twist (rad for a revolute joint).

    Returns:
        (..., 4, 4) homogeneous transform.
    """
    xi = np.asarray(xi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    v = xi[..., :3] * theta[..., None]
    w = xi[..., 3:] * theta[..., None]
    t2 = np.sum(w * w, axis=-1)
    small = t2 < 1e-8
    t = np.sqrt(np.where(small, 1.0, t2))
    # V = I + (1 − cos t)/t² ŵ + (t − sin t)/t³ ŵ²  (left Jacobian of SO(3))
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / (t * t))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0, (t - np.sin(t)) / (t * t * t))
    W = hat(w)
    W2 = W @ W
    V = np.eye(3) + b[..., None, None] * W + c[..., None, None] * W2
    out = np.zeros((*np.broadcast_shapes(v.shape[:-1], w.shape[:-1]), 4, 4))
    out[..., :3, :3] = exp_so3(w)
    out[..., :3, 3] = (V @ v[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def revolute_twist(axis: ArrayLike, point: ArrayLike) -> FloatArray:
    """Twist of a revolute joint, ``ξ = (−ω × q, ω)``.

    Args:
        axis: (..., 3) unit axis ω.
        point: (..., 3) any point q on the axis (m).

    Returns:
        (..., 6) twist (v, ω).
    """
    w = np.asarray(axis, dtype=float)
    q = np.asarray(point, dtype=float)
    return np.concatenate([-np.cross(w, q), w], axis=-1)


def adjoint(T: ArrayLike) -> FloatArray:
    """Adjoint of a rigid transform, mapping twists (v, ω) in frame b to frame a.

    ``Ad_T = [[R, p̂ R], [0, R]]`` for ``T = [[R, p], [0, 1]]``: (..., 4, 4) → (..., 6, 6).
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    out = np.zeros((*T.shape[:-2], 6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., :3, 3:] = hat(T[..., :3, 3]) @ R
    return out


def inverse(T: ArrayLike) -> FloatArray:
    """Inverse of a rigid transform: (..., 4, 4) ``[[Rᵀ, −Rᵀp], [0, 1]]``."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros(T.shape)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def is_rotation(R: ArrayLike, tol: float = 1e-9) -> bool:
    """True if R (3, 3) is orthonormal with determinant +1 within ``tol``."""
    R = np.asarray(R, dtype=float)
    return bool(
        R.shape == (3, 3)
        and np.all(np.isfinite(R))
        and np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
    )
