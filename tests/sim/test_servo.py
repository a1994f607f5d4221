"""The simulated robot's compiled servo arithmetic equals its numpy formulation."""

from __future__ import annotations

import numpy as np
import pytest
from reference_servo import accumulate as accumulate_numpy
from reference_servo import saturate as saturate_numpy
from reference_servo import servo_error as servo_error_numpy

from safetouch import jit

KERNELS = "safetouch.sim.servo_kernels"


def _vector(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """Random values of mixed magnitudes, with exact zeros, -0.0 and NaN among them."""
    v = rng.normal(0.0, scale, n) * 10.0 ** rng.integers(-6, 4, n)
    v[rng.random(n) < 0.1] = 0.0
    v[rng.random(n) < 0.05] = -0.0
    v[rng.random(n) < 0.05] = np.nan
    return v


def test_servo_error_and_saturation_equal_the_numpy_formulation() -> None:
    jit.warm_up(KERNELS)
    k = jit.kernels(KERNELS)
    rng = np.random.default_rng(14)
    for _ in range(200):
        n, nv = int(rng.integers(1, 10)), 12
        dof = np.sort(rng.choice(nv, n, replace=False)).astype(np.int64)
        qpos_adr = np.sort(rng.choice(nv + 2, n, replace=False)).astype(np.int64)
        qpos, qvel = _vector(rng, nv + 2, 1.0), _vector(rng, nv, 1.0)
        cmd_q, cmd_qd, acc = _vector(rng, n, 1.0), _vector(rng, n, 1.0), _vector(rng, n, 50.0)
        t, cmd_t = float(rng.uniform(0, 5)), float(rng.uniform(0, 5))
        kp, kd = float(rng.uniform(0, 2e4)), float(rng.uniform(0, 300))
        actuator, gravcomp = _vector(rng, nv, 20.0), _vector(rng, nv, 20.0)
        tau_sum = _vector(rng, n, 20.0)
        want_sum = accumulate_numpy(tau_sum, actuator[dof], gravcomp[dof])
        clock = np.array([t - 1e-3, 3.0])
        acc_full = np.full(nv, 7.0)
        args = (t, cmd_t, cmd_q, cmd_qd, acc, kp, kd, qpos, qvel, qpos_adr)
        torques = (actuator, gravcomp, dof, tau_sum, clock)
        k.servo_error(*args, torques, acc_full)
        want = servo_error_numpy(t, cmd_t, cmd_q, cmd_qd, acc, kp, kd, qpos[qpos_adr], qvel[dof])
        np.testing.assert_array_equal(acc_full[dof], want)
        others = np.setdiff1d(np.arange(nv), dof)
        assert (acc_full[others] == 7.0).all()  # the other dofs untouched
        np.testing.assert_array_equal(tau_sum, want_sum)
        assert clock.tolist() == [t, 4.0]
        # the same time again adds nothing
        k.servo_error(*args, torques, acc_full)
        np.testing.assert_array_equal(tau_sum, want_sum)
        assert clock.tolist() == [t, 4.0]
        # saturation, NaN passing as numpy's minimum/maximum pass it
        tau_full = _vector(rng, nv, 300.0)
        act = rng.permutation(n + 3)[:n].astype(np.int64)
        ctrl = np.full(n + 3, 5.0)
        k.saturate(tau_full, dof, 150.0, act, ctrl)
        np.testing.assert_array_equal(ctrl[act], saturate_numpy(tau_full[dof], 150.0))
        assert (
            np.signbit(ctrl[act]).tolist()
            == np.signbit(saturate_numpy(tau_full[dof], 150.0)).tolist()
        )


@pytest.mark.parametrize("steps", [0, 1, 3])
def test_mean_torque_is_the_mean_over_the_steps_added(steps: int) -> None:
    jit.warm_up(KERNELS)
    k = jit.kernels(KERNELS)
    rng = np.random.default_rng(steps)
    n, dof = 4, np.array([1, 2, 3, 5], np.int64)
    tau_sum, clock, mean = np.zeros(n), np.array([-np.inf, 0.0]), np.full(n, 9.0)
    want = np.zeros(n)
    for s in range(steps):
        actuator, gravcomp = rng.normal(size=8), rng.normal(size=8)
        k.accumulate(0.001 * s, (actuator, gravcomp, dof, tau_sum, clock))
        want = accumulate_numpy(want, actuator[dof], gravcomp[dof])
    # mean_torque adds the step ending now too, unless it was added already
    last = 0.001 * (steps - 1) if steps else -1.0
    k.mean_torque(last, (np.ones(8), np.ones(8), dof, tau_sum, clock), mean)
    if steps:
        np.testing.assert_array_equal(mean, want / steps)
    else:  # t = -1 s is later than -inf: the one step of ones is the mean
        np.testing.assert_array_equal(mean, np.full(n, 2.0))
    assert (tau_sum == 0.0).all() and clock[1] == 0.0
    # nothing added since: the mean stays
    k.mean_torque(last, (np.ones(8), np.ones(8), dof, tau_sum, clock), mean)
    assert (mean == (want / steps if steps else 2.0)).all()


def test_torque_noise_drawn_in_blocks_is_one_draw_per_read() -> None:
    """The sensor noise drawn NOISE_BLOCK reads at a time equals a draw per read."""
    import mujoco

    from safetouch.model.robot import load_robot
    from safetouch.sim.robot import NOISE_BLOCK, MujocoRobot
    from safetouch.sim.scenario import load_scenario
    from safetouch.sim.world import build_world

    scenario = load_scenario("fig8")
    robot = load_robot(scenario.robot)
    world = build_world(robot, scenario)
    d = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, d)
    arm = MujocoRobot(world, d, seed=3, torque_noise=0.2)
    rng = np.random.default_rng(3)
    rng.uniform(0.5, 1.5, size=robot.dof)  # the joints' friction, drawn first
    arm.read_state()  # the one step's torque (t = 0), then no step: the mean stays
    rng.normal(0.0, 0.2, size=robot.dof)
    mean = arm._tau_last.copy()
    for _ in range(2 * NOISE_BLOCK + 3):
        tau = arm.read_state().tau
        assert tau is not None
        np.testing.assert_array_equal(tau, mean + rng.normal(0.0, 0.2, size=robot.dof))


def test_a_command_of_the_wrong_size_is_refused() -> None:
    import mujoco

    from safetouch.control.types import JointCommand
    from safetouch.errors import ConfigError
    from safetouch.model.robot import load_robot
    from safetouch.sim.robot import MujocoRobot
    from safetouch.sim.scenario import load_scenario
    from safetouch.sim.world import build_world

    scenario = load_scenario("pinch")
    robot = load_robot(scenario.robot)
    world = build_world(robot, scenario)
    arm = MujocoRobot(world, mujoco.MjData(world.model))
    n = robot.dof
    with pytest.raises(ConfigError, match=f"the robot has {n} joints"):
        arm.send(JointCommand(0.0, np.zeros(n - 1), np.zeros(n)))
    with pytest.raises(ConfigError, match=f"the robot has {n} joints"):
        arm.send(JointCommand(0.0, np.zeros(n), 0.0))  # type: ignore[arg-type]
    arm.send(JointCommand(0.0, np.zeros(n), np.zeros(n)))  # the right size is taken
