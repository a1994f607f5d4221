"""Metrics of a run (``metrics.json``) and the scenario's checks.

:class:`RunMetrics` is the typed result of :func:`compute_metrics`: one frozen field per
metric, its unit in the field's metadata (``unit``, ``doc``), like the controller's
settings in :mod:`safetouch.control.config`. :meth:`RunMetrics.as_dict` gives the flat
``{name: value}`` of ``metrics.json`` (per-obstacle clearances become
``clearance_NAME_m``, per-body peak contact forces ``peak_contact_force_BODY_n``; the
optional metrics appear only when they apply), which
:func:`evaluate_checks` reads.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from safetouch.errors import ScenarioError
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot, load_robot
from safetouch.sim.recording import Recording
from safetouch.sim.runner import controller_config
from safetouch.sim.scenario import BODY_PEAK, Scenario

#: The target counts as reached below this final distance (m).
REACH_TOLERANCE = 0.005


def distance_to_path(points: FloatArray, path: FloatArray, chunk: int = 256) -> FloatArray:
    """Distance of each point to the polyline ``path`` — the one path distance of safetouch.

    Rows of ``path`` with NaN or inf are dropped; a single vertex is a point.

    Args:
        points: (N, 3) points (m).
        path: (M, 3) vertices of the polyline (m), M ≥ 1 finite rows.
        chunk: points handled at once (bounds the memory to about chunk·M·3 floats).

    Returns:
        (N,) distance of each point to the nearest point of the polyline (m).
    """
    ref = np.asarray(path, float).reshape(-1, 3)
    ref = ref[np.isfinite(ref).all(axis=1)]
    p = np.asarray(points, float).reshape(-1, 3)
    if len(ref) == 1:
        return np.asarray(np.linalg.norm(p - ref[0], axis=1))
    a, ab = ref[:-1], ref[1:] - ref[:-1]
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    out = np.empty(len(p))
    for k in range(0, len(p), chunk):
        q = p[k : k + chunk, None, :]
        s = np.clip(((q - a) * ab).sum(axis=2) / ab2, 0.0, 1.0)
        d = np.linalg.norm(q - (a + s[..., None] * ab), axis=2)
        out[k : k + chunk] = d.min(axis=1)
    return out


def _metric(unit: str, doc: str, optional: bool = False, **default: Any) -> Any:
    """A metric field: its unit ("" for none), a description, whether ``as_dict``
    leaves it out when it is None (a metric that does not apply to the scenario), and
    ``default`` / ``default_factory`` if it has one."""
    return field(metadata={"unit": unit, "doc": doc, "optional": optional}, **default)


def _or_none(unit: str, doc: str, none: str) -> Any:
    """A metric that is None where it does not apply (its default): its unit, a
    description, and when it is None (the description ends "(None: ``none``)")."""
    return _metric(unit, f"{doc} (None: {none})", default=None)


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run (the ``metrics.json`` of ``safetouch run``).

    SI units as in each field's ``metadata["unit"]`` (:func:`metric_unit`); None where a
    metric does not apply or could not be measured.
    """

    scenario: str = _metric("", "scenario name")
    duration_s: float = _metric("s", "simulated time")
    target_reached: bool | None = _metric(
        "", "final hand error ≤ REACH_TOLERANCE (None: no target)"
    )
    final_position_error_m: float = _metric(
        "m", "final distance of the hand to the target (NaN: none)"
    )
    ee_deviation_max_m: float | None = _metric(
        "m", "largest distance of the hand from its path in the reference run"
    )
    arm_angle_range_rad: float = _metric("rad", "range of the commanded arm angle α")
    min_obstacle_clearance_m: float | None = _metric(
        "m", "smallest distance of the robot to any obstacle (negative: penetration)"
    )
    peak_contact_force_n: float = _metric("N", "largest physical contact force on the robot")
    peak_skin_force_n: float = _metric("N", "largest force the skin measured on a cuff")
    safety_events: tuple[dict[str, Any], ...] = _metric("", "protective stops and resumes")
    realtime_factor: float | None = _metric("×", "simulated seconds per wall-clock second")
    tracking_error_max_rad: float = _metric("rad", "largest |measured − commanded| joint angle")
    obstacle_clearance_m: Mapping[str, float] = _metric(
        "m", "smallest clearance per obstacle (as clearance_NAME_m)"
    )
    min_unknown_obstacle_clearance_m: float | None = _metric(
        "m", "smallest clearance to the obstacles the controller does not know", optional=True
    )
    hand_displacement_m: float | None = _metric(
        "m", "hand guiding: how far the hand moved while pushed", optional=True
    )
    push_direction_error_deg: float | None = _metric(
        "°", "hand guiding: angle between the hand's motion and the push", optional=True
    )
    safety_stop: bool = _metric("", "a protective stop happened")
    collision_or_stop: bool = _metric("", "a stop, or the robot touched an unseen obstacle")
    stop_force_n: float = _metric("N", "the skin's stop threshold of the run (lowest cuff)")
    checks: Mapping[str, bool] = _metric("", "the scenario's checks, {name: passed}")
    # the contact metrics (issue 11), defaulted so that older code building one works
    first_unplanned_contact_s: float | None = _or_none(
        "s",
        "first contact of the robot with anything but the person's deliberate press on a cuff",
        "none",
    )
    unplanned_contact: bool = _metric("", "the robot touched something unplanned", default=False)
    collision_detected_s: float | None = _or_none(
        "s", "first safety event whose reason starts with 'collision'", "none"
    )
    detection_delay_s: float | None = _or_none(
        "s", "collision_detected_s − first_unplanned_contact_s", "one is missing"
    )
    clamp_released_s: float | None = _or_none("s", "first safety event 'clamp released'", "none")
    release_delay_s: float | None = _or_none(
        "s", "clamp_released_s − collision_detected_s", "one is missing"
    )
    contact_force_after_release_n: float | None = _or_none(
        "N", "largest contact force once the clamp is released", "no release"
    )
    body_peak_contact_force_n: Mapping[str, float] = _metric(
        "N",
        "largest total contact force on the robot per body it touched "
        "(as peak_contact_force_BODY_n)",
        default_factory=dict,
    )
    # issue 16
    ee_rotation_deviation_max_rad: float | None = _or_none(
        "rad",
        "largest rotation angle of the measured hand orientation (forward kinematics of "
        "the measured joints) from its orientation at the start of the run",
        "the recording's joints do not fit the scenario's robot",
    )
    trunk_range_rad: float = _metric(
        "rad",
        "range of the measured trunk angle (first prefix joint; 0 without one): the trunk "
        "rule of §2.3.3 at work",
        default=0.0,
    )
    reach_arm_angle_rate_max_rad_s: float | None = _or_none(
        "rad/s",
        "largest |α̇| of the commanded arm angle while the hand reaches: from the target's "
        "time until the hand is first within REACH_TOLERANCE of it",
        "no target",
    )
    reach_arm_angle_rate_mean_rad_s: float | None = _or_none(
        "rad/s",
        "mean |α̇| over that reach: how fast the elbow's self-motion goes while the hand moves",
        "no target",
    )
    elbow_travel_m: float = _metric(
        "m", "largest distance of the measured elbow from where it started", default=0.0
    )

    def as_dict(self) -> dict[str, Any]:
        """The flat ``{name: value}`` of ``metrics.json``, in field order."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "obstacle_clearance_m":
                out.update({f"clearance_{k}_m": v for k, v in value.items()})
            elif f.name == "body_peak_contact_force_n":
                out.update({body_peak_key(k): v for k, v in value.items()})
            elif f.name == "safety_events":
                out[f.name] = list(value)
            elif not (f.metadata["optional"] and value is None):
                out[f.name] = value
        return out

    def units(self) -> dict[str, str]:
        """``{name: unit}`` for every key of :meth:`as_dict`."""
        return {k: metric_unit(k) for k in self.as_dict()}


_UNITS = {f.name: str(f.metadata["unit"]) for f in fields(RunMetrics)}


def _is_scalar(hint: Any) -> bool:
    """Whether a field's type is a number or a bool (or one of them | None)."""
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    return all(a in (bool, int, float, type(None)) for a in args) and args != (type(None),)


