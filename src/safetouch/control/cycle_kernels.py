"""Compiled (numba) sensing of one control cycle: link frames and every skin contact.

:meth:`safetouch.control.cycle.Sensing.cycle` is the public wrapper and documents the
equations. One call does what the cycle's Python did per contact (a base-frame
transform, a point-speed kernel call and a skin-torque kernel call, each with its own
dispatch and temporaries): :func:`frames_into` (alone when nothing touches), the forward
kinematics of the measured q and the tracking error; :func:`sense_into`, that and for
all k contacts at once their base-frame points, normals and force vectors, the speed of
the arm's surface under each, and the skin's joint torque Σ J_cᵀ f with its tangential
bound.

Not tracked by numba's cache: ``fk_one`` (:mod:`safetouch.model.kinematics_kernels`),
``point_speed`` and ``joint_torque_add``
(:mod:`safetouch.control.power_force_limit_kernels`) are compiled into this kernel; touch
this file after changing them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from safetouch.control.power_force_limit_kernels import joint_torque_add, point_speed
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.kinematics_kernels import WANT_FRAMES, fk_one
from safetouch.model.lie import FloatArray

ChainArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
"""A chain's FK constants ``(B_first, C_next_T, C_tool_T, C_link_T)`` (read-only)."""


def _fma_typed(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """a·b + c rounded once (LLVM's ``llvm.fma.f64``, exact on every platform)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        f64 = ir.DoubleType()
        fnty = ir.FunctionType(f64, [f64, f64, f64])
        fn = builder.module.declare_intrinsic("llvm.fma", [f64], fnty)
        return builder.call(fn, args)

    return sig, codegen


_fma: Callable[[float, float, float], float] = cast(Any, intrinsic(_fma_typed))


@kernel
def _row_times(R: FloatArray, r: int, x: FloatArray) -> float:
    """(R x)_r for a 3 × 3 block R with the rounding of numpy's ``R @ x`` here
    (OpenBLAS's small ``dgemv``: fma(r₂, x₂, fma(r₀, x₀, r₁ x₁))), so that the cycle's
    contacts are ``SkinContact.in_base``'s bit for bit and the commands stay as they were
    (``tests/control/test_command_replay.py``); where numpy's BLAS picks another kernel
    the two differ by an ulp at most."""
    return _fma(R[r, 2], x[2], _fma(R[r, 0], x[0], R[r, 1] * x[1]))


@kernel
def _sum(a: FloatArray, start: float) -> float:
    """``start`` + a₀ + a₁ + … of a 1-D array, left to right (Python's ``sum(a, start)``,
    rounded the same): finite values sum to a finite number (but for an overflow), one
    NaN or ±inf not (``cycle.invalid_input``'s test)."""
    total = start
    for j in range(a.shape[0]):
        total += a[j]
    return total


@kernel
def frames_into(
    q: FloatArray,
    qd: FloatArray,
    q_cmd: FloatArray,
    chain: ChainArrays,
    tool: FloatArray,
    frames: FloatArray,
) -> float:
    """``tool`` (4, 4) and ``frames`` (n, 4, 4) ← the tool pose and link frames at ``q``
    (n,) (``chain``: the chain's ``B_first``, ``C_next_T``, ``C_tool_T``, ``C_link_T``);
    returns the tracking error max_j |q_j − q_cmd,j| (rad), or NaN where ``q`` or ``qd``
    (n,) fails :func:`~safetouch.control.cycle.invalid_input`'s finiteness test (the
    same sums)."""
    fk_one(q, chain[0], chain[1], chain[2], chain[3], tool, frames, WANT_FRAMES)
    if not (math.isfinite(_sum(q, 0.0)) and math.isfinite(_sum(qd, 0.0))):
        return math.nan
    err = 0.0
    for j in range(q.shape[0]):
        e = abs(q[j] - q_cmd[j])
        if j == 0 or e > err:
            err = e
    return err


@kernel
def sense_into(
    measured: tuple[FloatArray, FloatArray, FloatArray, ChainArrays, FloatArray, FloatArray],
    axes: FloatArray,
    links: np.ndarray,
    points_link: FloatArray,
    normals_link: FloatArray,
    forces: FloatArray,
    points: FloatArray,
    normals: FloatArray,
    force_vectors: FloatArray,
    speeds: FloatArray,
    tau_skin: FloatArray,
    tangential: FloatArray,
) -> float:
    """:func:`frames_into` of ``measured`` (its arguments q, q̇, q_cmd, chain, tool,
    frames), then for each contact c on link i = ``links[c]`` with point
    and normal (3,) in that link's frame and force ``forces[c]`` (N): ``points[c]``,
    ``normals[c]`` ← R_i p + o_i, R_i n (base frame); ``force_vectors[c]`` ← force ·
    normal; ``speeds[c]`` ← |J_p q̇| of the point (m/s); and ``tau_skin`` (n,) ← Σ_c J_cᵀ
    f_c, ``tangential`` (n,) ← Σ_c F_c |J_c,j ⊥ n_c| (N·m, see
    ``power_force_limit_kernels.joint_torque_add``), ``axes`` (n, 3) the joint axes in
    their link frames. Returns the tracking error (rad), NaN where q, q̇ or a contact's
    force, point and normal fail ``invalid_input``'s finiteness test (its sums: force +
    point + normal per contact)."""
    err = frames_into(*measured)
    qd, frames = measured[1], measured[5]
    for c in range(links.shape[0]):
        if not math.isfinite(_sum(normals_link[c], _sum(points_link[c], forces[c]))):
            err = math.nan
    for j in range(tau_skin.shape[0]):
        tau_skin[j] = 0.0
        tangential[j] = 0.0
    for c in range(links.shape[0]):
        i = links[c]
        F = frames[i]
        x = points_link[c]
        d = normals_link[c]
        p = points[c]
        u = normals[c]
        f = forces[c]
        for ax in range(3):
            p[ax] = _row_times(F, ax, x) + F[ax, 3]
            u[ax] = _row_times(F, ax, d)
            force_vectors[c, ax] = f * u[ax]
        speeds[c] = point_speed(frames, axes, i, p, qd)
        joint_torque_add(frames, axes, i, p, u, f, tau_skin, tangential)
    return err


@warm_up_hook
def _warm_up() -> None:
    """Compile ``frames_into`` and ``sense_into`` for the types ``Sensing`` passes
    (the chain's constants are read-only float64 arrays, the link indices int64)."""
    n = 2
    eye = np.eye(4)

    def frozen(a: FloatArray) -> FloatArray:
        a.flags.writeable = False
        return a

    B = frozen(eye.copy())
    chain = (
        B,
        frozen(np.broadcast_to(eye, (n - 1, 4, 4)).copy()),
        frozen(eye.copy()),
        frozen(np.broadcast_to(eye, (n, 4, 4)).copy()),
    )
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    z, p, F = np.zeros(n), np.zeros((1, 3)), np.empty((n, 4, 4))
    frames_into(z, z, z, chain, np.empty((4, 4)), F)
    sense_into(
        (z, z, z, chain, np.empty((4, 4)), F), axes, np.ones(1, dtype=np.int64), p, p.copy(),
        np.ones(1), p.copy(), p.copy(), p.copy(), np.empty(1), np.empty(n), np.empty(n),
    )  # fmt: skip
