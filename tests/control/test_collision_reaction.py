"""Whole-arm collisions in the controller: detection, category-1 stop, clamp release,
NaN torques, and the ISO/TS 15066 link speed cap (kinematic robot, no MuJoCo)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.control.control_helpers import CORA_Q0, touch

import safetouch
from safetouch.control import (
    ControllerConfig,
    HapticController,
    JointState,
    KinematicRobot,
    SkinInput,
)
from safetouch.control.power_force_limit import body_region, link_speed_caps, max_speed


class TorqueRobot(KinematicRobot):
    """A kinematic robot whose torque sensor reads what the controller's exact model
    needs for the commanded motion, minus an external torque τ_ext(q) (N·m):
    τ = M(q) q̈ + C(q, q̇) q̇ + g(q) − τ_ext(q)."""

    def __init__(self, robot, q0, dynamics, external, dt) -> None:
        super().__init__(robot, q0)
        self.dyn, self.external, self.dt = dynamics, external, dt
        self._qd_prev = np.zeros(robot.dof)
        self.nan = False

    def read_state(self) -> JointState:
        s = super().read_state()
        qdd = (s.qd - self._qd_prev) / self.dt
        tau = self.dyn.mass_matrix(s.q) @ qdd + self.dyn.bias(s.q, s.qd)
        tau = tau - self.external(s.q, s.t)
        if self.nan:
            tau[2] = np.nan
        return JointState(s.t, s.q, s.qd, tau)

    def send(self, command) -> None:
        self._qd_prev = self.read_state().qd
        super().send(command)


def _exact_controller(cora: safetouch.Robot, **collision) -> HapticController:
    cfg = ControllerConfig().with_changes(collision={"model_error": 0.0, **collision})
    return HapticController(cora, cfg)


def _run(ctl, arm, t_end, t0=0.0):
    dt = ctl.dt
    t = t0
    while t < t_end:
        t += dt
        arm.send(ctl.step(arm.read_state(), [], t))
    return t


def test_a_steady_external_torque_is_detected_and_a_clamp_released(cora) -> None:
    """A clamp on the forearm (a spring pushing joint 4 back, acting while q4 is within
    0.05 rad of where it caught the arm): detected, stopped, then the arm yields until the
    residual falls and records "clamp released"."""
    ctl = _exact_controller(cora, reaction="stop")
    q_catch = CORA_Q0.copy()

    def external(q, t):
        tau = np.zeros(cora.dof)
        if t > 0.05:
            tau[4] = (
                200.0 * max(0.0, 0.05 - abs(q[4] - q_catch[4])) * np.sign(q[4] - q_catch[4] + 1e-9)
            )
        return tau

    arm = TorqueRobot(cora, CORA_Q0, ctl.dynamics, external, ctl.dt)
    _run(ctl, arm, 0.04)
    assert not ctl.events  # exact model at rest: no residual
    _run(ctl, arm, 1.5, 0.04)
    kinds = [e.kind for e in ctl.events]
    assert kinds[0] == "stop" and ctl.events[0].reason.startswith("collision (joints): joint 4")
    assert "clamp released" in kinds, ctl.events
    released = next(e for e in ctl.events if e.kind == "clamp released")
    assert released.t < 1.0
    # The arm moved away along the external torque and the residual fell.
    q = arm.read_state().q
    assert abs(q[4] - q_catch[4]) > 0.02
    assert np.all(np.abs(ctl.state.collision.residual) < ctl.collision.thresholds.as_array())


def test_nan_in_tau_never_reaches_a_command(cora) -> None:
    ctl = _exact_controller(cora)
    arm = TorqueRobot(cora, CORA_Q0, ctl.dynamics, lambda q, t: np.zeros(cora.dof), ctl.dt)
    ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([0.1, 0.0, 0.0]))
    t = _run(ctl, arm, 0.3)
    arm.nan = True
    for _ in range(50):
        t += ctl.dt
        cmd = ctl.step(arm.read_state(), [], t)
        assert np.all(np.isfinite(cmd.q)) and np.all(np.isfinite(cmd.qd))
        arm.send(cmd)
    assert ctl.events[0].reason == "measured joint torques contain NaN or inf"


def test_without_torques_the_monitor_is_inactive(cora) -> None:
    ctl = HapticController(cora)
    arm = KinematicRobot(cora, CORA_Q0)
    ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([0.1, 0.0, 0.0]))
    _run(ctl, arm, 0.2)
    assert not ctl.events
    assert not np.any(ctl.state.collision.residual)


@pytest.mark.parametrize("region", ["hand", "chest"])
def test_the_pfl_cap_holds_on_every_link_point(cora, region) -> None:
    """With a deliberately fast hand (1.5 m/s asked), no link point of the commanded
    motion moves faster than its ISO/TS 15066 transient cap (10 % for the caps' age)."""
    cfg = ControllerConfig().with_changes(
        attractor={"speed_max": 1.5, "accel_max": 20.0, "lambda_target": 40.0, "beta1": 100.0},
        cycle={"joint_speed_share": 1.0},
        pfl={"body_region": region},
    )
    ctl = HapticController(cora, cfg)
    arm = KinematicRobot(cora, CORA_Q0)
    ctl.set_target(cora.fk(CORA_Q0)[:3, 3] + np.array([-0.15, 0.1, 0.05]))
    points = ctl.joints.limiter.points
    worst = 0.0
    t = 0.0
    for _ in range(600):
        t += ctl.dt
        s = arm.read_state()
        cmd = ctl.step(s, [], t)
        arm.send(cmd)
        caps = link_speed_caps(ctl.dynamics, cmd.q, cmd.qd, points)
        worst = max(worst, float(np.max(caps.speed / caps.v_max)))
    assert worst <= 1.1, worst
    if region == "chest":
        # The chest's cap binds (≈ 0.3 m/s at the hand) where the hand asked 1.5 m/s.
        assert max_speed(body_region("chest"), 1e9) < 0.4


@pytest.mark.parametrize("seen", [True, False])
def test_a_press_the_skin_sees_is_not_a_joint_collision_an_unseen_one_is(cora, seen) -> None:
    """A 30 N press on the upper-arm cuff, ramped in 50 ms (a hand arriving), torques the
    joints, τ_ext = J_cᵀ F; the skin reports it 4 ms late (its latency). With the skin's
    contacts the monitor stays quiet (the residual minus the filtered skin torque of the
    same instant); the same torque without a skin contact is a collision (joints)."""
    ctl = _exact_controller(cora)
    dyn, lag, t_on = ctl.dynamics, 0.004, 0.05
    cuff = next(c for c in cora.description.cuffs if c.name == "upper_arm_cuff")
    contact = touch(cora, CORA_Q0, cuff.name, np.array([0.0, 0.0, 1.0]), 1.0)

    def force(t: float) -> float:
        return 30.0 * min(max((t - t_on) / 0.05, 0.0), 1.0)

    def external(q, t):
        R = cora.joint_frames(q)[cora.link_names.index(cuff.link), :3, :3]
        J = dyn.point_jacobian(q, cuff.link, contact.point)
        return J.T @ (R @ contact.normal) * force(t)

    arm = TorqueRobot(cora, CORA_Q0, ctl.dynamics, external, ctl.dt)
    t = 0.0
    while t < 0.4:
        t += ctl.dt
        f = force(t - lag)
        skin = [dataclasses.replace(contact, force=f, stamp=t)] if seen and f > 0 else []
        arm.send(ctl.step(arm.read_state(), SkinInput(t, tuple(skin)), t))
    joints = [e for e in ctl.events if e.reason.startswith("collision (joints)")]
    if seen:
        assert not ctl.events, ctl.events
    else:
        assert joints and joints[0].t - t_on <= 0.06, ctl.events  # within the ramp + lag


def test_a_retreat_from_an_estimated_contact_moves_no_point_far(cora) -> None:
    """A torque on the trunk joint alone isolates the contact at the torso (a lower
    bound): J⁺Δx at the torso's centre of mass, near the trunk axis, would be a large
    rotation that swings the arm (in the touches sweep into an obstacle at 585 N). The
    retreat is capped so that no point moves more than 2 × ``retreat_distance`` (a bound
    over every joint's lever): here the hand moves 2.6 cm, 5.9 cm without the cap."""
    ctl = _exact_controller(cora)

    def external(q, t):
        tau = np.zeros(cora.dof)
        tau[0] = 5.0 if 0.05 < t < 0.1 else 0.0
        return tau

    arm = TorqueRobot(cora, CORA_Q0, ctl.dynamics, external, ctl.dt)
    t, hands = 0.0, []
    while t < 0.6:
        t += ctl.dt
        arm.send(ctl.step(arm.read_state(), [], t))
        hands.append(cora.fk(arm.read_state().q)[:3, 3])
    assert ctl.events and ctl.events[0].reason.startswith("collision (joints): joint 0")
    moved = np.linalg.norm(np.array(hands) - cora.fk(CORA_Q0)[:3, 3], axis=1)
    assert 0.0 < moved.max() <= 1.5 * ctl.config.collision.retreat_distance, moved.max()