_HINTS = typing.get_type_hints(RunMetrics)
#: The metrics a scenario's ``[checks]`` entry can test: every field of
#: :class:`RunMetrics` that holds a number or a bool (besides ``clearance_<obstacle>_m``
#: and ``peak_contact_force_<body>_n`` of the per-obstacle and per-body fields).
CHECK_METRICS: frozenset[str] = frozenset(
    f.name for f in fields(RunMetrics) if _is_scalar(_HINTS[f.name])
)


def metric_unit(name: str) -> str:
    """The unit of the ``metrics.json`` key ``name`` from :class:`RunMetrics`' metadata
    ("" for none or an unknown key; ``clearance_NAME_m`` is a per-obstacle clearance)."""
    if name in _UNITS:
        return _UNITS[name]
    if name.startswith("clearance_") and name.endswith("_m"):
        return _UNITS["obstacle_clearance_m"]
    if name.startswith(BODY_PEAK[0]) and name.endswith(BODY_PEAK[1]):
        return _UNITS["body_peak_contact_force_n"]
    return ""


def body_peak_key(body: str) -> str:
    """The ``metrics.json`` key of the peak contact force from ``body``
    (``peak_contact_force_BODY_n``)."""
    return f"{BODY_PEAK[0]}{body}{BODY_PEAK[1]}"


