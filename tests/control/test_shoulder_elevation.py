"""The shoulder elevation γ of cora9 (control.behaviours.shoulder_elevation, issue 16)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from control_helpers import make, run

import safetouch
from safetouch.control import ControllerConfig
from safetouch.control.behaviours.shoulder_elevation import (
    ShoulderElevation,
    follow_rate,
    target_elevation,
)

CORA9_Q0 = np.array([0.0, 0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0])


def test_target_elevation_is_the_angle_above_the_horizontal_seen_from_the_axis() -> None:
    """Against spherical coordinates: a target at elevation ε and azimuth φ around a
    horizontal axis turned by β about z (the trunk) is seen at ε, whatever the target's
    offset along the axis."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        beta, eps = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5)
        axis = np.array([math.cos(beta), math.sin(beta), 0.0])
        out = np.array([-math.sin(beta), math.cos(beta), 0.0])  # z × axis
        point = rng.normal(size=3)
        dist, along = rng.uniform(0.1, 2.0), rng.normal()
        target = point + dist * (math.cos(eps) * out + math.sin(eps) * np.array([0, 0, 1.0]))
        got = target_elevation(axis, point, target + along * axis)
        assert got == pytest.approx(eps, abs=1e-9)


def test_follow_rate_is_bounded_and_brakes_to_the_aim() -> None:
    dt = 0.002
    angle, rate = 0.0, 0.0
    rates = []
    for _ in range(3000):
        rate = follow_rate(0.5 - angle, rate, 2.0, 0.15, 0.3, dt)
        rates.append(rate)
        angle += rate * dt
    r = np.array(rates)
    assert np.abs(r).max() <= 0.15 + 1e-12
    assert np.abs(np.diff(r)).max() <= 0.3 * dt + 1e-12
    assert abs(angle - 0.5) < 1e-3 and abs(rate) < 1e-3


def test_the_shoulder_lifts_an_elbow_that_would_meet_the_table() -> None:
    """An elbow below ``elbow_min_z``: γ rises until the elbow is back above it, the hand
    held in place; with the rule off γ stays at 0 and the elbow stays low."""
    robot = safetouch.load_robot("cora9")
    low = float(robot.elbow(CORA9_Q0)[2]) + 0.02  # the elbow starts 2 cm too low
    T0 = robot.fk(CORA9_Q0)
    for enabled in (True, False):
        cfg = ControllerConfig().with_changes(
            shoulder={"enabled": enabled, "elbow_min_z": low, "high_share": 0.0},
            cycle={"rate_hz": 500.0},
        )
        ctl, kin = make(robot, CORA9_Q0, cfg)
        assert any(isinstance(b, ShoulderElevation) and b.active == enabled for b in ctl.behaviours)
        cmds, _ = run(robot, ctl, kin, 3.0 if enabled else 0.5)
        q = cmds[-1].q
        gamma = np.array([c.q[1] for c in cmds])
        if not enabled:
            assert np.all(gamma == 0.0)
            continue
        assert robot.elbow(q)[2] >= low - 2e-3
        assert 0.05 < gamma[-1] <= robot.upper[1]
        assert np.abs(np.diff(gamma)).max() <= 0.15 * ctl.dt + 1e-9  # rate_max
        hand = robot.fk(np.array([c.q for c in cmds]))[:, :3, 3]
        assert np.linalg.norm(hand - T0[:3, 3], axis=1).max() < 1e-4
