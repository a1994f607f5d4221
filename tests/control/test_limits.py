"""The command limiter: properties over random sequences (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_limits import braking_speed

from safetouch.control.limits import (
    braking_speed_scalar,
    feasible_scale,
    limit_velocity,
    stopping_velocity,
    track,
    velocity_bounds,
)

DT = 0.001


@given(st.floats(0.0, 2.0), st.floats(0.1, 20.0))
def test_braking_from_the_braking_speed_stops_within_the_distance(d: float, a: float) -> None:
    v = float(braking_speed(np.array([d]), np.array([a]), DT)[0])
    travelled = 0.0
    while v > 0:
        travelled += v * DT
        v = max(0.0, v - a * DT)
    assert travelled <= d + 1e-9


@given(st.floats(0.0, 2.0), st.floats(0.1, 20.0), st.sampled_from([1e-4, 1e-3, 5e-3]))
def test_braking_kernel_matches_the_numpy_curve(d: float, a: float, dt: float) -> None:
    expected = float(braking_speed(np.array([d]), np.array([a]), dt)[0])
    assert braking_speed_scalar(d, a, dt) == pytest.approx(expected, rel=1e-12, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_wanted_velocities_never_break_a_limit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4
    lower, upper = -rng.uniform(0.5, 3, n), rng.uniform(0.5, 3, n)
    vmax, amax = rng.uniform(0.5, 3, n), rng.uniform(1, 10, n)
    steps = 2000
    qs, qds = np.empty((steps + 1, n)), np.empty((steps + 1, n))  # checked at the end
    qs[0], qds[0] = rng.uniform(lower, upper), 0.0
    for k in range(steps):
        want = rng.normal(0, 5, n) if rng.random() < 0.9 else rng.normal(0, 500, n)
        qds[k + 1] = limit_velocity(qs[k], qds[k], want, DT, lower, upper, vmax, amax)
        qs[k + 1] = qs[k] + qds[k + 1] * DT
    assert np.all(np.abs(qds) <= vmax + 1e-12)
    assert np.all(np.abs(np.diff(qds, axis=0)) <= amax * DT * (1 + 1e-9) + 1e-15)
    assert np.all(qs >= lower - 1e-12) and np.all(qs <= upper + 1e-12)


def test_stopping_velocity_reaches_zero_in_bounded_time() -> None:
    qd = np.array([1.5, -2.0, 0.0])
    a = np.array([3.0, 4.0, 5.0])
    steps = 0
    while np.any(qd):
        qd = stopping_velocity(qd, DT, a)
        steps += 1
    assert steps * DT <= np.max(np.array([1.5, 2.0, 0.0]) / a) + DT


def test_feasible_scale() -> None:
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    assert feasible_scale(np.array([0.5, -0.2]), lo, hi) == 1.0
    assert feasible_scale(np.array([2.0, 0.0]), lo, hi) == 0.5
    # Must keep moving (cannot slow down that fast): s > 1.
    assert feasible_scale(np.array([0.5, 0.0]), np.array([0.8, -1.0]), hi) == 1.6


def _velocity_bounds_numpy(q, qd_prev, dt, lower, upper, v_max, a_max):  # type: ignore[no-untyped-def]
    """The documented constraints in array form: the oracle for the compiled kernel."""
    safe_hi = np.minimum(np.minimum(v_max, braking_speed(upper - q, a_max, dt)), (upper - q) / dt)
    safe_lo = np.maximum(np.maximum(-v_max, -braking_speed(q - lower, a_max, dt)), (lower - q) / dt)
    acc_lo, acc_hi = qd_prev - a_max * dt, qd_prev + a_max * dt
    lo, hi = np.maximum(safe_lo, acc_lo), np.minimum(safe_hi, acc_hi)
    pick = np.where(acc_lo > safe_hi, safe_hi, safe_lo)
    conflict = lo > hi
    return np.where(conflict, pick, lo), np.where(conflict, pick, hi)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_velocity_bounds_match_the_array_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 8
    lower, upper = -rng.uniform(0.5, 3, n), rng.uniform(0.5, 3, n)
    vmax, amax = rng.uniform(0.5, 3, n), rng.uniform(1, 10, n)
    q = rng.uniform(lower, upper)
    q[0] = upper[0]  # on a limit
    qd = rng.normal(0, 2, n)  # often off the braking curve: conflicts happen
    dt = float(rng.choice([1e-3, 2e-3, 4e-3]))
    lo, hi = velocity_bounds(q, qd, dt, lower, upper, vmax, amax)
    lo_ref, hi_ref = _velocity_bounds_numpy(q, qd, dt, lower, upper, vmax, amax)
    np.testing.assert_allclose(lo, lo_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, hi_ref, rtol=0, atol=1e-12)
    assert np.all(lo <= hi)


def test_track_reaches_a_still_target_without_overshoot() -> None:
    n = 3
    lower, upper, amax = np.full(n, -3.0), np.full(n, 3.0), np.full(n, 5.0)
    vmax = np.full(n, 2.0)
    q, qd = np.zeros(n), np.zeros(n)
    goal = np.array([1.0, -0.5, 0.0])
    for _ in range(3000):
        lo, hi = velocity_bounds(q, qd, DT, lower, upper, vmax, amax)
        out = track(q, goal, np.zeros(n), lo, hi, lower, upper, amax, DT)
        assert out is not None
        q, qd, held_back = out
        assert held_back == pytest.approx(np.max(np.abs(q - goal)), abs=1e-15)
        assert np.all(np.sign(goal - q) * np.sign(goal) >= 0)  # never past the goal
    # the braking curve is 0 within a·dt²/8 of the goal: the last bit is never closed
    np.testing.assert_allclose(q, goal, rtol=0, atol=5.0 * DT * DT / 8.0 + 1e-12)


def test_track_refuses_a_non_finite_target() -> None:
    z, o = np.zeros(2), np.ones(2)
    assert track(z, np.array([0.1, np.nan]), z, -o, o, -o, o, o, DT) is None
    assert track(z, z, np.array([np.inf, 0.0]), -o, o, -o, o, o, DT) is None


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_feasible_scale_is_admissible_and_closest_to_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 1, 8) * (rng.random(8) < 0.8)
    lo = -rng.uniform(0.1, 2, 8) + rng.normal(0, 0.2, 8) * (rng.random() < 0.3)
    hi = lo + rng.uniform(0.0, 3, 8)
    s = feasible_scale(v, lo, hi)
    grid = np.linspace(0.0, 2.0, 20001)
    ok = np.all((grid[:, None] * v >= lo - 1e-12) & (grid[:, None] * v <= hi + 1e-12), axis=1)
    if ok.any():
        assert np.all(s * v >= lo - 1e-9) and np.all(s * v <= hi + 1e-9)
        assert abs(s - 1.0) <= np.min(np.abs(grid[ok] - 1.0)) + 1e-4
    else:
        assert 0.0 <= s <= 2.0
