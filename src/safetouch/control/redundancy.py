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
from collections.abc import Sequence

import numpy as np

from safetouch.control.config import ElbowConfig
from safetouch.control.limits import braking_speed_scalar
from safetouch.model.lie import FloatArray, cross, norm3
from safetouch.skin.cuff import BaseContact

TWO_PI = 2.0 * math.pi


def circle_geometry(points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Axis u, centre c, tangent t (for increasing α) and radius r of the elbow circle.

    Args:
        points: (3, 3) shoulder centre, elbow, wrist centre (m, base frame).
    """
    s, e, w = points
    sw = w - s
    u = sw / norm3(sw)
    c = s + float((e - s) @ u) * u
    radial = e - c
    r = norm3(radial)
    if r < 1e-9:
        return u, c, np.zeros(3), 0.0
    return u, c, cross(radial / r, u), r


def touch_drive(
    contacts: Sequence[BaseContact], points: FloatArray, cfg: ElbowConfig
) -> tuple[float, bool]:
    """α̇ (rad/s) from upper-arm contacts and whether any tangential push is felt."""
    if not contacts:
        return 0.0, False
    s, e, _ = points
    _, _, t, r = circle_geometry(points)
    if r < 1e-6:
        return 0.0, False
    se = e - s
    L2 = float(se @ se)
    rate = 0.0
    felt = False
    for c in contacts:
        ft = float(c.force_vector @ t)
        if abs(ft) <= cfg.deadband:
            continue
        felt = True
        ft -= math.copysign(cfg.deadband, ft)
        frac = min(1.0, max(0.0, float((c.point - s) @ se) / L2))
        rate += cfg.admittance * frac * ft / r
    return rate, felt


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


def arm_angle_rate(
    alpha: float,
    alpha_pref: float,
    drive: float | None,
    arc: tuple[float, float] | None,
    cfg: ElbowConfig,
) -> float:
    """α̇ (rad/s), saturated at ``rate_max``; ``drive`` None means not touched."""
    if drive is None:
        rate = -cfg.lambda_preferred * math.sin(alpha - alpha_pref)
    else:
        rate = drive
    if arc is not None and math.isfinite(arc[0]):
        lo, hi = arc
        rate += cfg.repel_strength * (
            _bump(alpha - lo, cfg.repel_range) - _bump(hi - alpha, cfg.repel_range)
        )
    return max(-cfg.rate_max, min(cfg.rate_max, rate))


def _bump(d: float, width: float) -> float:
    """Repellor profile: 1 at an edge, falling to 0 at ``width`` inside (C¹, compact)."""
    x = max(0.0, 1.0 - max(d, 0.0) / width)
    return x * x


def limit_rate(
    rate: float,
    rate_prev: float,
    alpha: float,
    arc: tuple[float, float] | None,
    cfg: ElbowConfig,
    dt: float,
    rate_cap: float = math.inf,
    accel_cap: float = math.inf,
) -> float:
    """Limit |α̇| and α̈ and brake before the arc's edges (minus the margin).

    ``rate_cap`` and ``accel_cap`` come from the joints (what ∂q/∂α lets them follow);
    the arm angle slows down smoothly instead of stopping dead at a forbidden sector, so
    the joints can follow and the hand stays still.
    """
    a = min(cfg.accel_max, accel_cap)
    rate = min(max(rate, -rate_cap), rate_cap)
    rate = min(max(rate, rate_prev - a * dt), rate_prev + a * dt)
    if arc is not None and math.isfinite(arc[0]):
        lo, hi = arc[0] + cfg.boundary_margin, arc[1] - cfg.boundary_margin
        up = braking_speed_scalar(hi - alpha, a, dt)
        down = braking_speed_scalar(alpha - lo, a, dt)
        rate = min(max(rate, -down), up)
    return rate


def clamp_to_arc(alpha: float, arc: tuple[float, float] | None, margin: float) -> float:
    """Keep α at least ``margin`` inside its arc (its middle if the arc is narrower)."""
    if arc is None or not math.isfinite(arc[0]):
        return alpha
    lo, hi = arc[0] + margin, arc[1] - margin
    if lo > hi:
        return (arc[0] + arc[1]) / 2.0
    return min(max(alpha, lo), hi)
