"""Compiled (numba) step of the generalized-momentum observer.

:meth:`safetouch.control.collision.MomentumObserver.update` is the public wrapper and
documents the equations; this module holds the scalar loops (on n = 7–8 joints the
numpy form costs several µs in array overhead, the fused loop well under one).
"""

from __future__ import annotations

import numpy as np

from safetouch.control.collision import ObserverParams, ObserverState
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.dynamics import ObserverTerms
from safetouch.model.lie import FloatArray


@kernel
def _momentum_beta(
    M: FloatArray, C: FloatArray, g: FloatArray, qd: FloatArray, i: int
) -> tuple[float, float]:
    """Joint i's generalized momentum (M q̇)_i and β_i = g_i − (Cᵀ q̇)_i."""
    s = 0.0
    c = 0.0
    for j in range(qd.shape[0]):
        s += M[i, j] * qd[j]
        c += C[j, i] * qd[j]
    return s, g[i] - c


@kernel
def momentum_beta_into(
    M: FloatArray, C: FloatArray, g: FloatArray, qd: FloatArray, p: FloatArray, beta: FloatArray
) -> None:
    """p ← M q̇, β ← g − Cᵀ q̇ (all (n,); M, C (n, n))."""
    for i in range(qd.shape[0]):
        p[i], beta[i] = _momentum_beta(M, C, g, qd, i)


@kernel
def observer_step(
    M: FloatArray,
    C: FloatArray,
    g: FloatArray,
    qd: FloatArray,
    tau: FloatArray,
    params: ObserverParams,
    p0: FloatArray,
    integral: FloatArray,
    beta: FloatArray,
    residual: FloatArray,
) -> None:
    """One sample of :meth:`~safetouch.control.collision.MomentumObserver.update`.

    integral += dt (τ − β_prev + r_prev); β ← g − Cᵀq̇; r ← K_O (M q̇ − p0 − integral).
    The four state arrays are the fields of :class:`ObserverState`, passed one by one
    (a NamedTuple of arrays costs numba's dispatcher ~10 µs per call to type).
    """
    n = qd.shape[0]
    dt = params.dt
    for i in range(n):
        integral[i] += dt * (tau[i] - beta[i] + residual[i])
    for i in range(n):
        p, beta[i] = _momentum_beta(M, C, g, qd, i)
        residual[i] = params.gain[i] * (p - p0[i] - integral[i])


@kernel
def any_above(residual: FloatArray, th: FloatArray) -> bool:
    """Whether some |r_i| / th_i > 1 (the collision monitor's detection; (n,) N·m)."""
    for i in range(residual.shape[0]):
        if abs(residual[i]) / th[i] > 1.0:
            return True
    return False


@kernel
def observe_and_check(
    terms: ObserverTerms,
    qd: FloatArray,
    tau: FloatArray,
    params: ObserverParams,
    state: ObserverState,
    M_out: FloatArray,
    ring: FloatArray,
    k: int,
    tau_skin: FloatArray,
    tangential: FloatArray,
    gain: FloatArray,
    lp: FloatArray,
    tan_lp: FloatArray,
    th0: FloatArray,
    u: float,
    mu: float,
    touched: bool,
    compensate: bool,
    residual: FloatArray,
    th: FloatArray,
    integrate: bool,
) -> tuple[int, bool]:
    """The collision monitor's cycle in one call (the equations are in
    :mod:`safetouch.control.behaviours.collision_reaction`); returns (the next ring
    slot, whether some |residual_i| > th_i).

    :func:`observer_step` with pinocchio's ``terms`` M, C, g, updating the observer's
    ``state`` (its residual r) — unless not ``integrate``: then ``state.residual`` already
    holds this cycle's r (an observer whose ``update`` supplies it, such as a robot's own
    external-torque estimate) and is taken as it is; ``M_out`` (n, n) C-ordered ← M(q).
    With ``compensate``, the skin compensation: ring[k] ← r, then residual ← ring[k + 1]
    (r_{k−L}); while ``touched`` or the filtered skin torque ``lp`` has not decayed: lp, tan_lp ←
    first-order filters (``gain`` K_O Δt) of τ_skin and of the tangential bound t,
    residual −= lp and
    th = th0 + u max(|τ_skin|, |lp|) + μ max(t, tan_lp); else th = th0 (all (n,); ring
    (L + 1, n)). Without: residual ← r, compared with ``th0``.
    """
    M, C, g = terms
    r = state.residual
    if integrate:
        observer_step(M, C, g, qd, tau, params, state.p0, state.integral, state.beta, r)
    n = r.shape[0]
    for i in range(n):
        for j in range(n):
            M_out[i, j] = M[j, i]
    if not compensate:
        for i in range(n):
            residual[i] = r[i]
        return k, any_above(residual, th0)
    for i in range(n):  # a loop, not ``ring[k, :] = r``: numba's broadcasting slice
        ring[k, i] = r[i]  # assignment costs ~7 s of compile here, the loop well under one
    k = (k + 1) % ring.shape[0]
    active = touched
    if not active:
        for i in range(n):
            if abs(lp[i]) > 1e-9 or tan_lp[i] > 1e-9:
                active = True
    for i in range(n):
        residual[i] = ring[k, i]
        if active:
            lp[i] += gain[i] * (tau_skin[i] - lp[i])
            tan_lp[i] += gain[i] * (tangential[i] - tan_lp[i])
            residual[i] -= lp[i]
            th[i] = (
                th0[i] + u * max(abs(tau_skin[i]), abs(lp[i])) + mu * max(tangential[i], tan_lp[i])
            )
        else:
            lp[i] = 0.0
            tan_lp[i] = 0.0
            th[i] = th0[i]
    return k, any_above(residual, th)


@warm_up_hook
def _warm_up() -> None:
    # pinocchio hands out its matrices as Fortran-ordered views, its vectors C-ordered.
    M = np.asfortranarray(np.eye(2))
    C = np.asfortranarray(np.zeros((2, 2)))
    g = np.zeros(2)
    qd = np.zeros(2)
    state = ObserverState(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    momentum_beta_into(M, C, g, qd, state.p0, state.beta)
    observer_step(M, C, g, qd, np.zeros(2), ObserverParams(np.ones(2), 1e-3), *state)
    z = np.zeros(2)
    observe_and_check(
        ObserverTerms(M, C, g), qd, np.zeros(2), ObserverParams(np.ones(2), 1e-3), state,
        np.zeros((2, 2)), np.zeros((2, 2)), 0, z, z, z, z.copy(), z.copy(), z, 0.5, 0.5, True,
        True, z.copy(), z.copy(), True,
    )  # fmt: skip