def rotation_angle(R: FloatArray, R0: FloatArray) -> FloatArray:
    """Angle of the rotation ``R0ᵀ R`` (rad, in [0, π]), accurate for small angles.

    ``‖R − R0‖_F² = 8 sin²(θ/2)`` for rotations, so θ = 2 arcsin(‖R − R0‖_F / 2√2).

    Args:
        R: (..., 3, 3) rotation matrices.
        R0: (3, 3) or (..., 3, 3) rotation matrices.

    Returns:
        (...) angles (rad).
    """
    diff = np.linalg.norm(np.asarray(R, float) - np.asarray(R0, float), axis=(-2, -1))
    out: FloatArray = 2.0 * np.arcsin(np.clip(diff / (2.0 * math.sqrt(2.0)), 0.0, 1.0))
    return out


def hand_rotation_deviation(rec: Recording, robot: Robot) -> float | None:
    """Largest angle (rad) between the hand's orientation and its orientation at the
    start, from the measured joints ``rec.q`` by ``robot.fk``; None if ``rec.q`` does not
    have one column per joint of ``robot`` or is empty."""
    q = np.asarray(rec.q, float)
    if q.ndim != 2 or q.shape[1] != robot.dof or len(q) == 0:
        return None
    R = robot.fk(q)[:, :3, :3]
    return float(rotation_angle(R, R[0]).max())


def trunk_range(rec: Recording, robot: Robot) -> float:
    """Range (rad) of the measured trunk angle ``rec.q[:, 0]``; 0 if ``robot`` has no
    prefix joint or ``rec.q`` does not fit it."""
    q = np.asarray(rec.q, float)
    if robot.n_prefix == 0 or q.ndim != 2 or q.shape[1] != robot.dof or len(q) == 0:
        return 0.0
    return float(np.ptp(q[:, 0]))


def elbow_travel(rec: Recording, robot: Robot) -> float:
    """Largest distance (m) of the measured elbow (``Robot.elbow``) from its start; 0 if
    ``rec.q`` does not fit ``robot``."""
    q = np.asarray(rec.q, float)
    if q.ndim != 2 or q.shape[1] != robot.dof or len(q) == 0:
        return 0.0
    e = robot.elbow(q)
    return float(np.linalg.norm(e - e[0], axis=-1).max())


