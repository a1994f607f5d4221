"""The command limiter: properties over random sequences (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from safetouch.control.limits import (
    braking_speed,
    feasible_scale,
    limit_velocity,
    stopping_velocity,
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


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_wanted_velocities_never_break_a_limit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4
    lower, upper = -rng.uniform(0.5, 3, n), rng.uniform(0.5, 3, n)
    vmax, amax = rng.uniform(0.5, 3, n), rng.uniform(1, 10, n)
    q = rng.uniform(lower, upper)
    qd = np.zeros(n)
    for _ in range(2000):
        want = rng.normal(0, 5, n) if rng.random() < 0.9 else rng.normal(0, 500, n)
        new = limit_velocity(q, qd, want, DT, lower, upper, vmax, amax)
        assert np.all(np.abs(new) <= vmax + 1e-12)
        assert np.all(np.abs(new - qd) <= amax * DT * (1 + 1e-9) + 1e-15)
        q = q + new * DT
        assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12)
        qd = new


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
