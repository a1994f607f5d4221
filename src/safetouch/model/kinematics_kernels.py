"""Compiled (numba) single-configuration forward kinematics.

The axis-frame form of the product of exponentials (see :mod:`safetouch.model.kinematics`):
with Bᵢ a constant frame whose z axis is joint i's axis through qᵢ,
``exp(ξ̂ᵢθ) = Bᵢ Rz(θ) Bᵢ⁻¹``, so

    g_st(θ) = B₁ Rz(θ₁) (B₁⁻¹B₂) Rz(θ₂) ··· Rz(θₙ) (Bₙ⁻¹ g_st(0)),

and link i's frame is the product up to Rz(θᵢ) times (Bᵢ⁻¹ Mᵢ). Written as scalar loops
over 3×4 blocks (the last row of a rigid transform is constant) and compiled with
``@kernel``: one configuration costs about a microsecond instead of
the ~10 µs of the numpy path, whose per-call overhead dominates for n = 7–8 joints.
Imported lazily (:func:`safetouch.jit.kernels`) on the first call and warmed up by
``Robot.warm_up``; numba caches the machine code on disk.
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray

WANT_FRAMES = np.bool_(True)
"""``want_frames`` for a kernel calling ``fk_one``: a numpy bool is typed ``bool``, a
literal ``True`` would compile a second ``fk_one`` (``Literal[bool](True)``, ~1 s of CPU)
instead of loading the one this module's warm-up cached."""


@kernel
def _rotate(P: FloatArray, G: FloatArray, theta: float) -> None:
    """P ← G Rz(θ) on 3×4 blocks (columns 0 and 1 mix, 2 and 3 copy)."""
    s = math.sin(theta)
    c = math.cos(theta)
    for r in range(3):
        g0 = G[r, 0]
        g1 = G[r, 1]
        P[r, 0] = g0 * c + g1 * s
        P[r, 1] = g1 * c - g0 * s
        P[r, 2] = G[r, 2]
        P[r, 3] = G[r, 3]


@kernel
def _times(out: FloatArray, P: FloatArray, CT: FloatArray) -> None:
    """out ← P C for a 3×4 block P and a rigid C given transposed (CT = Cᵀ)."""
    for r in range(3):
        p0 = P[r, 0]
        p1 = P[r, 1]
        p2 = P[r, 2]
        p3 = P[r, 3]
        for j in range(3):
            out[r, j] = p0 * CT[j, 0] + p1 * CT[j, 1] + p2 * CT[j, 2]
        out[r, 3] = p0 * CT[3, 0] + p1 * CT[3, 1] + p2 * CT[3, 2] + p3


@kernel
def fk_one(
    q: FloatArray,
    B_first: FloatArray,
    C_next_T: FloatArray,
    C_tool_T: FloatArray,
    C_link_T: FloatArray,
    tool: FloatArray,
    frames: FloatArray,
    want_frames: bool,
) -> None:
    """Tool pose (4, 4) and, if ``want_frames``, link frames (n, 4, 4) of one q (n,)."""
    n = q.shape[0]
    P = np.empty((3, 4))
    G = np.empty((3, 4))
    for r in range(3):
        for j in range(4):
            G[r, j] = B_first[r, j]
    _rotate(P, G, q[0])
    for i in range(n):
        if i > 0:
            _times(G, P, C_next_T[i - 1])
            _rotate(P, G, q[i])
        if want_frames:
            _times(G, P, C_link_T[i])
            for r in range(3):
                for j in range(4):
                    frames[i, r, j] = G[r, j]
            frames[i, 3, 0] = 0.0
            frames[i, 3, 1] = 0.0
            frames[i, 3, 2] = 0.0
            frames[i, 3, 3] = 1.0
    _times(G, P, C_tool_T)
    for r in range(3):
        for j in range(4):
            tool[r, j] = G[r, j]
    tool[3, 0] = 0.0
    tool[3, 1] = 0.0
    tool[3, 2] = 0.0
    tool[3, 3] = 1.0


@kernel
def fk_many(
    S: FloatArray,
    C: FloatArray,
    B_first: FloatArray,
    C_next_T: FloatArray,
    C_tool_T: FloatArray,
    P: FloatArray,
    G: FloatArray,
) -> None:
    """Tool poses of N configurations from sin θ and cos θ, both (n, N), joint-major.

    ``P`` and ``G`` are (4, 3, N) work arrays (column j, row r, configuration k); on
    return ``P`` holds the tool poses' top 3×4 blocks. Every inner loop runs over the
    contiguous configuration axis, so the compiler vectorises it.
    """
    n, N = S.shape
    for r in range(3):
        b0 = B_first[r, 0]
        b1 = B_first[r, 1]
        b2 = B_first[r, 2]
        b3 = B_first[r, 3]
        for k in range(N):
            c = C[0, k]
            s = S[0, k]
            P[0, r, k] = b0 * c + b1 * s
            P[1, r, k] = b1 * c - b0 * s
            P[2, r, k] = b2
            P[3, r, k] = b3
    for i in range(1, n + 1):
        CT = C_next_T[i - 1] if i < n else C_tool_T
        for r in range(3):
            for j in range(4):
                c0 = CT[j, 0]
                c1 = CT[j, 1]
                c2 = CT[j, 2]
                c3 = CT[j, 3] if j == 3 else 0.0
                for k in range(N):
                    G[j, r, k] = (
                        P[0, r, k] * c0 + P[1, r, k] * c1 + P[2, r, k] * c2 + P[3, r, k] * c3
                    )
        if i == n:
            for j in range(4):
                for r in range(3):
                    for k in range(N):
                        P[j, r, k] = G[j, r, k]
            return
        for r in range(3):
            for k in range(N):
                c = C[i, k]
                s = S[i, k]
                g0 = G[0, r, k]
                g1 = G[1, r, k]
                P[0, r, k] = g0 * c + g1 * s
                P[1, r, k] = g1 * c - g0 * s
                P[2, r, k] = G[2, r, k]
                P[3, r, k] = G[3, r, k]


def _frozen(a: FloatArray) -> FloatArray:
    a.flags.writeable = False
    return a


@warm_up_hook
def warm_up() -> None:
    """Compile ``fk_one`` and ``fk_many`` for the argument types ``kinematics`` passes
    (the chain's constants are read-only float64 arrays)."""
    n = 2
    eye = np.eye(4)
    B = _frozen(eye.copy())
    CN = _frozen(np.broadcast_to(eye, (n - 1, 4, 4)).copy())
    CL = _frozen(np.broadcast_to(eye, (n, 4, 4)).copy())
    fk_one(np.zeros(n), B, CN, B, CL, np.empty((4, 4)), np.empty((n, 4, 4)), True)
    P = np.empty((4, 3, 3))
    fk_many(np.zeros((n, 3)), np.ones((n, 3)), B, CN, B, P, np.empty_like(P))
