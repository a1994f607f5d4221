"""Goal motion by attractor dynamics: random reaches around known obstacles."""

from __future__ import annotations

import numpy as np
from control_helpers import make

import safetouch
from safetouch.control import ControllerConfig
from safetouch.control.attractor import HandState, hand_step, heading_rate
from safetouch.model.geometry import Sphere

N_REACHES = 30  # the 100-reach campaign: benchmarks/ (make bench)


def _scenario(robot: safetouch.Robot, rng: np.random.Generator) -> tuple:
    """Start and goal configurations a short reach apart, and a sphere in the way."""
    mid = (robot.lower + robot.upper) / 2
    half = (robot.upper - robot.lower) / 2
    while True:
        q0 = mid + rng.uniform(-0.5, 0.5, robot.dof) * half
        q0[0] = 0.0
        q1 = np.clip(q0 + rng.uniform(-0.4, 0.4, robot.dof), robot.lower, robot.upper)
        q1[0] = 0.0
        # Same IK branch, elbow and the shoulder/wrist middle joints well away from 0:
        # the reach need not pass a singularity.
        if robot.branch_of(q0) != robot.branch_of(q1):
            continue
        if min(abs(q0[[2, 6]]).min(), abs(q1[[2, 6]]).min()) < 0.3:
            continue
        if min(abs(q0[4]), abs(q1[4])) < 0.8:  # reach to spare for the detour
            continue
        p0, p1 = robot.fk(q0)[:3, 3], robot.fk(q1)[:3, 3]
        if not 0.12 < np.linalg.norm(p1 - p0) < 0.4:
            continue
        # A sphere near the middle of the straight path, pushed a little to one side.
        side = np.cross(p1 - p0, rng.normal(size=3))
        side /= np.linalg.norm(side)
        radius = rng.uniform(0.02, 0.04)
        centre = (p0 + p1) / 2 + side * rng.uniform(0.0, 0.03)
        ob = Sphere(centre, radius)
        clear = min(np.linalg.norm(p0 - centre), np.linalg.norm(p1 - centre)) - radius
        if clear > 0.06:
            return q0, robot.fk(q1), ob


def test_random_reaches_arrive_and_keep_clear() -> None:
    robot = safetouch.load_robot("cora")
    cfg = ControllerConfig().with_changes(cycle={"rate_hz": 200.0}, elbow={"interval_period": 0.05})
    margin = cfg.attractor.obstacle_margin
    rng = np.random.default_rng(11)
    errors, clearances = [], []
    for _ in range(N_REACHES):
        q0, goal, ob = _scenario(robot, rng)
        ctl, kin = make(robot, q0, cfg, obstacles=[ob])
        ctl.set_target(goal)
        # Arrived: within 0.2 mm of the goal and all but at rest (|qd| < 1e-3 rad/s: the
        # last of the motion decays a decade every ~0.8 s and never reaches qd = 0); then
        # 0.5 s more in which the hand must stay within 0.2 mm (one that drifts off after
        # arriving fails). Beyond that the old 8 s of every reach added nothing: the goal
        # is > 6 cm from the sphere, farther than the margin, so the clearance is set on
        # the way. A reach that never arrives still runs the 8 s (and fails below).
        t, worst, hold = 0.0, np.inf, -1
        for _k in range(int(8.0 / ctl.dt)):
            cmd = ctl.step(kin.read_state(), [], t)
            kin.send(cmd)
            t += ctl.dt
            p = robot.fk(cmd.q)[:3, 3]
            worst = min(worst, np.linalg.norm(p - ob.center) - ob.radius)
            error = np.linalg.norm(p - goal[:3, 3])
            if hold >= 0:
                assert error < 2e-4, f"drifted {error} m off the goal after arriving"
                hold -= 1
                if hold == 0:
                    break
            elif error < 2e-4 and np.abs(cmd.qd).max() < 1e-3:
                hold = round(0.5 / ctl.dt)
        errors.append(np.linalg.norm(robot.fk(kin.read_state().q)[:3, 3] - goal[:3, 3]))
        clearances.append(worst)
        assert not ctl.events
    errors_a, clear_a = np.array(errors), np.array(clearances)
    assert errors_a.max() <= 1e-3, f"{(errors_a > 1e-3).sum()} reaches missed: {errors_a.max()}"
    assert clear_a.min() >= margin - 1e-4, clear_a.min()
    # The obstacles were in the way: most reaches had to pass close to the margin.
    assert np.median(clear_a) < margin + 0.03


def test_obstacle_repels_the_heading() -> None:
    cfg = ControllerConfig().attractor
    x = np.zeros(3)
    h = np.array([1.0, 0.0, 0.0])
    target = np.array([1.0, 0.0, 0.0])
    # Heading straight at the target: no turn without obstacles …
    assert np.linalg.norm(heading_rate(x, h, target, [], cfg)) < 1e-12
    # … an obstacle slightly to +y turns the heading towards −y, more when closer.
    near = heading_rate(x, h, target, [Sphere([0.1, 0.02, 0.0], 0.03)], cfg)
    far = heading_rate(x, h, target, [Sphere([0.4, 0.08, 0.0], 0.03)], cfg)
    assert near[1] < 0 and far[1] < 0 and abs(near[1]) > abs(far[1])
    assert abs(near @ h) < 1e-12  # tangent to the sphere of headings


def test_speed_dynamics_bring_the_hand_to_rest_at_the_target() -> None:
    cfg = ControllerConfig().attractor
    state = HandState(np.zeros(3), np.eye(3), np.array([0.0, 1.0, 0.0]), 0.0, np.zeros(3))
    target = np.array([0.3, 0.0, 0.0])
    for _ in range(5000):
        state, v = hand_step(state, target, np.eye(3), [], cfg, 0.001)
        assert np.linalg.norm(v) <= cfg.speed_max + 1e-12
    assert np.linalg.norm(state.position - target) < 1e-9
    assert state.speed == 0.0
