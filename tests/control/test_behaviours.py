"""Elbow self-motion and hand guiding under touch (kinematic robot)."""

from __future__ import annotations

import numpy as np
import reference_redundancy
from control_helpers import CORA_Q0, forearm_push, make, run, touch

import safetouch
from safetouch.control import ControllerConfig
from safetouch.model.lie import log_so3


def _tangent(robot: safetouch.Robot, q: np.ndarray) -> np.ndarray:
    return reference_redundancy.circle_geometry(robot.arm_points(q))[2]


def test_tangent_points_towards_increasing_arm_angle(cora: safetouch.Robot) -> None:
    """The drive's tangent t = ρ × u must match the IK's α convention."""
    rng = np.random.default_rng(0)
    for q in cora.random_configuration(rng, 50):
        pts = cora.arm_points(q)
        if reference_redundancy.circle_geometry(pts)[3] < 0.05:
            continue
        T = cora.fk(q)
        a = cora.arm_angle(q)
        try:
            q2 = cora.ik(T, a + 1e-4, prefix=q[:1], near=q, within_limits=False)
        except safetouch.SafetouchError:
            continue
        moved = cora.elbow(q2) - cora.elbow(q)
        assert moved @ _tangent(cora, q) > 0


def test_upper_arm_push_moves_the_elbow_not_the_hand(cora: safetouch.Robot) -> None:
    ctl, kin = make(cora, CORA_Q0)
    T0 = cora.fk(CORA_Q0)
    a0 = ctl.arm_angle

    def push(t: float, q: np.ndarray) -> list:
        if t < 1.0:
            return [touch(cora, q, "upper_arm_cuff", _tangent(cora, q), 10.0, stamp=t)]
        return []

    cmds, _ = run(cora, ctl, kin, 2.5, push)
    Q = np.array([c.q for c in cmds])
    T = cora.fk(Q)
    # α moved by ≥ 20° in the 1 s of pushing …
    alpha_1s = cora.arm_angle(Q[999])
    assert abs(np.degrees(alpha_1s - a0)) >= 20.0
    # … while the hand stayed put (≤ 0.1 mm, ≤ 1 mrad) the whole time, release included.
    assert np.linalg.norm(T[:, :3, 3] - T0[:3, 3], axis=-1).max() <= 1e-4
    rot = np.linalg.norm(log_so3(np.swapaxes(T[:, :3, :3], -1, -2) @ T0[:3, :3]), axis=-1)
    assert rot.max() <= 1e-3
    # After release the elbow slows to a stop within the joints' acceleration limits …
    alpha_rest = cora.arm_angle(Q[1500])
    assert abs(alpha_rest - alpha_1s) < np.radians(10.0)
    # … and then keeps the posture it was given (no drift back to where it started).
    assert abs(cora.arm_angle(Q[-1]) - alpha_rest) < np.radians(0.1)
    assert np.abs(cmds[-1].qd).max() < 1e-6
    assert not ctl.events


def test_preferred_shift_moves_the_elbow_to_the_new_posture_hand_held(
    cora: safetouch.Robot,
) -> None:
    """``elbow.preferred_shift``: α relaxes from the start's α to α + shift by itself
    (a scripted self-motion), the hand stays; 0 keeps the start posture exactly."""
    cfg = ControllerConfig().with_changes(elbow={"preferred_shift": -0.3})
    ctl, kin = make(cora, CORA_Q0, cfg)
    T0 = cora.fk(CORA_Q0)
    a0 = ctl.arm_angle
    cmds, _ = run(cora, ctl, kin, 2.0)
    Q = np.array([c.q for c in cmds])
    assert cora.arm_angle(Q[200]) < a0 - 0.01  # moving within 0.2 s
    assert abs(cora.arm_angle(Q[-1]) - (a0 - 0.3)) < 0.01
    assert np.linalg.norm(cora.fk(Q)[:, :3, 3] - T0[:3, 3], axis=-1).max() <= 1e-4
    assert not ctl.events
    still, kin0 = make(cora, CORA_Q0)
    cmds0, _ = run(cora, still, kin0, 0.2)
    assert np.abs(cmds0[-1].q - CORA_Q0).max() < 1e-12


def test_push_against_the_tangent_reverses_the_elbow(cora: safetouch.Robot) -> None:
    ctl, kin = make(cora, CORA_Q0)
    a0 = ctl.arm_angle
    run(
        cora,
        ctl,
        kin,
        0.5,
        lambda t, q: [touch(cora, q, "upper_arm_cuff", -_tangent(cora, q), 10.0, stamp=t)],
    )
    assert ctl.arm_angle < a0 - np.radians(5)


def test_forearm_push_guides_the_hand_along_the_force(cora: safetouch.Robot) -> None:
    ctl, kin = make(cora, CORA_Q0)
    T0 = cora.fk(CORA_Q0)
    # Perpendicular to the forearm at the start, so the cuff can push exactly this way.
    fore_axis = cora.wrist_centre(CORA_Q0) - cora.elbow(CORA_Q0)
    direction = np.cross(fore_axis, [0.0, 0.0, 1.0])
    direction = np.cross(direction, fore_axis) + 0.5 * np.cross(fore_axis, [0, 0, 1.0])
    direction /= np.linalg.norm(direction)
    push, applied = forearm_push(cora, direction, 10.0, until=1.0)

    cmds, _ = run(cora, ctl, kin, 1.5, push)
    T = cora.fk(np.array([c.q for c in cmds]))
    moved = T[999, :3, 3] - T0[:3, 3]
    assert np.linalg.norm(moved) >= 0.05
    # The hand moved along the force the person applied (its mean direction; the cuff
    # turns a little with the forearm as the hand moves) …
    mean_force = np.mean(applied, axis=0)
    cos = moved @ mean_force / np.linalg.norm(moved) / np.linalg.norm(mean_force)
    assert np.degrees(np.arccos(cos)) <= 5.0
    # … and that force pointed where the person pushed.
    assert np.degrees(np.arccos(applied[0] @ direction)) < 1.0
    # Orientation held while guiding.
    rot = np.linalg.norm(log_so3(T[:1000, :3, :3].swapaxes(-1, -2) @ T0[:3, :3]), axis=-1)
    assert rot.max() <= 1e-3
    # After release the hand stays where it was left (default: hold).
    assert np.linalg.norm(T[-1, :3, 3] - T[-200, :3, 3]) < 1e-4
    assert ctl.status().mode == "hold"


def test_guiding_then_resume_returns_to_the_task(cora: safetouch.Robot) -> None:
    cfg = ControllerConfig().with_changes(guiding={"resume_task": True})
    ctl, kin = make(cora, CORA_Q0, cfg)
    goal = cora.fk(CORA_Q0)[:3, 3] + np.array([0.05, -0.05, 0.0])
    ctl.set_target(goal)
    run(
        cora,
        ctl,
        kin,
        0.5,
        lambda t, q: [touch(cora, q, "forearm_cuff", np.array([0, 0, 1.0]), 12.0, stamp=t)],
    )
    assert ctl.status().mode == "guiding"
    run(cora, ctl, kin, 6.0, t0=0.5)
    assert np.linalg.norm(cora.fk(kin.read_state().q)[:3, 3] - goal) < 1e-3
