"""The control cycle's shortcuts (issue 14) against what they replace.

The fused bounds-and-scale kernel against its numpy oracle, the exact bound that lets
joint tracking skip the re-sync forward kinematics, and M(q) computed once per cycle
and shared by the momentum observer and the speed limiter (issue 11).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_limits import step_bounds_and_scale as reference_step
from tests.control.control_helpers import CORA_Q0
from tests.control.test_collision_reaction import TorqueRobot

import safetouch
from safetouch.control import ControllerConfig, HapticController
from safetouch.control.joint_tracking import tool_reach
from safetouch.control.limits import KERNELS, joint_limits
from safetouch.jit import kernels, warm_up


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.5, 1.0]))
def test_fused_bounds_and_scale_match_the_numpy_form(seed: int, share: float) -> None:
    rng = np.random.default_rng(seed)
    n, dt = 7, 1e-3
    lower, upper = -rng.uniform(0.5, 3, n), rng.uniform(0.5, 3, n)
    vmax, amax = rng.uniform(0.5, 3, n), rng.uniform(1, 10, n)
    q = rng.uniform(lower, upper)
    qd = rng.uniform(-vmax, vmax)
    q_ik = q + rng.normal(0.0, 10 ** rng.uniform(-5, -1), n)
    lo_ref, hi_ref, s_ref = reference_step(q, qd, q_ik, dt, lower, upper, vmax, amax, share)
    warm_up(KERNELS)
    lo, hi, work = np.zeros(n), np.zeros(n), np.zeros((3, n))
    limits = joint_limits(lower, upper, vmax, amax)
    s = kernels(KERNELS).step_bounds_and_scale(q, qd, q_ik, dt, limits, share, lo, hi, work)
    np.testing.assert_array_equal(lo, lo_ref)
    np.testing.assert_array_equal(hi, hi_ref)
    assert s == s_ref


@pytest.mark.parametrize("name", ["cora", "iiwa14"])
def test_the_tool_moves_at_most_reach_times_the_joint_step(name: str) -> None:
    """|p(q + Δq) − p(q)| ≤ L Σ|Δq_j|: the bound behind skipping the re-sync FK."""
    robot = safetouch.load_robot(name)
    L = tool_reach(robot)
    rng = np.random.default_rng(1)
    q = robot.random_configuration(rng, 400)
    dq = rng.normal(0.0, 10 ** rng.uniform(-4, 0, (400, 1)), q.shape)
    moved = np.linalg.norm(robot.fk(q + dq)[:, :3, 3] - robot.fk(q)[:, :3, 3], axis=1)
    assert np.all(moved <= L * np.abs(dq).sum(axis=1) + 1e-12)
    assert 0.2 < L < 5.0  # a real arm's length, not a vacuous bound


def test_the_mass_matrix_is_computed_once_per_cycle_and_shared(cora) -> None:
    """The observer's M(q) reaches the speed limiter through the cycle: it is M at the
    measured q, and the caps are those the limiter's own crba would give."""
    cfg = ControllerConfig().with_changes(collision={"model_error": 0.0})
    ctl = HapticController(cora, cfg)
    arm = TorqueRobot(cora, CORA_Q0, ctl.dynamics, lambda q, t: np.zeros(cora.dof), ctl.dt)
    T = cora.fk(CORA_Q0)
    ctl.reset(arm.read_state())
    ctl.set_target(T[:3, 3] + np.array([0.05, -0.05, 0.03]))
    seen = []
    command = ctl.joints.command

    def spy(cycle, s):  # type: ignore[no-untyped-def]
        M = None if cycle.mass_matrix is None else cycle.mass_matrix.copy()
        seen.append((cycle.q.copy(), cycle.qd.copy(), cycle.frames.copy(), M))
        return command(cycle, s)

    ctl.joints.command = spy  # type: ignore[method-assign]
    t = 0.0
    for _ in range(30):
        t += ctl.dt
        arm.send(ctl.step(arm.read_state(), [], t))
    shared = [x for x in seen if x[3] is not None]
    assert len(shared) >= len(seen) - 1  # every cycle once the observer has started
    limiter = ctl.joints.limiter
    assert limiter is not None
    for q, qd, frames, M in shared[-3:]:
        np.testing.assert_array_equal(M, ctl.dynamics.mass_matrix(q))
        limiter._started = False  # refresh every point, with M given and without
        limiter.update(q, qd, frames, M)
        with_m = limiter.caps.copy()
        limiter._started = False
        limiter.update(q, qd, frames)
        np.testing.assert_array_equal(limiter.caps, with_m)


@pytest.mark.parametrize("scenario", ["fig8", "panda-elbow"])
def test_the_first_cycle_builds_no_entry_point(
    scenario: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Construction and ``reset`` build every kernel entry point the cycle uses
    (``safetouch.jit.entry_point`` types its example arguments with ``numba.typeof``,
    ~1 ms a kernel): none is left for the first cycles, which on a 1 kHz robot must
    answer within the period like every other."""
    import numba

    from safetouch.control import joint_tracking, redundancy
    from safetouch.control.types import JointState, SkinInput
    from safetouch.sim.runner import controller_config, known_obstacles
    from safetouch.sim.scenario import load_scenario

    # the process-wide entry points, as in a fresh process
    monkeypatch.setattr(joint_tracking, "_SCALE", [])
    monkeypatch.setattr(redundancy, "_ENTRY", [])
    sc = load_scenario(scenario)
    robot = safetouch.load_robot(sc.robot)
    cfg = controller_config(sc)
    ctl = HapticController(robot, cfg, obstacles=known_obstacles(sc))
    q = np.asarray(sc.start, float)
    ctl.reset(JointState(0.0, q, np.zeros(robot.dof)))
    hand = robot.fk(q)
    hand[:3, 3] += (0.05, 0.0, 0.0)
    ctl.set_target(hand)
    typed: list[object] = []
    real = numba.typeof
    monkeypatch.setattr(numba, "typeof", lambda *a, **k: typed.append(a) or real(*a, **k))
    dt = cfg.cycle.dt
    for k in range(5):
        ctl.step(JointState(k * dt, q, np.zeros(robot.dof)), SkinInput(k * dt), k * dt)
    assert not typed, f"{len(typed)} arguments typed in the first cycles"
