"""Protective stop, watchdog, bad input and limits (kinematic robot)."""

from __future__ import annotations

import numpy as np
import pytest
from control_helpers import CORA_Q0, make, run, touch

import safetouch
from safetouch.control import (
    ControllerConfig,
    HapticController,
    JointState,
    KinematicRobot,
    SkinInput,
    TargetError,
)


def _moving(cora: safetouch.Robot) -> tuple:
    """A controller whose hand is on its way to a target 20 cm off."""
    ctl, kin = make(cora, CORA_Q0)
    ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([0.0, -0.2, 0.05]))
    _, t = run(cora, ctl, kin, 0.4)
    assert np.abs(kin.read_state().qd).max() > 0.05
    return ctl, kin, t


def _standstill_time(cmds: list, dt: float) -> float:
    moving = [i for i, c in enumerate(cmds) if np.any(c.qd)]
    return (moving[-1] + 1) * dt if moving else 0.0


def test_hard_contact_stops_within_the_stop_time(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    q_hit = kin.read_state().q

    def hit(tt: float, q: np.ndarray) -> list:
        return [touch(cora, q, "forearm_cuff", np.array([0, 0, -1.0]), 100.0, stamp=tt)]

    cmds, t = run(cora, ctl, kin, 1.0, hit, t0=t)
    assert ctl.events[0].kind == "stop" and "100.0 N" in ctl.events[0].reason
    assert _standstill_time(cmds, ctl.dt) <= ctl.config.safety.stop_time
    assert np.all(cmds[-1].qd == 0) and ctl.status().mode == "stopped"
    # Standstill is held, and a resume is refused while the contact persists.
    ctl.resume()
    cmds, t = run(cora, ctl, kin, 0.2, hit, t0=t)
    assert all(not np.any(c.qd) for c in cmds)
    assert [e.kind for e in ctl.events] == ["stop"]
    # Released + resume → moving again, recorded with its reason.
    cmds, t = run(cora, ctl, kin, 0.3, t0=t)
    assert ctl.events[-1].kind == "resume" and "released" in ctl.events[-1].reason
    assert np.linalg.norm(kin.read_state().q - q_hit) > 0.0


def test_fast_force_rise_is_a_collision(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    t_start = t

    def ramp(tt: float, q: np.ndarray) -> list:
        f = min(40.0, 4000.0 * (tt - t_start))  # 40 N in 10 ms: below stop_force, too fast
        return [touch(cora, q, "upper_arm_cuff", np.array([0, 0, 1.0]), f, stamp=tt)]

    run(cora, ctl, kin, 0.1, ramp, t0=t)
    assert ctl.events and "rising" in ctl.events[0].reason


def test_slow_gesture_does_not_stop(cora: safetouch.Robot) -> None:
    ctl, kin = make(cora, CORA_Q0)

    def ramp(tt: float, q: np.ndarray) -> list:
        f = min(20.0, 40.0 * tt)  # 20 N over half a second: a gesture
        return [touch(cora, q, "upper_arm_cuff", np.array([0, 0, 1.0]), f, stamp=tt)]

    run(cora, ctl, kin, 1.0, ramp)
    assert not ctl.events


def test_touch_on_a_fast_moving_link_is_a_collision(cora: safetouch.Robot) -> None:
    cfg = ControllerConfig().with_changes(safety={"moving_link_speed": 0.05})
    ctl, kin = make(cora, CORA_Q0, cfg)
    ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([0.0, -0.2, 0.05]))
    _, t = run(cora, ctl, kin, 0.5)
    run(
        cora,
        ctl,
        kin,
        0.01,
        lambda tt, q: [touch(cora, q, "forearm_cuff", np.array([0, 0, 1.0]), 10.0, stamp=tt)],
        t0=t,
    )
    assert ctl.events and "moving at" in ctl.events[0].reason


def test_watchdog_stops_when_frames_stop(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    last = t

    def stale(tt: float, q: np.ndarray) -> SkinInput:
        return SkinInput(stamp=last if tt > last + 0.002 else tt)

    cmds, _ = run(cora, ctl, kin, 0.6, stale, t0=t)
    ev = ctl.events[0]
    assert "skin frames missing" in ev.reason
    # > 3 periods of 1 ms: stopped on the 4th missing millisecond, not before.
    assert 0.003 < ev.t - last <= 0.0045
    assert _standstill_time(cmds, ctl.dt) <= ctl.config.safety.stop_time


def test_pad_fault_stops(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    run(
        cora,
        ctl,
        kin,
        0.01,
        lambda tt, q: SkinInput(stamp=tt, faults=("forearm_cuff pad 3: open electrode",)),
        t0=t,
    )
    assert "open electrode" in ctl.events[0].reason


@pytest.mark.parametrize("where", ["point", "normal", "force"])
def test_nan_in_a_contact_never_reaches_a_command(cora: safetouch.Robot, where: str) -> None:
    ctl, kin, t = _moving(cora)

    def bad(tt: float, q: np.ndarray) -> list:
        c = touch(cora, q, "upper_arm_cuff", np.array([0, 0, 1.0]), 5.0, stamp=tt)
        if where == "force":
            return [type(c)(c.cuff, c.link, c.point, c.normal, float("nan"), c.pad, c.stamp)]
        arr = np.array(getattr(c, where))
        arr[1] = np.nan
        kw = {"point": c.point, "normal": c.normal, where: arr}
        return [type(c)(c.cuff, c.link, kw["point"], kw["normal"], c.force, c.pad, c.stamp)]

    cmds, _ = run(cora, ctl, kin, 0.6, bad, t0=t)
    assert all(np.isfinite(c.q).all() and np.isfinite(c.qd).all() for c in cmds)
    assert "NaN" in ctl.events[0].reason
    assert _standstill_time(cmds, ctl.dt) <= ctl.config.safety.stop_time


def test_nan_state_or_target(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    with pytest.raises(TargetError):
        ctl.set_target([0.3, np.nan, 0.2])
    with pytest.raises(TargetError):
        ctl.set_target(np.eye(3))
    s = kin.read_state()
    bad = JointState(s.t, np.where(np.arange(8) == 2, np.nan, s.q), s.qd)
    cmd = ctl.step(bad, [], t)
    assert np.isfinite(cmd.q).all() and "NaN" in ctl.events[0].reason


def test_auto_resume_after_hold_time(cora: safetouch.Robot) -> None:
    cfg = ControllerConfig().with_changes(safety={"resume_hold_time": 0.5})
    ctl, kin = make(cora, CORA_Q0, cfg)
    hit = [touch(cora, CORA_Q0, "forearm_cuff", np.array([0, 0, 1.0]), 80.0)]
    _, t = run(cora, ctl, kin, 0.05, lambda tt, q: hit)
    assert ctl.status().mode in ("stopped", "stopping")
    _, t = run(cora, ctl, kin, 0.4, t0=t)
    assert ctl.events[-1].kind == "stop"
    run(cora, ctl, kin, 0.2, t0=t)
    assert ctl.events[-1].kind == "resume" and "0.5 s" in ctl.events[-1].reason


def test_tracking_error_stops(cora: safetouch.Robot) -> None:
    ctl, kin = make(cora, CORA_Q0)
    s = kin.read_state()
    ctl.step(JointState(0.0, s.q + 0.5, s.qd), [], 0.0)
    assert "tracking error" in ctl.events[0].reason


def test_deterministic(cora: safetouch.Robot) -> None:
    def once() -> np.ndarray:
        ctl, kin = make(cora, CORA_Q0)
        ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([0.05, -0.1, 0.05]))
        cmds, _ = run(
            cora,
            ctl,
            kin,
            0.5,
            lambda tt, q: (
                [touch(cora, q, "upper_arm_cuff", np.array([0, 0, 1.0]), 6.0, stamp=tt)]
                if tt > 0.2
                else []
            ),
        )
        return np.array([c.q for c in cmds])

    np.testing.assert_array_equal(once(), once())


def test_random_cycles_never_exceed_a_limit(cora: safetouch.Robot) -> None:
    """2.4·10⁴ cycles (96 episodes of 250) of random targets, contacts, faults, dropouts
    and NaN: every command stays inside position, velocity and acceleration limits and is
    finite. (4·10⁴ added nothing the check below does not ask for: each episode kind
    drawn at least three times, more than 20 stops and resumes — 28 of each here.)"""
    rng = np.random.default_rng(7)
    cfg = ControllerConfig().with_changes(safety={"resume_hold_time": 0.05})
    ctl, kin = make(cora, CORA_Q0, cfg)
    lower, upper = cora.lower, cora.upper
    vmax, amax = cora.velocity_limit, cora.acceleration_limit
    dt = ctl.dt
    t = 0.0
    cuffs = [c.name for c in cora.description.cuffs]
    n_cycles = 24_000
    drawn: dict[str, int] = {}
    # every command, checked against the limits at the end (one array test, not 4·10⁴)
    qs, qds = np.empty((n_cycles, cora.dof)), np.empty((n_cycles + 1, cora.dof))
    qds[0] = 0.0
    stamp = 0.0
    scenario, cuff, direction, force = "none", cuffs[0], np.ones(3), 0.0
    for k in range(n_cycles):
        if k % 250 == 0:
            # A new episode: target, and what the skin does for the next 250 ms.
            target = cora.fk(cora.random_configuration(rng))[:3, 3]
            if rng.random() < 0.05:
                target = target.copy()
                target[0] = np.nan
            try:
                ctl.set_target(target)
            except TargetError:
                pass
            scenario = str(
                rng.choice(
                    ["none", "light", "hard", "nan", "fault", "dropout"],
                    p=[0.45, 0.3, 0.1, 0.05, 0.05, 0.05],
                )
            )
            drawn[scenario] = drawn.get(scenario, 0) + 1
            cuff, direction = str(rng.choice(cuffs)), rng.normal(size=3)
            force = float(rng.uniform(2, 15) if scenario == "light" else rng.uniform(40, 120))
        s = kin.read_state()
        contacts = []
        if scenario in ("light", "hard", "nan"):
            f = np.nan if scenario == "nan" and rng.random() < 0.1 else force
            contacts = [touch(cora, s.q, cuff, direction, f, stamp=t)]
        if scenario != "dropout" or rng.random() < 0.5:
            stamp = t
        faults = ("pad 0: stuck channel",) if scenario == "fault" else ()
        cmd = ctl.step(s, SkinInput(stamp, tuple(contacts), faults), t)
        qs[k], qds[k + 1] = cmd.q, cmd.qd
        kin.send(cmd)
        t += dt
    assert np.isfinite(qs).all() and np.isfinite(qds).all()
    assert np.all(qs >= lower - 1e-12) and np.all(qs <= upper + 1e-12)
    assert np.all(np.abs(qds) <= vmax + 1e-12)
    worst_acc = float(np.max(np.abs(np.diff(qds, axis=0)) / (amax * dt)))
    assert worst_acc <= 1.0 + 1e-9
    kinds = [e.kind for e in ctl.events]
    assert kinds.count("stop") > 20 and kinds.count("resume") > 20  # both were exercised
    assert len(drawn) == 6 and min(drawn.values()) >= 3, drawn  # and every episode kind


def test_position_target_before_the_first_cycle_keeps_the_orientation(
    cora: safetouch.Robot,
) -> None:
    kin = KinematicRobot(cora, CORA_Q0)
    ctl = HapticController(cora)
    goal = cora.fk(CORA_Q0)[:3, 3] + np.array([0.03, 0.0, 0.0])
    ctl.set_target(goal)  # not reset yet: orientation comes from the first state
    run(cora, ctl, kin, 3.0)
    T = cora.fk(kin.read_state().q)
    np.testing.assert_allclose(T[:3, 3], goal, atol=1e-3)
    np.testing.assert_allclose(T[:3, :3], cora.fk(CORA_Q0)[:3, :3], atol=1e-6)


def test_clear_target_holds_the_pose(cora: safetouch.Robot) -> None:
    ctl, kin, t = _moving(cora)
    ctl.clear_target()
    _, t = run(cora, ctl, kin, 1.0, t0=t)
    assert ctl.status().mode == "hold" and ctl.target is None
    p = cora.fk(kin.read_state().q)[:3, 3]
    run(cora, ctl, kin, 0.3, t0=t)
    assert np.linalg.norm(cora.fk(kin.read_state().q)[:3, 3] - p) < 1e-9


def test_unreachable_target_is_refused_saying_by_how_much(cora: safetouch.Robot) -> None:
    from safetouch.errors import UnreachableError

    ctl, kin = make(cora, CORA_Q0)
    reach = cora.description.upper_arm_length + cora.description.forearm_length
    shoulder = cora.shoulder_centre(CORA_Q0)
    far = shoulder + np.array([0.0, 0.0, reach + cora.description.hand_length + 0.5])
    goal = cora.fk(CORA_Q0)[:3, 3] + np.array([0.03, 0.0, 0.0])
    ctl.set_target(goal)
    with pytest.raises(TargetError, match=r"out of reach by \d+\.\d+ m") as err:
        ctl.set_target(far)
    assert isinstance(err.value, UnreachableError) and err.value.distance > 0.2
    np.testing.assert_allclose(ctl.target[:3, 3], goal)  # the old target stays
    # Before the first state the check waits for reset, which drops the target.
    fresh = HapticController(cora)
    fresh.set_target(far)
    with pytest.raises(UnreachableError):
        fresh.reset(kin.read_state())
    assert fresh.target is None


@pytest.mark.parametrize(
    ("joint", "q", "qd", "why"),
    [
        (2, np.nan, 0.0, "NaN or inf"),
        (5, 0.0, np.inf, "NaN or inf"),
        (0, 10.0, 0.0, "position outside"),
        (7, -10.0, 0.0, "position outside"),
        (3, 0.0, -100.0, "velocity outside"),
    ],
)
def test_kinematic_robot_refuses_a_bad_command(
    cora: safetouch.Robot, joint: int, q: float, qd: float, why: str
) -> None:
    """The ideal robot's one combined limit test still names each kind of bad command
    and keeps its last state."""
    from safetouch.control.types import JointCommand
    from safetouch.errors import CommandRejectedError

    kin = KinematicRobot(cora, CORA_Q0)
    bad_q, bad_qd = CORA_Q0.copy(), np.zeros(cora.dof)
    bad_q[joint] += q
    bad_qd[joint] = qd
    with pytest.raises(CommandRejectedError, match=why):
        kin.send(JointCommand(0.001, bad_q, bad_qd))
    np.testing.assert_array_equal(kin.read_state().q, CORA_Q0)
    kin.send(JointCommand(0.001, CORA_Q0, np.zeros(cora.dof)))  # a good one passes


def test_a_robot_without_limits_still_refuses_inf(cora: safetouch.Robot) -> None:
    """Built in code with infinite limits, the ideal robot's one comparison would pass
    ±inf (inf ≤ inf): it checks finiteness as well."""
    import copy

    from safetouch.control.types import JointCommand
    from safetouch.errors import CommandRejectedError

    free = copy.copy(cora)
    free.lower = np.full(cora.dof, -np.inf)
    free.upper = np.full(cora.dof, np.inf)
    free.velocity_limit = np.full(cora.dof, np.inf)
    kin = KinematicRobot(free, CORA_Q0)
    for q, qd in ((np.inf, 0.0), (-np.inf, 0.0), (0.0, np.inf), (np.nan, 0.0)):
        bad_q, bad_qd = CORA_Q0.copy(), np.zeros(cora.dof)
        bad_q[2] += q
        bad_qd[2] = qd
        with pytest.raises(CommandRejectedError, match="NaN or inf"):
            kin.send(JointCommand(0.001, bad_q, bad_qd))
    kin.send(JointCommand(0.001, CORA_Q0 + 10.0, np.full(cora.dof, 50.0)))  # no limit: passes
