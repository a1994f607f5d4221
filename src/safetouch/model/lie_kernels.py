"""Compiled SO(3) helpers for one rotation: log, exp (Rodrigues) and numpy's division.

The scalar twins of :func:`~safetouch.model.lie.log_so3` and
:func:`~safetouch.model.lie.exp_so3` (which document the maps) for kernels that move a
rotation inside one call — the hand's goal motion and time scaling
(:mod:`safetouch.control.attractor_kernels`), the null-space IK
(:mod:`safetouch.control.nullspace_kernels`). Compiled with Python's error model, as
those callers are, so a division by zero raises where the numpy oracle divided Python
floats; :func:`div` divides as numpy divides arrays (inf/NaN). A change here does not
invalidate the callers' numba cache (numba watches each caller's own file): touch them,
or clear ``__pycache__``.
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray

#: The project's JIT settings, with Python's error model (see the module docstring).
_jit = kernel(error_model="python")


@_jit
def div(a: float, b: float) -> float:
    """a / b as numpy divides arrays: by zero, ±inf or NaN instead of an exception."""
    if b == 0.0:
        if a == 0.0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
    return a / b


@_jit
def clip_unit(c: float) -> float:
    """np.clip(c, −1, 1): a NaN stays NaN."""
    if c < -1.0:
        return -1.0
    if c > 1.0:
        return 1.0
    return c


@_jit
def log_near_pi(M: FloatArray) -> tuple[float, float, float]:
    """:func:`~safetouch.model.lie.log_so3` of one rotation by its batched form (θ ≈ π).

    sym(R) = cosθ I + (1 − cosθ) a aᵀ: the axis from its largest column, the sign from
    the skew part (which vanishes at θ = π).
    """
    cos_t = clip_unit((M[0, 0] + M[1, 1] + M[2, 2] - 1.0) / 2.0)
    sx = (M[2, 1] - M[1, 2]) / 2.0
    sy = (M[0, 2] - M[2, 0]) / 2.0
    sz = (M[1, 0] - M[0, 1]) / 2.0
    sin_t = math.sqrt(sx * sx + sy * sy + sz * sz)
    theta = math.atan2(sin_t, cos_t)
    if not theta > math.pi - 1e-3:  # the batched form's own test disagrees (at the edge)
        scale = 1.0 + theta**2 / 6.0 if theta < 1e-6 else theta / (sin_t + 1e-12)
        return sx * scale, sy * scale, sz * scale
    one_minus = 1.0 - cos_t
    # diag(B) clipped at 0 (np.clip keeps a NaN), k = its argmax (the first NaN if any)
    k = -1
    best = 0.0
    for j in range(3):
        dj = div(M[j, j] - cos_t, one_minus)
        if dj < 0.0:
            dj = 0.0
        if math.isnan(dj):
            k = j
            best = dj
            break
        if k < 0 or dj > best:
            k = j
            best = dj
    root = math.sqrt(best)
    a = np.empty(3)
    for j in range(3):
        sym = (M[k, j] + M[j, k]) / 2.0
        if j == k:
            sym = sym - cos_t
        a[j] = div(div(sym, one_minus), root)
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    a0, a1, a2 = div(a[0], na), div(a[1], na), div(a[2], na)
    sign = -1.0 if a0 * sx + a1 * sy + a2 * sz < 0.0 else 1.0
    st = sign * theta
    return a0 * st, a1 * st, a2 * st


@_jit
def log_so3(M: FloatArray) -> tuple[float, float, float]:
    """:func:`~safetouch.model.lie.log_so3` of one rotation (its scalar path)."""
    c = (M[0, 0] + M[1, 1] + M[2, 2] - 1.0) / 2.0
    sx = (M[2, 1] - M[1, 2]) / 2.0
    sy = (M[0, 2] - M[2, 0]) / 2.0
    sz = (M[1, 0] - M[0, 1]) / 2.0
    s = math.sqrt(sx * sx + sy * sy + sz * sz)
    theta = math.atan2(s, max(-1.0, min(1.0, c)))
    if theta > math.pi - 1e-3:
        return log_near_pi(M)
    k = 1.0 + theta * theta / 6.0 if theta < 1e-6 else theta / s
    return sx * k, sy * k, sz * k


@_jit
def exp_so3_into(E: FloatArray, x: float, y: float, z: float) -> None:
    """E ← :func:`~safetouch.model.lie.exp_so3` of (x, y, z) (Rodrigues)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    E[0, 0] = 1.0 - b * (y * y + z * z)
    E[0, 1] = b * x * y - a * z
    E[0, 2] = b * x * z + a * y
    E[1, 0] = b * x * y + a * z
    E[1, 1] = 1.0 - b * (x * x + z * z)
    E[1, 2] = b * y * z - a * x
    E[2, 0] = b * x * z - a * y
    E[2, 1] = b * y * z + a * x
    E[2, 2] = 1.0 - b * (x * x + y * y)


@warm_up_hook
def warm_up() -> None:
    """Compile (or load) the helpers for the (3, 3) C-ordered float64 rotations their
    callers pass, away from θ = π and near it."""
    E = np.empty((3, 3))
    exp_so3_into(E, 0.1, 0.2, 0.3)
    log_so3(E)
    exp_so3_into(E, math.pi - 1e-5, 0.0, 0.0)
    log_so3(E)