def reach_arm_angle_rates(rec: Recording, target_time: float) -> dict[str, float | None]:
    """``reach_arm_angle_rate_max_rad_s`` and ``..._mean_rad_s``: |α̇| (rad/s, by finite
    differences of ``rec.arm_angle``) from ``target_time`` until the hand is first within
    :data:`REACH_TOLERANCE` of ``rec.target`` (or the end); None without a target or with
    fewer than two samples in that window."""
    none: dict[str, float | None] = {
        "reach_arm_angle_rate_max_rad_s": None,
        "reach_arm_angle_rate_mean_rad_s": None,
    }
    if rec.target is None or len(rec.t) < 2:
        return none
    t = np.asarray(rec.t, float)
    i0 = int(np.searchsorted(t, target_time))
    near = np.linalg.norm(np.asarray(rec.hand)[i0:] - rec.target, axis=1) <= REACH_TOLERANCE
    i1 = i0 + int(np.argmax(near)) if near.any() else len(t) - 1
    if i1 - i0 < 1:
        return none
    rate = np.abs(np.diff(np.asarray(rec.arm_angle, float)[i0 : i1 + 1]) / np.diff(t[i0 : i1 + 1]))
    return {
        "reach_arm_angle_rate_max_rad_s": float(rate.max()),
        "reach_arm_angle_rate_mean_rad_s": float(rate.mean()),
    }


def _first_event(events: tuple[dict[str, Any], ...], prefix: str) -> float | None:
    """Time of the first event whose reason starts with ``prefix`` (s), or None."""
    times = [float(e["t"]) for e in events if str(e.get("reason", "")).startswith(prefix)]
    return min(times) if times else None


def contact_metrics(rec: Recording) -> dict[str, Any]:
    """The contact metrics of a recording: ``first_unplanned_contact_s``,
    ``unplanned_contact``, ``collision_detected_s`` (the first event whose reason starts
    with ``collision``), ``detection_delay_s``, ``clamp_released_s`` (the first event
    ``clamp released``), ``release_delay_s``, ``contact_force_after_release_n`` (the largest
    ``contact_force`` from then on; None without a release) and
    ``body_peak_contact_force_n`` ({body: N} from ``rec.body_contact_force``)."""
    unplanned = np.asarray(rec.unplanned_contact, bool)
    first = float(rec.t[np.argmax(unplanned)]) if unplanned.any() else None
    detected = _first_event(rec.events, "collision")
    released = _first_event(rec.events, "clamp released")
    after = None
    if released is not None:
        tail = np.asarray(rec.contact_force)[np.asarray(rec.t) >= released]
        after = float(tail.max()) if tail.size else 0.0
    forces = np.asarray(rec.body_contact_force, float)
    peaks = {}
    if forces.ndim == 2 and forces.shape[1] == len(rec.contact_bodies):
        peaks = {
            b: float(forces[:, i].max()) if len(forces) else 0.0
            for i, b in enumerate(rec.contact_bodies)
        }
    return {
        "first_unplanned_contact_s": first,
        "unplanned_contact": first is not None,
        "collision_detected_s": detected,
        "detection_delay_s": detected - first
        if detected is not None and first is not None
        else None,
        "clamp_released_s": released,
        "release_delay_s": released - detected
        if released is not None and detected is not None
        else None,
        "contact_force_after_release_n": after,
        "body_peak_contact_force_n": peaks,
    }


