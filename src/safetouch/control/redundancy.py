"""Elbow self-motion: the arm angle α as a behavioural variable (paper §3).

    α̇ = drive from upper-arm contacts            (while touched)
       − λ_pref sin(α − α_pref)                   (otherwise: keep the preferred posture)
       + λ_rep [ρ(α − a) − ρ(b − α)]              (repellors at the edges a, b of the
                                                   feasible interval that holds α)

with ρ(d) = (1 − d/w)² for d < w, else 0: the repellors act only within ``repel_range``
w of an edge, so far from every constraint the posture stays exactly where it is left.

The drive: a contact force F at a point p of the upper arm moves the elbow along its
circle. With s the shoulder centre, e the elbow, u the shoulder→wrist unit vector and
ρ = (e − c)/r the radial unit vector of the circle (centre c, radius r), the elbow's
tangent for increasing α is t = ρ × u. The share of the push the elbow feels is the
contact's fraction along the upper arm, f = clip((p − s)·(e − s)/|e − s|², 0, 1), so

    α̇_touch = k · f · (F·t) / r      (k: elbow admittance, m/(N·s)),

with a deadband on |F·t|. Moving α at a fixed hand pose is null-space motion: the hand
does not move. When the person lets go, α_pref takes the value α has then, so the arm
keeps the posture it was given unless a repellor pushes it away.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from safetouch.jit import entry_point, kernels
from safetouch.model.lie import FloatArray

if TYPE_CHECKING:
    from safetouch.control.redundancy_kernels import ElbowParams
    from safetouch.control.state import ControllerState
    from safetouch.model.robot import Robot
    from safetouch.model.srs import ArmParams

KERNELS = "safetouch.control.redundancy_kernels"
"""The compiled step of α (warmed up by ``HapticController.reset``)."""

TWO_PI = 2.0 * math.pi


def merge_wrap(intervals: FloatArray) -> list[tuple[float, float]]:
    """Join the two pieces of an arc split at ±π: (k, 2) → k' arcs, ends may exceed π.

    Returns Python floats: the callers run every control cycle on a handful of arcs.
    """
    iv = [(a, b) for a, b in np.asarray(intervals, dtype=float).reshape(-1, 2).tolist()]
    if len(iv) >= 2 and iv[0][0] <= -math.pi + 1e-12 and iv[-1][1] >= math.pi - 1e-12:
        return [*iv[1:-1], (iv[-1][0], iv[0][1] + TWO_PI)]
    return iv


def containing_arc(intervals: FloatArray, alpha: float) -> tuple[float, float] | None:
    """The feasible arc around α as unwrapped bounds lo ≤ α ≤ hi, or None.

    A full circle gives (−inf, inf).
    """
    for a, b in merge_wrap(intervals):
        if b - a >= TWO_PI - 1e-9:
            return (-math.inf, math.inf)
        k = math.floor((alpha - a) / TWO_PI)
        lo = a + k * TWO_PI
        if lo <= alpha <= lo + (b - a):
            return (lo, lo + (b - a))
    return None


def nearest_feasible(intervals: FloatArray, alpha: float) -> float | None:
    """The feasible α closest to α (unwrapped near α), or None if nothing is feasible."""
    best, best_d = None, math.inf
    for a, b in merge_wrap(intervals):
        mid = (a + b) / 2.0
        k = round((alpha - mid) / TWO_PI)
        a2, b2 = a + k * TWO_PI, b + k * TWO_PI
        cand = min(max(alpha, a2), b2)
        if abs(cand - alpha) < best_d:
            best, best_d = cand, abs(cand - alpha)
    return best


def alpha_step(
    s: ControllerState,
    frames: FloatArray,
    pushes: tuple[FloatArray, FloatArray],
    arc: tuple[float, float] | None,
    rate_in: float,
    T_des: FloatArray,
    arm: ArmParams,
    share: float,
    params: ElbowParams,
) -> None:
    """One cycle of α: updates ``s.alpha``, ``s.alpha_rate``, ``s.alpha_pref`` and
    ``s.settling`` (compiled: :func:`~safetouch.control.redundancy_kernels.alpha_step`).

    On its feasible arc (``arc`` not None): the touch drive of the ``pushes`` (points and
    forces, each (k, 3) m and N, base frame, on the upper arm whose shoulder, elbow and
    wrist come from the link ``frames``), else — just released (``settling``: α̇ brakes
    to rest, and the posture where it stops becomes α_pref) or untouched — the preferred
    posture; plus the repellors at the arc's edges, saturated at ``rate_max``. Off every
    arc the rate is ``rate_in`` (towards the nearest arc). Then the joints' caps:
    |α̇| ≤ min_j ``share``·v_j / |∂q_j/∂α| and |α̈| ≤ min_j a_j / (2 |∂q_j/∂α|), with
    ∂q/∂α a finite difference of the closed-form IK at ``T_des`` (branch nearest
    ``s.q_ik``, trunk ``s.prefix`` held; ``share`` is half the speed share the hand
    leaves); then |α̈| ≤ ``accel_max``, braking before the arc's edges minus
    ``boundary_margin``, and the clamp inside that margin.

    Every array is C-ordered float64 (the cycle's own: not checked).
    """
    lo, hi = arc if arc is not None else (0.0, 0.0)
    args = (
        frames, pushes[0], pushes[1], float(s.alpha), float(s.alpha_pref),
        float(s.alpha_rate), bool(s.settling), arc is not None, float(lo), float(hi),
        float(rate_in), T_des, s.prefix, s.q_ik, arm, float(share), params,
    )  # fmt: skip
    if not _ENTRY:  # numba's dispatch costs more than the step (``jit.entry_point``)
        _ENTRY.append(entry_point(kernels(KERNELS).alpha_step, *args))
    s.alpha, s.alpha_rate, s.alpha_pref, s.settling = _ENTRY[0](*args)


_ENTRY: list[Callable[..., tuple[float, float, float, bool]]] = []
"""The kernel's compiled entry point for the cycle's argument types, once built."""


def prime_alpha_step(robot: Robot, arm: ArmParams, params: ElbowParams) -> None:
    """Build :func:`alpha_step`'s entry point (once per process) with arguments of the
    cycle's types — the robot's reference pose, no pushes — so that the first cycle does
    not pay for numba's typing of them (~1 ms; ``ElbowMotion.prime``)."""
    if _ENTRY:
        return
    n, p = robot.dof, robot.description.n_prefix
    T = np.array(robot.description.T_base_tool_ref, dtype=float)
    none = np.zeros((0, 3))
    frames = np.ascontiguousarray(np.broadcast_to(np.eye(4), (n, 4, 4)))
    args = (
        frames, none, none.copy(), 0.0, 0.0, 0.0, False, True, -math.pi, math.pi, 0.0,
        T, np.zeros(p), np.zeros(n), arm, 0.5, params,
    )  # fmt: skip
    _ENTRY.append(entry_point(kernels(KERNELS).alpha_step, *args))
