"""Compiled (numba) damped least squares and null-space elbow motion of a non-SRS arm.

:mod:`safetouch.control.nullspace` documents the equations (its wrappers call these).
The numpy form spent ~0.5–1.4 ms a cycle on the Panda in dozens of small array
operations and three to four SVDs; here one call does a whole solve, and one the elbow's
null-space velocity.

The damped pseudo-inverse is applied, never formed: J⁺_λ e = Jᵀ (J Jᵀ + λ² I)⁻¹ e and
N v = v − Jᵀ (J Jᵀ + λ² I)⁻¹ J v through a Cholesky factor of the 6 × 6 matrix — the
same operator as the SVD form V diag(σ/(σ² + λ²)) Uᵀ (the oracle in
``tests/control/reference_nullspace.py``). Whether σ_min < ε is one Cholesky test of
J Jᵀ − ε² I; only then is σ_min² (the smallest eigenvalue of J Jᵀ) found by Jacobi
rotations, to set λ² = λ_max² (1 − (σ_min/ε)²).

Not tracked by numba's cache: ``fk_one`` (:mod:`safetouch.model.kinematics_kernels`),
``_column`` (:mod:`safetouch.control.power_force_limit_kernels`) and ``log_so3``
(:mod:`safetouch.model.lie_kernels`) are compiled into these kernels; touch this
file after changing them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from safetouch.control.power_force_limit_kernels import _column
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.kinematics_kernels import WANT_FRAMES, fk_one
from safetouch.model.lie import FloatArray
from safetouch.model.lie_kernels import log_so3


class NullspaceParams(NamedTuple):
    """What the kernels need of the arm and the settings (built by ``NullspaceResolver``)."""

    B_first: FloatArray  # (4, 4) the chain's FK constants (kinematics.Chain)
    C_next_T: FloatArray  # (n − 1, 4, 4)
    C_tool_T: FloatArray  # (4, 4)
    C_link_T: FloatArray  # (n, 4, 4)
    axes: FloatArray  # (n, 3) joint axes in their link frames
    lower: FloatArray  # (n,) rad
    upper: FloatArray  # (n,) rad
    velocity_limit: FloatArray  # (n,) rad/s
    acceleration_limit: FloatArray  # (n,) rad/s²
    dt: float  # s, the control period
    iterations: int  # Newton steps per solve
    tolerance: float  # m, rad: pose error that ends the Newton steps
    epsilon: float  # σ_min below which the least squares are damped
    lambda_max: float  # damping at σ_min = 0
    limit_margin: float  # rad
    limit_gain: float  # 1/s
    deadband: float  # N, elbow pushes below this move nothing
    admittance: float  # m/(N·s), contact-point speed per newton
    gain_max: float  # rad/(N·m·s), cap of the null-space gain
    speed_share: float  # share of the speed limits the null-space motion may use


@kernel
def _tool_jacobian(F: FloatArray, T: FloatArray, axes: FloatArray, J: FloatArray) -> None:
    """J (6, n) ← tool-point velocity rows and angular-velocity rows (base frame)."""
    t0, t1, t2 = T[0, 3], T[1, 3], T[2, 3]
    for j in range(J.shape[1]):
        G = F[j]
        a = axes[j]
        J[0, j], J[1, j], J[2, j] = _column(F, axes, j, t0, t1, t2)
        J[3, j] = G[0, 0] * a[0] + G[0, 1] * a[1] + G[0, 2] * a[2]
        J[4, j] = G[1, 0] * a[0] + G[1, 1] * a[1] + G[1, 2] * a[2]
        J[5, j] = G[2, 0] * a[0] + G[2, 1] * a[1] + G[2, 2] * a[2]


@kernel
def _cholesky(A: FloatArray, shift: float, L: FloatArray) -> bool:
    """L ← the lower Cholesky factor of A + shift·I; False if that is not positive definite."""
    m = A.shape[0]
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j] + (shift if i == j else 0.0)
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return True


@kernel
def _min_eigenvalue(A: FloatArray) -> float:
    """The smallest eigenvalue of the symmetric matrix A (cyclic Jacobi rotations)."""
    m = A.shape[0]
    B = A.copy()
    for _ in range(50):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += B[i, j] * B[i, j]
        if off < 1e-30:
            break
        for i in range(m):
            for j in range(i + 1, m):
                if B[i, j] == 0.0:
                    continue
                theta = (B[j, j] - B[i, i]) / (2.0 * B[i, j])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    bki, bkj = B[k, i], B[k, j]
                    B[k, i] = c * bki - s * bkj
                    B[k, j] = s * bki + c * bkj
                for k in range(m):
                    bik, bjk = B[i, k], B[j, k]
                    B[i, k] = c * bik - s * bjk
                    B[j, k] = s * bik + c * bjk
    out = B[0, 0]
    for i in range(1, m):
        out = min(out, B[i, i])
    return out


@kernel
def _factor(J: FloatArray, epsilon: float, lambda_max: float, A: FloatArray, L: FloatArray) -> bool:
    """L ← Cholesky factor of J Jᵀ + λ² I with the damping λ² of σ_min(J) (above)."""
    m, n = J.shape
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += J[i, k] * J[j, k]
            A[i, j] = s
            A[j, i] = s
    lam2 = 0.0
    if not _cholesky(A, -epsilon * epsilon, L):  # σ_min < ε
        smin = math.sqrt(max(_min_eigenvalue(A), 0.0))
        if smin < epsilon:
            r = smin / epsilon
            lam2 = lambda_max * lambda_max * (1.0 - r * r)
    return _cholesky(A, lam2, L)


@kernel
def _pinv_times(
    J: FloatArray, L: FloatArray, e: FloatArray, y: FloatArray, out: FloatArray
) -> None:
    """out ← J⁺_λ e = Jᵀ (L Lᵀ)⁻¹ e (n,); y (6,) ← (L Lᵀ)⁻¹ e on the way."""
    m, n = J.shape
    for i in range(m):  # L z = e, then Lᵀ y = z
        s = e[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, k] * y[i]
        out[k] = s


@kernel
def _project(J: FloatArray, L: FloatArray, v: FloatArray, out: FloatArray) -> None:
    """out ← N v = v − J⁺_λ (J v) (n,), the null-space projection."""
    m, n = J.shape
    Jv = np.empty(m)
    for i in range(m):
        s = 0.0
        for k in range(n):
            s += J[i, k] * v[k]
        Jv[i] = s
    _pinv_times(J, L, Jv, np.empty(m), out)
    for k in range(n):
        out[k] = v[k] - out[k]


@kernel
def solve_into(
    q_ik: FloatArray, null_qd: FloatArray, T_des: FloatArray, p: NullspaceParams, q: FloatArray
) -> float:
    """q ← the DLS solve for T_des from q_ik plus one period of null-space motion.

    The null-space velocity is ``null_qd`` plus the limit avoidance; then up to
    ``p.iterations`` Newton steps q ← q + J⁺_λ e. Returns |e_position| (m) of the last
    pose error, or inf if q came out non-finite.
    """
    n = q.shape[0]
    qd_n = np.empty(n)
    moving = False
    for i in range(n):
        q[i] = q_ik[i]
        low = max(0.0, p.lower[i] + p.limit_margin - q[i])
        high = max(0.0, q[i] - (p.upper[i] - p.limit_margin))
        qd_n[i] = null_qd[i] + p.limit_gain * (low - high)
        moving = moving or qd_n[i] != 0.0
    J = np.empty((6, n))
    L = np.zeros((6, 6))
    step = np.empty(n)
    T = np.empty((4, 4))
    F = np.empty((n, 4, 4))
    A = np.empty((6, 6))
    if moving:
        fk_one(q, p.B_first, p.C_next_T, p.C_tool_T, p.C_link_T, T, F, WANT_FRAMES)
        _tool_jacobian(F, T, p.axes, J)
        if _factor(J, p.epsilon, p.lambda_max, A, L):
            _project(J, L, qd_n, step)
        else:
            step[:] = np.nan
        for i in range(n):
            q[i] += p.dt * step[i]
    M = np.empty((3, 3))
    e = np.zeros(6)
    y = np.empty(6)
    for _ in range(p.iterations):
        fk_one(q, p.B_first, p.C_next_T, p.C_tool_T, p.C_link_T, T, F, WANT_FRAMES)
        for r in range(3):
            e[r] = T_des[r, 3] - T[r, 3]
            for c in range(3):
                M[r, c] = T_des[r, 0] * T[c, 0] + T_des[r, 1] * T[c, 1] + T_des[r, 2] * T[c, 2]
        e[3], e[4], e[5] = log_so3(M)
        worst = 0.0
        for r in range(6):
            worst = max(worst, abs(e[r]))
        if worst < p.tolerance:
            break
        _tool_jacobian(F, T, p.axes, J)
        if _factor(J, p.epsilon, p.lambda_max, A, L):
            _pinv_times(J, L, e, y, step)
        else:
            step[:] = np.nan
        for i in range(n):
            q[i] += step[i]
    for i in range(n):
        if not math.isfinite(q[i]):
            return math.inf
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


@kernel
def elbow_into(
    q_ik: FloatArray,
    frames: FloatArray,
    links: np.ndarray,
    points: FloatArray,
    forces: FloatArray,
    p: NullspaceParams,
    null_qd: FloatArray,
) -> None:
    """null_qd ← this cycle's null-space joint velocity (rad/s) from elbow pushes.

    Push k (force ``forces[k]`` N at ``points[k]`` m on link ``links[k]``, base frame,
    the measured ``frames``) adds g·d with d = N(q_ik) J_cᵀ f and
    g = min(k (|f| − deadband) / |J_c d|, g_max); the sum is capped at ``speed_share``
    of the speed limits, then ``null_qd`` ramps to it at half the acceleration limits.
    """
    n = q_ik.shape[0]
    qd = np.zeros(n)
    if links.shape[0] > 0:
        J = np.empty((6, n))
        L = np.zeros((6, 6))
        T = np.empty((4, 4))
        F = np.empty((n, 4, 4))
        fk_one(q_ik, p.B_first, p.C_next_T, p.C_tool_T, p.C_link_T, T, F, WANT_FRAMES)
        _tool_jacobian(F, T, p.axes, J)
        ok = _factor(J, p.epsilon, p.lambda_max, np.empty((6, 6)), L)
        u = np.empty(n)
        d = np.empty(n)
        Jc = np.zeros((3, n))
        for k in range(links.shape[0]):
            f0, f1, f2 = forces[k, 0], forces[k, 1], forces[k, 2]
            size = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2) - p.deadband
            if size <= 0.0:
                continue
            link = links[k]
            for j in range(n):
                if j <= link:
                    Jc[0, j], Jc[1, j], Jc[2, j] = _column(
                        frames, p.axes, j, points[k, 0], points[k, 1], points[k, 2]
                    )
                else:
                    Jc[0, j] = Jc[1, j] = Jc[2, j] = 0.0
                u[j] = Jc[0, j] * f0 + Jc[1, j] * f1 + Jc[2, j] * f2
            if ok:
                _project(J, L, u, d)
            else:
                d[:] = np.nan
            v0 = v1 = v2 = 0.0
            for j in range(n):
                v0 += Jc[0, j] * d[j]
                v1 += Jc[1, j] * d[j]
                v2 += Jc[2, j] * d[j]
            v = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if v < 1e-12:
                continue
            g = min(p.admittance * size / v, p.gain_max)
            for j in range(n):
                qd[j] += g * d[j]
    over = 0.0
    for j in range(n):
        over = max(over, abs(qd[j]) / (p.speed_share * p.velocity_limit[j]))
    if over > 1.0:
        for j in range(n):
            qd[j] /= over
    over = 0.0
    for j in range(n):
        over = max(over, abs(qd[j] - null_qd[j]) / (0.5 * p.acceleration_limit[j] * p.dt))
    for j in range(n):
        step = qd[j] - null_qd[j]
        null_qd[j] = null_qd[j] + (step / over if over > 1.0 else step)


def example_params(n: int) -> NullspaceParams:
    """Parameters of a straight n-joint chain, of the argument types the resolver passes
    (the chain's FK constants read-only, as ``kinematics.Chain`` holds them, so ``fk_one``
    is the one compiled for ``kinematics``; the rest fresh float64 arrays)."""

    def frozen(a: FloatArray) -> FloatArray:
        a = np.ascontiguousarray(a, dtype=np.float64).copy()  # C-ordered, as the chain's
        a.flags.writeable = False
        return a

    eye = np.eye(4)
    axes = np.zeros((n, 3))
    axes[:, 2] = 1.0
    one = np.ones(n)
    return NullspaceParams(
        frozen(eye),
        frozen(np.broadcast_to(eye, (n - 1, 4, 4))),
        frozen(eye),
        frozen(np.broadcast_to(eye, (n, 4, 4))),
        axes,
        -one,
        one.copy(),
        one.copy(),
        one.copy(),
        1e-3,
        3,
        1e-7,
        0.04,
        0.04,
        0.1,
        2.0,
        1.0,
        0.03,
        50.0,
        0.5,
    )


@warm_up_hook
def warm_up() -> None:
    """Compile ``solve_into`` and ``elbow_into`` for the resolver's argument types."""
    n = 7
    p = example_params(n)
    z = np.zeros(n)
    eye = np.eye(4)
    solve_into(z, z, eye, p, np.empty(n))
    F = np.empty((n, 4, 4))
    elbow_into(z, F, np.zeros(1, dtype=np.int64), np.zeros((1, 3)), np.ones((1, 3)), p, z.copy())