def compute_metrics(
    rec: Recording, scenario: Scenario, reference: Recording | None = None
) -> RunMetrics:
    """The issue's metrics (and a few more) of a recording.

    ``ee_deviation_max_m`` is the hand's largest distance from the path it took in
    ``reference`` (the same scenario with no touch and no unseen obstacle), or, without
    one, from ``rec.reference_hand``.
    """
    hand = rec.hand
    final_err = float(np.linalg.norm(hand[-1] - rec.target)) if rec.target is not None else math.nan
    ref_path = reference.hand if reference is not None else rec.reference_hand
    deviation = None
    if ref_path is not None and len(ref_path) > 1:
        deviation = float(distance_to_path(hand, ref_path).max())
    clearances = {ob.name: float(rec.clearance[:, k].min()) for k, ob in enumerate(rec.obstacles)}
    unknown = [k for k, ob in enumerate(rec.obstacles) if not ob.known]
    min_clear = float(rec.clearance.min()) if rec.clearance.size else None
    min_unknown = float(rec.clearance[:, unknown].min()) if unknown else None
    displacement = direction_error = None
    if scenario.human is not None and not scenario.human.moving and scenario.target is None:
        # Hand guiding: how far and which way the hand went while pushed.
        h = scenario.human
        t0, t1 = h.press_start, h.press_start + 2 * h.ramp + h.hold
        i0 = int(np.searchsorted(rec.t, t0))
        i1 = min(int(np.searchsorted(rec.t, t1)), len(rec.t) - 1)
        d = hand[i1] - hand[i0]
        push = np.asarray(h.direction, float)
        push /= np.linalg.norm(push)
        displacement = float(np.linalg.norm(d))
        if displacement > 1e-9:
            cos = np.clip(d @ push / displacement, -1, 1)
            direction_error = float(np.degrees(np.arccos(cos)))
    stop = any(e["kind"] == "stop" for e in rec.events)
    clear = min_unknown if unknown else min_clear
    cfg = controller_config(scenario)
    robot = load_robot(scenario.robot)
    rates = reach_arm_angle_rates(rec, scenario.target_time)
    m = RunMetrics(
        scenario=rec.scenario,
        duration_s=rec.duration_s,
        target_reached=bool(final_err <= REACH_TOLERANCE) if rec.target is not None else None,
        final_position_error_m=final_err,
        ee_deviation_max_m=deviation,
        arm_angle_range_rad=float(np.ptp(rec.arm_angle)) if len(rec.arm_angle) else 0.0,
        min_obstacle_clearance_m=min_clear,
        peak_contact_force_n=float(rec.contact_force.max()) if len(rec.contact_force) else 0.0,
        peak_skin_force_n=float(rec.skin_force.max()) if rec.skin_force.size else 0.0,
        safety_events=tuple(rec.events),
        realtime_factor=rec.duration_s / rec.wall_time_s if rec.wall_time_s > 0 else None,
        tracking_error_max_rad=float(np.abs(rec.q - rec.q_cmd).max()),
        obstacle_clearance_m=clearances,
        min_unknown_obstacle_clearance_m=min_unknown,
        hand_displacement_m=displacement,
        push_direction_error_deg=direction_error,
        safety_stop=stop,
        collision_or_stop=bool(stop or (clear is not None and clear <= 0.0)),
        stop_force_n=min(cfg.stop_force_for(c) for c in rec.cuff_names),
        checks={},
        **contact_metrics(rec),
        ee_rotation_deviation_max_rad=hand_rotation_deviation(rec, robot),
        trunk_range_rad=trunk_range(rec, robot),
        reach_arm_angle_rate_max_rad_s=rates["reach_arm_angle_rate_max_rad_s"],
        reach_arm_angle_rate_mean_rad_s=rates["reach_arm_angle_rate_mean_rad_s"],
        elbow_travel_m=elbow_travel(rec, robot),
    )
    checks = evaluate_checks(m.as_dict(), scenario.checks, scenario.source)
    return dataclasses.replace(m, checks=checks)


def evaluate_checks(
    metrics: RunMetrics | Mapping[str, Any], checks: Mapping[str, Any], source: str = "<scenario>"
) -> dict[str, bool]:
    """``{name: passed}`` for the scenario's checks (``{min = …}``, ``{max = …}`` or a bool).

    A check of a metric that is missing, None or NaN fails (unless it asks for exactly
    that bool).

    Raises:
        ScenarioError: a rule is neither a bool nor a ``{min, max}`` table (``source``, the
            scenario file, names it).
    """
    if isinstance(metrics, RunMetrics):
        metrics = metrics.as_dict()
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
            raise ScenarioError(
                source, f"checks.{name}", f"expected a bool or {{min, max}}, got {rule!r}"
            )
    return out


def measure(
    rec: Recording, scenario: Scenario, reference: Recording | None
) -> tuple[Recording, RunMetrics]:
    """A run's recording with the reference path in it (``rec.reference_hand``, saved with
    the recording; ``metrics.json`` holds metrics only) and its metrics; ``reference`` as
    :func:`~safetouch.sim.runner.reference_run` gives it."""
    if reference is not None:
        rec = dataclasses.replace(rec, reference_hand=reference.hand)
    return rec, compute_metrics(rec, scenario, reference)
