"""Whole-arm contact (issue 11): the spring-mounted person, per-body contact forces, the
unplanned-contact metrics, and the pinch scenarios with and without the collision monitor."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from safetouch.sim import ScenarioError, compute_metrics, load_scenario, run_scenario
from safetouch.sim.cycle_record import _residuals
from safetouch.sim.metrics import RunMetrics, body_peak_key, contact_metrics, metric_unit
from safetouch.sim.recording import Recording
from safetouch.sim.scenario import parse_scenario


def _recording(**kw: Any) -> Recording:
    """A hand-built recording of 10 cycles of 10 ms, one joint, two contact bodies."""
    T = 10
    t = np.arange(T) * 0.01
    base: dict[str, Any] = dict(
        scenario="hand-built",
        dt=0.01,
        t=t,
        q=np.zeros((T, 1)),
        q_cmd=np.zeros((T, 1)),
        hand=np.zeros((T, 3)),
        arm_angle=np.zeros(T),
        skin_force=np.zeros((T, 1)),
        contact_force=np.zeros(T),
        clearance=np.zeros((T, 0)),
        human=np.full((T, 3), np.nan),
        mode=np.array(["task"] * T),
        lower=np.array([-1.0]),
        upper=np.array([1.0]),
        joint_names=("j",),
        cuff_names=("c",),
        obstacles=(),
        target=None,
    )
    base.update(kw)
    return Recording(**base)


def test_first_contact_per_body_peak_and_delay_on_a_hand_built_recording() -> None:
    unplanned = np.zeros(10, bool)
    unplanned[3:] = True
    forces = np.zeros((10, 2))
    forces[3:, 0] = [5, 40, 90, 60, 20, 0, 0]
    forces[6, 1] = 12.0
    contact = forces.max(axis=1)
    events = (
        {"t": 0.02, "kind": "stop", "reason": "tracking error 0.3 rad > 0.2 rad"},
        {"t": 0.05, "kind": "stop", "reason": "collision (joints): joint 4"},
        {"t": 0.06, "kind": "resume", "reason": "collision: skin rise"},
        {"t": 0.07, "kind": "yield", "reason": "clamp released"},
    )
    rec = _recording(
        contact_bodies=("human", "box"),
        body_contact_force=forces,
        unplanned_contact=unplanned,
        contact_force=contact,
        events=events,
    )
    m = contact_metrics(rec)
    assert m["first_unplanned_contact_s"] == pytest.approx(0.03)
    assert m["unplanned_contact"] is True
    assert m["collision_detected_s"] == pytest.approx(0.05)  # not the tracking-error stop
    assert m["detection_delay_s"] == pytest.approx(0.02)
    assert m["clamp_released_s"] == pytest.approx(0.07)
    assert m["release_delay_s"] == pytest.approx(0.02)
    assert m["contact_force_after_release_n"] == pytest.approx(20.0)
    assert m["body_peak_contact_force_n"] == {"human": 90.0, "box": 12.0}
    # flattened in metrics.json, with units from the metadata
    flat = dataclasses.replace(_blank_metrics(), **m).as_dict()
    assert flat[body_peak_key("human")] == 90.0 and flat["peak_contact_force_box_n"] == 12.0
    assert "body_peak_contact_force_n" not in flat
    assert metric_unit("peak_contact_force_box_n") == "N"
    assert metric_unit("detection_delay_s") == "s"


def test_no_contact_no_detection_gives_none_not_zero() -> None:
    m = contact_metrics(_recording())
    assert m["first_unplanned_contact_s"] is None and m["unplanned_contact"] is False
    assert m["collision_detected_s"] is None and m["detection_delay_s"] is None
    assert m["clamp_released_s"] is None and m["contact_force_after_release_n"] is None
    assert m["body_peak_contact_force_n"] == {}
    # detection without any unplanned contact: no delay either
    det = _recording(events=({"t": 0.05, "kind": "stop", "reason": "collision (joints)"},))
    assert contact_metrics(det)["detection_delay_s"] is None


def _blank_metrics() -> RunMetrics:
    return RunMetrics(
        scenario="x",
        duration_s=0.1,
        target_reached=None,
        final_position_error_m=math.nan,
        ee_deviation_max_m=None,
        arm_angle_range_rad=0.0,
        min_obstacle_clearance_m=None,
        peak_contact_force_n=0.0,
        peak_skin_force_n=0.0,
        safety_events=(),
        realtime_factor=None,
        tracking_error_max_rad=0.0,
        obstacle_clearance_m={},
        min_unknown_obstacle_clearance_m=None,
        hand_displacement_m=None,
        push_direction_error_deg=None,
        safety_stop=False,
        collision_or_stop=False,
        stop_force_n=50.0,
        checks={},
    )


def test_recording_keeps_contact_arrays_and_residuals(tmp_path: Path) -> None:
    rec = _recording(
        contact_bodies=("human", "table"),
        body_contact_force=np.arange(20.0).reshape(10, 2),
        unplanned_contact=np.arange(10) > 4,
        residual=np.linspace(0, 1, 10).reshape(10, 1),
        residual_threshold=np.array([0.5]),
    )
    back = Recording.load(rec.save(tmp_path / "r"))
    assert back.contact_bodies == ("human", "table")
    np.testing.assert_array_equal(back.body_contact_force, rec.body_contact_force)
    np.testing.assert_array_equal(back.unplanned_contact, rec.unplanned_contact)
    assert back.residual is not None and back.residual_threshold is not None
    np.testing.assert_array_equal(back.residual, rec.residual)
    none = Recording.load(_recording().save(tmp_path / "n"))
    assert none.residual is None and none.residual_threshold is None


def test_residuals_are_read_from_whatever_the_controller_exposes() -> None:
    class Status:
        residual = (1.0, -2.0)
        residual_threshold = None

    class Thresholds:
        def as_array(self) -> np.ndarray:
            return np.array([3.0, 4.0])

    class Monitor:
        thresholds = Thresholds()

    class Ctl:
        status = Status()
        collision_monitor = Monitor()

    r, th = _residuals(Ctl())
    assert r is not None and th is not None
    np.testing.assert_array_equal(r, [1.0, -2.0])
    np.testing.assert_array_equal(th, [3.0, 4.0])
    assert _residuals(object()) == (None, None)


_BASE: dict[str, Any] = {
    "name": "x",
    "robot": "cora",
    "duration": 1.0,
    "start": [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0],
}


@pytest.mark.parametrize(
    ("human", "extra", "message"),
    [
        (
            {"pinch": True, "moving": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0]},
            {},
            r"human\.pinch: a hand either moves into the arm or pinches",
        ),
        (
            {"pinch": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0], "stiffness": 0.0},
            {},
            r"human\.stiffness: 0\.0 is outside \(0, .*N/m: must be positive",
        ),
        (
            {"pinch": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0], "mass": "1"},
            {},
            r"human\.mass: expected a number \(kg\)",
        ),
        (
            {"pinch": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0], "damping": -1},
            {},
            r"human\.damping: -1 is outside",
        ),
        (
            {"pinch": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0]},
            {"checks": {"safety_stop": True}, "pending": ["safety_sto"]},
            r"pending\[0\]: 'safety_sto' is not one of the \[checks\], did you mean 'safety_stop'",
        ),
        (
            {"pinch": True, "start": [0, 0.6, 0.3], "direction": [0, 1, 0]},
            {"pending": "x"},
            r"pending: expected a list of check names",
        ),
    ],
)
def test_person_fields_are_validated(
    human: dict[str, Any], extra: dict[str, Any], message: str
) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario({**_BASE, "human": human, **extra}, "mine.toml")


def test_person_defaults_and_kinds() -> None:
    sc = parse_scenario(
        {**_BASE, "human": {"pinch": True, "start": [0.0, 0.6, 0.3], "direction": [0, 1, 0]}}
    )
    h = sc.human
    assert h is not None and h.pinch and not h.scripted_press
    assert (h.stiffness, h.arm_damping, h.mass) == (2500.0, 20.0, 0.5)
    press = load_scenario("fig6").human
    assert press is not None and press.scripted_press and press.arm_damping == 30.0
    assert load_scenario("impact-stiff").human.stiffness == 75000.0  # type: ignore[union-attr]
    assert not load_scenario("pinch").pending  # the monitor meets every target


def _short(name: str, duration: float, monitor: bool = True) -> tuple[Any, RunMetrics, Recording]:
    sc = dataclasses.replace(load_scenario(name), duration=duration)
    if not monitor:  # the baseline: the joint-torque collision monitor switched off
        cfg = {**sc.config, "collision": {**sc.config.get("collision", {}), "enabled": False}}
        sc = dataclasses.replace(sc, config=cfg)
    rec = run_scenario(sc)
    return sc, compute_metrics(rec, sc), rec


def test_the_spring_person_gives_way_and_bounds_the_impact() -> None:
    """The moving hand hangs on 2500 N/m springs: hit by the forearm it is pushed back,
    the force on the robot from the person is the contact force, and it stays low."""
    _, m, rec = _short("impact", 1.3)
    d = m.as_dict()
    assert m.unplanned_contact and m.first_unplanned_contact_s is not None
    assert 0.8 < m.first_unplanned_contact_s < 1.1
    assert 20.0 < d["peak_contact_force_human_n"] < 140.0
    assert d["peak_contact_force_table_n"] == 0.0
    # the hand gave way: the fingertip is off its mocap wrist by a spring's deflection
    wrist = rec.mocap[:, 0, :]
    off = np.linalg.norm(rec.human - wrist, axis=1)
    assert off.max() > 0.005


def test_a_deliberate_press_is_not_an_unplanned_contact() -> None:
    _, m, rec = _short("fig7", 1.4)  # the press on the forearm cuff, 0.6–1.4 s
    assert m.peak_skin_force_n > 3.0
    assert not m.unplanned_contact and m.first_unplanned_contact_s is None
    assert m.as_dict()["peak_contact_force_human_n"] > 3.0
    assert not rec.unplanned_contact.any()


def test_pinch_iiwa14_squeezes_the_finger_without_a_monitor() -> None:
    """The baseline before the collision monitor: the elbow closes on the finger, the
    contact off the skin grows far above what the skin reads."""
    _, m, _ = _short("pinch-iiwa14", 2.6, monitor=False)
    d = m.as_dict()
    assert m.unplanned_contact and m.first_unplanned_contact_s is not None
    assert 1.2 < m.first_unplanned_contact_s < 1.8
    assert d["peak_contact_force_human_n"] > 140.0
    assert m.peak_skin_force_n < 0.5 * d["peak_contact_force_human_n"]
    # the monitor's checks are evaluated, and wait for it
    assert set(m.checks) >= {"collision_detected_s", "release_delay_s", "unplanned_contact"}
    assert m.checks["unplanned_contact"]


def _assert_released_within_the_limits(sc: Any, m: RunMetrics) -> None:
    """Issue 11's pinch targets: released within 0.5 s of the detection, ≤ 140 N after,
    ≤ 280 N at the peak; every check of the scenario passed, none pending."""
    assert m.release_delay_s is not None and m.release_delay_s <= 0.5, m.release_delay_s
    assert m.contact_force_after_release_n is not None
    assert m.contact_force_after_release_n <= 140.0
    assert m.peak_contact_force_n <= 280.0
    assert all(m.checks.values()), m.checks
    assert not sc.pending


def test_pinch_iiwa14_is_caught_by_the_collision_monitor() -> None:
    """With the joint-torque monitor the caught finger is detected off the skin, the
    contact stays far below the baseline's > 140 N, and the stop and the reflex retreat
    free it: released within 0.5 s of the detection, ≤ 140 N from then on (issue 11)."""
    sc, m, _ = _short("pinch-iiwa14", 2.2)
    d = m.as_dict()
    assert m.collision_detected_s is not None
    assert m.first_unplanned_contact_s is not None
    assert m.collision_detected_s - m.first_unplanned_contact_s < 0.3
    assert d["peak_contact_force_human_n"] < 140.0
    _assert_released_within_the_limits(sc, m)


def test_pinch_cora_elbow_self_motion_catches_the_finger_without_a_monitor() -> None:
    """The baseline: the elbow swings in towards CORA's torso along its circle (the hand
    held) and squeezes the finger against the torso, off the skin, far above 280 N."""
    _, m, rec = _short("pinch", 1.2, monitor=False)
    assert m.first_unplanned_contact_s is not None and 0.7 < m.first_unplanned_contact_s < 1.0
    assert m.peak_contact_force_n > 280.0
    assert m.peak_skin_force_n < 1.0  # nowhere near a cuff
    assert m.arm_angle_range_rad > 0.2
    # the hand stayed where it was: elbow self-motion, not a reach
    assert np.linalg.norm(rec.hand - rec.hand[0], axis=1).max() < 0.01


def test_pinch_cora_is_caught_by_the_collision_monitor() -> None:
    """With the joint-torque monitor the squeezed finger is detected off the skin, stopped
    and released within 0.5 s, ≤ 280 N at the peak and ≤ 140 N after (issue 11)."""
    sc, m, _ = _short("pinch", 1.5)
    assert m.collision_detected_s is not None and m.first_unplanned_contact_s is not None
    assert m.collision_detected_s - m.first_unplanned_contact_s < 0.1
    assert m.peak_skin_force_n < 1.0
    _assert_released_within_the_limits(sc, m)


def test_rotation_deviation_against_axis_angle() -> None:
    """``rotation_angle`` against rotations built from a known axis and angle (Rodrigues),
    and the run metric on a recording whose hand turns by a known angle about joint 7."""
    from safetouch.model.robot import load_robot
    from safetouch.sim.metrics import hand_rotation_deviation, rotation_angle

    rng = np.random.default_rng(16)

    def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
        k = axis / np.linalg.norm(axis)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K

    angles = np.concatenate([rng.uniform(0, math.pi, 200), [0.0, 1e-7, 1e-4, math.pi]])
    R0 = np.array([rodrigues(rng.normal(size=3), rng.uniform(0, math.pi)) for _ in angles])
    R = np.array([r0 @ rodrigues(rng.normal(size=3), a) for r0, a in zip(R0, angles, strict=True)])
    np.testing.assert_allclose(rotation_angle(R, R0), angles, atol=1e-7)
    robot = load_robot("cora")
    q = np.tile(robot.random_configuration(rng), (10, 1))
    q[:, -1] += np.linspace(0.0, 0.3, 10)  # the last joint turns the hand about its axis
    rec = _recording(q=q, q_cmd=q, lower=robot.lower, upper=robot.upper)
    assert hand_rotation_deviation(rec, robot) == pytest.approx(0.3, abs=1e-9)
    assert hand_rotation_deviation(_recording(), robot) is None  # one joint: not cora's


def test_arm_angle_rate_during_the_reach() -> None:
    """|α̇| from the target's time until the hand first arrives, on a hand-built run:
    α ramps at 2 rad/s while the hand travels (cycles 2–6), then at 9 rad/s after."""
    from safetouch.sim.metrics import REACH_TOLERANCE, reach_arm_angle_rates

    t = np.arange(10) * 0.01
    alpha = np.where(t <= 0.06, 2.0 * t, 0.12 + 9.0 * (t - 0.06))
    alpha[:2] = alpha[2]  # still before the target is set
    hand = np.zeros((10, 3))
    hand[:6, 0] = np.linspace(0.5, 0.1, 6)  # arrives at cycle 6
    target = np.zeros(3)
    rec = _recording(arm_angle=alpha, hand=hand, target=target)
    assert np.linalg.norm(hand[6] - target) <= REACH_TOLERANCE < np.linalg.norm(hand[5])
    rates = reach_arm_angle_rates(rec, target_time=0.02)
    assert rates["reach_arm_angle_rate_max_rad_s"] == pytest.approx(2.0)
    assert rates["reach_arm_angle_rate_mean_rad_s"] == pytest.approx(2.0)
    assert reach_arm_angle_rates(_recording(), 0.0)["reach_arm_angle_rate_max_rad_s"] is None
