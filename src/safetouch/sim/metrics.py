"""Metrics of a run (``metrics.json``) and the scenario's checks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safetouch.model.lie import FloatArray
from safetouch.sim.recording import Recording
from safetouch.sim.scenario import Scenario

#: The target counts as reached below this final distance (m).
REACH_TOLERANCE = 0.005


def distance_to_path(points: FloatArray, path: FloatArray) -> FloatArray:
    """Distance of each point (N, 3) to the polyline ``path`` (M, 3) (m)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    out = np.empty(len(points))
    for k, p in enumerate(points):
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / L2, 0.0, 1.0)
        closest = a + t[:, None] * ab
        out[k] = float(np.sqrt(np.min(np.sum((closest - p) ** 2, axis=1))))
    return out


def compute_metrics(
    rec: Recording, scenario: Scenario, reference: Recording | None = None
) -> dict[str, Any]:
    """The issue's metrics (and a few more) of a recording.

    ``ee_deviation_max_m`` is the hand's largest distance from the path it took in
    ``reference`` (the same scenario with no touch and no unseen obstacle).
    """
    hand = rec.hand
    final_err = float(np.linalg.norm(hand[-1] - rec.target)) if rec.target is not None else math.nan
    m: dict[str, Any] = {
        "scenario": rec.scenario,
        "duration_s": rec.duration_s,
        "target_reached": bool(final_err <= REACH_TOLERANCE) if rec.target is not None else None,
        "final_position_error_m": final_err,
        "ee_deviation_max_m": None,
        "arm_angle_range_rad": float(np.ptp(rec.arm_angle)) if len(rec.arm_angle) else 0.0,
        "min_obstacle_clearance_m": float(rec.clearance.min()) if rec.clearance.size else None,
        "peak_contact_force_n": float(rec.contact_force.max()) if len(rec.contact_force) else 0.0,
        "peak_skin_force_n": float(rec.skin_force.max()) if rec.skin_force.size else 0.0,
        "safety_events": list(rec.events),
        "realtime_factor": rec.duration_s / rec.wall_time_s if rec.wall_time_s > 0 else None,
        "tracking_error_max_rad": float(np.abs(rec.q - rec.q_cmd).max()),
    }
    if reference is not None and len(reference.hand) > 1:
        m["ee_deviation_max_m"] = float(distance_to_path(hand, reference.hand).max())
    for k, ob in enumerate(rec.obstacles):
        m[f"clearance_{ob.name}_m"] = float(rec.clearance[:, k].min())
    unknown = [k for k, ob in enumerate(rec.obstacles) if not ob.known]
    if unknown:
        m["min_unknown_obstacle_clearance_m"] = float(rec.clearance[:, unknown].min())
    if scenario.human is not None and not scenario.human.moving and scenario.target is None:
        # Hand guiding: how far and which way the hand went while pushed.
        h = scenario.human
        t0, t1 = h.press_start, h.press_start + 2 * h.ramp + h.hold
        i0 = int(np.searchsorted(rec.t, t0))
        i1 = min(int(np.searchsorted(rec.t, t1)), len(rec.t) - 1)
        d = hand[i1] - hand[i0]
        push = np.asarray(h.direction, float)
        push /= np.linalg.norm(push)
        n = float(np.linalg.norm(d))
        m["hand_displacement_m"] = n
        m["push_direction_error_deg"] = (
            float(np.degrees(np.arccos(np.clip(d @ push / n, -1, 1)))) if n > 1e-9 else None
        )
    m["safety_stop"] = any(e["kind"] == "stop" for e in rec.events)
    clear = m["min_unknown_obstacle_clearance_m"] if unknown else m["min_obstacle_clearance_m"]
    m["collision_or_stop"] = bool(m["safety_stop"] or (clear is not None and clear <= 0.0))
    m["checks"] = evaluate_checks(m, scenario.checks)
    return m


def evaluate_checks(metrics: dict[str, Any], checks: dict[str, Any]) -> dict[str, bool]:
    """``{name: passed}`` for the scenario's checks (``{min = …}``, ``{max = …}`` or a bool)."""
    out: dict[str, bool] = {}
    for name, rule in checks.items():
        v = metrics.get(name)
        if isinstance(rule, bool):
            out[name] = v is rule or v == rule
        elif isinstance(rule, dict):
            ok = v is not None and not (isinstance(v, float) and math.isnan(v))
            if ok and "min" in rule:
                ok = v >= rule["min"]
            if ok and "max" in rule:
                ok = v <= rule["max"]
            out[name] = bool(ok)
        else:
            raise ValueError(f"check {name!r}: expected a bool or {{min, max}}, got {rule!r}")
    return out
