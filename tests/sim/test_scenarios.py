"""The MuJoCo closed loop: scenarios load, step without warnings, and meet their checks."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

import safetouch
from safetouch.sim import (
    ScenarioError,
    available_scenarios,
    compute_metrics,
    load_scenario,
    parse_scenario,
    run_scenario,
)
from safetouch.sim.metrics import RunMetrics
from safetouch.sim.world import build_world


def test_shipped_scenarios() -> None:
    assert {"fig6", "fig7", "fig8", "impact", "shoulder"} <= set(available_scenarios())
    s = load_scenario("fig8-no-human")
    assert s.human is None and s.checks == {"collision_or_stop": True}
    ref = load_scenario("fig8").reference()
    assert ref.human is None and all(o.known for o in ref.obstacles)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "x", "duration": 1.0}, "start"),
        ({"name": "x", "duration": 1.0, "start": [0.0], "speed": 1}, "speed: unknown field"),
        ({"name": "x", "duration": -1.0, "start": [0.0]}, r"duration: -1.0 is outside"),
        ({"name": "x", "duration": 1.0, "start": [0.0], "target": [0, 1]}, "target: expected 3"),
        (
            {
                "name": "x",
                "duration": 1.0,
                "start": [0.0],
                "obstacles": [{"kind": "cube", "a": [0, 0, 0], "radius": 0.1}],
            },
            "kind",
        ),
    ],
)
def test_bad_scenarios_name_the_field(data: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data, "mine.toml")


def test_unknown_scenario(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'fig9'"):
        load_scenario("fig9")
    (tmp_path / "bad.toml").write_text("name = [")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(tmp_path / "bad.toml")


@pytest.mark.parametrize("name", ["fig6", "fig7", "fig8", "impact"])
def test_every_world_steps_without_warnings(name: str) -> None:
    robot = safetouch.load_robot("cora")
    sc = load_scenario(name)
    world = build_world(robot, sc)
    d = mujoco.MjData(world.model)
    d.qpos[world.robot_qpos] = sc.start
    for _ in range(500):
        mujoco.mj_step(world.model, d)
    assert not np.any(d.warning.number)
    # The cuffs are contact geoms of the robot, the obstacles are in the world.
    assert len(world.cuff_geoms) == 2 and len(world.obstacle_geoms) == len(sc.obstacles)


def _run(name: str, reference: bool = True) -> RunMetrics:
    sc = load_scenario(name)
    rec = run_scenario(sc)
    ref = run_scenario(sc.reference()) if reference and sc.target is not None else None
    return compute_metrics(rec, sc, ref)


def test_fig6_elbow_moves_hand_keeps_its_path() -> None:
    m = _run("fig6")
    assert m.checks == {
        "ee_deviation_max_m": True,
        "arm_angle_range_rad": True,
        "ee_rotation_deviation_max_rad": True,
    }
    assert m.ee_deviation_max_m <= 0.002 and m.arm_angle_range_rad >= 0.5
    assert m.ee_rotation_deviation_max_rad is not None and m.ee_rotation_deviation_max_rad < 0.01
    assert m.target_reached and not m.safety_events
    assert m.stop_force_n > 0 and m.as_dict()["ee_deviation_max_m"] == m.ee_deviation_max_m
    assert m.peak_skin_force_n > 5.0  # the push went through the skin chain


def test_fig7_hand_follows_the_forearm_push() -> None:
    m = _run("fig7")
    assert m.hand_displacement_m >= 0.05 and m.push_direction_error_deg <= 10.0
    assert all(m.checks.values())


def test_fig8_touch_avoids_the_unseen_obstacle() -> None:
    """In the paper's order (issue 16, item 2): [A] the reach is under way, [B]-[C] the
    person lifts the elbow while the hand keeps reaching, [D] the hand reaches the object
    and the gripper closes on it."""
    from safetouch.report.storyboard import story_events
    from safetouch.sim.world import FINGER_TRAVEL, build_world

    sc = load_scenario("fig8")
    rec = run_scenario(sc)
    m = compute_metrics(rec, sc, run_scenario(sc.reference()))
    assert m.target_reached
    assert m.min_unknown_obstacle_clearance_m > 0.0
    assert m.ee_deviation_max_m <= 0.005
    assert all(m.checks.values()) and "ee_rotation_deviation_max_rad" in m.checks
    # the elbow's self-motion proceeds while the hand moves
    assert m.reach_arm_angle_rate_mean_rad_s >= 0.1 and m.arm_angle_range_rad >= 0.5
    events = story_events(rec)
    assert events is not None, "fig8 does not show the paper's order"
    b, c = events[1], events[2]  # the touch begins; the elbow is lifted most
    speed = np.linalg.norm(np.diff(rec.hand, axis=0), axis=1) / rec.dt
    assert speed[b:c].min() > 0.02  # the hand moves all through the push
    fingers = list(build_world(safetouch.load_robot("cora"), sc).gripper_qpos)
    assert np.all(rec.qpos[: c + 1, fingers] < 1e-3)  # open until the hand arrives …
    assert np.all(rec.qpos[-1, fingers] > 0.9 * FINGER_TRAVEL)  # … then closed on the object
    # Without the person the upper arm meets the obstacle and the arm stops before 3.4 s
    # (test_collision_loop checks when): the rest of the 6 s run adds nothing here.
    bare = replace(load_scenario("fig8-no-human"), duration=3.4)
    baseline = compute_metrics(run_scenario(bare), bare, None)
    assert baseline.collision_or_stop
    assert baseline.min_unknown_obstacle_clearance_m < m.min_unknown_obstacle_clearance_m


def test_trunk_turns_the_shoulder_toward_a_far_object() -> None:
    """The trunk rule in MuJoCo: beyond reach at the start's trunk angle, reached after
    the trunk turns (issue 16, item 1)."""
    m = _run("trunk", reference=False)
    assert all(m.checks.values()) and m.checks.keys() >= {"trunk_range_rad", "target_reached"}
    assert m.trunk_range_rad > 1.0 and not m.safety_events


def test_shoulder_elevation_keeps_the_arm_off_full_stretch() -> None:
    """cora9 reaches a high object (issue 16, item 3): the shoulder lifts (γ) while the
    hand reaches, so the arm arrives with its elbow bent; with the shoulder held level the
    same hand pose has the arm at full stretch (the closed form's elbow angle)."""
    sc = load_scenario("shoulder")
    robot = safetouch.load_robot("cora9")
    rec = run_scenario(sc, robot=robot)
    m = compute_metrics(rec, sc, None)
    assert all(m.checks.values()) and m.target_reached and not m.safety_events
    gamma = rec.q[:, 1]
    assert abs(gamma[0]) < 1e-6 and 0.3 < gamma[-1] <= robot.upper[1]
    T = robot.fk(rec.q[-1])
    bent = float(robot.redundancy_circle(T, prefix=rec.q[-1, :2]).cos_elbow[0])
    level = float(robot.redundancy_circle(T, prefix=[rec.q[-1, 0], 0.0]).cos_elbow[0])
    # the elbow's bend: ≥ 45° with the rule; ≤ 25° (nearly straight) had γ stayed at 0
    assert bent < np.cos(np.radians(45.0)) and level > np.cos(np.radians(25.0))
    assert abs(rec.q[-1, list(rec.joint_names).index("elbow")]) > np.radians(45.0)


def test_impact_stops_the_arm_below_the_iso_limit() -> None:
    m = _run("impact", reference=False)
    assert m.safety_stop
    stop = next(e for e in m.safety_events if e["kind"] == "stop")
    assert "forearm_cuff" in stop["reason"]
    # ISO/TS 15066 quasi-static limit for the hand: 140 N.
    assert m.peak_contact_force_n < 140.0
    assert all(m.checks.values())


def test_randomised_touches_keep_limits_and_raise_nothing() -> None:
    """Random touch place, force and timing on short runs of fig6."""
    base = load_scenario("fig6")
    rng = np.random.default_rng(3)
    robot = safetouch.load_robot("cora")
    cuffs = set()
    for k in range(12):
        h = replace(
            base.human,
            cuff=str(rng.choice(["upper_arm_cuff", "forearm_cuff"])),
            direction=tuple(rng.normal(size=3)),
            along=float(rng.uniform(0.1, 0.9)),
            force=float(rng.uniform(2.0, 25.0)),
            press_start=float(rng.uniform(0.4, 0.7)),
            hold=float(rng.uniform(0.05, 0.3)),
        )
        cuffs.add(h.cuff)
        sc = replace(base, human=h, duration=1.0, name=f"random{k}")
        # The touch is drawn anew each run; the board's seed (its variation and noise)
        # cycles through three: each new seed fits the board's calibration, half a
        # 1 s run's CPU, and the touches, not the noise, are what is randomised here.
        rec = run_scenario(sc, seed=k % 3, robot=robot)
        assert np.all(rec.q_cmd >= robot.lower - 1e-9) and np.all(rec.q_cmd <= robot.upper + 1e-9)
        assert np.all(rec.q >= robot.lower - 0.01) and np.all(rec.q <= robot.upper + 0.01)
        assert np.isfinite(rec.q).all()
        split = rec.wall_split_s  # the stages account for the loop's wall time
        assert min(split.values()) >= 0.0 and split["physics"] > 0 and split["controller"] > 0
        assert sum(split.values()) == pytest.approx(rec.wall_time_s, rel=1e-6)
    assert cuffs == {"upper_arm_cuff", "forearm_cuff"}  # both cuffs were pressed


def test_the_person_presses_on_the_cuff_surface_along_the_push() -> None:
    """The scripted spot (scalar arithmetic) against its vector form, over random poses."""
    from safetouch.sim.human import HumanScript

    robot = safetouch.load_robot("cora")
    sc = load_scenario("fig6")
    world = build_world(robot, sc)
    d = mujoco.MjData(world.model)
    human = HumanScript(sc.human, robot, world)
    c = human.cuff
    assert c is not None
    rng = np.random.default_rng(5)
    for q in robot.random_configuration(rng, 20):
        d.qpos[world.robot_qpos] = q
        mujoco.mj_forward(world.model, d)
        spot, inward = human._spot(d)
        R = d.xmat[human._body].reshape(3, 3)
        d_link = R.T @ human.direction
        n = d_link - (d_link @ c.axis) * c.axis
        n /= np.linalg.norm(n)
        p_link = c.origin + sc.human.along * c.length * c.axis - c.radius * n
        np.testing.assert_allclose(spot, R @ p_link + d.xpos[human._body], atol=1e-12)
        np.testing.assert_allclose(inward, R @ n, atol=1e-12)
        assert float(inward @ human.direction) > 0.0  # pushing into the cuff, not away
