"""Compiled (numba) arithmetic of the simulated robot's servos
(:class:`~safetouch.sim.robot.MujocoRobot`), one call before and one after MuJoCo's
``mj_mulM`` per physics step.

- :func:`accumulate`: the torque of the step that ended at time t, added once,
  ``Σ += τ_actuator[dof] + τ_gravcomp[dof]`` (N·m);
- :func:`servo_error`: that, then the computed-torque law's joint acceleration
  ``a = q̈_ff + ω²(q_cmd + q̇_cmd·(t − t_cmd) − q) + 2ζω(q̇_cmd − q̇)`` (rad/s²) on the robot's
  dofs of the full-size vector MuJoCo multiplies by M(q);
- :func:`saturate`: ``τ = clip(M a, −τ_max, τ_max)`` into the motors' ctrl (NaN passes,
  as numpy's ``minimum``/``maximum`` let it);
- :func:`mean_torque`: the mean of the accumulated torques, the sum reset.

The same operations in the same order as the numpy formulation they replace (the test
oracle in ``tests/sim/reference_servo.py``), so every result is bit-identical to it.
"""

from __future__ import annotations

import numpy as np

from safetouch.jit import kernel, warm_up_hook

Torques = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""The torque sum of the steps since the last read: ``(actuator, gravcomp, dof,
tau_sum, tau_clock)`` — MjData's ``qfrc_actuator`` and ``qfrc_gravcomp`` (nv,) N·m, the
robot's dof addresses (n,), the sum (n,) N·m and [time of the last step added (s),
steps added]."""


@kernel
def accumulate(t: float, torques: Torques) -> None:
    """Add ``actuator[dof] + gravcomp[dof]`` N·m into ``tau_sum`` (the :data:`Torques`)
    once per time: only if t (s) is later than ``tau_clock[0]``, the last time added,
    which becomes t; ``tau_clock[1]`` counts the steps added."""
    actuator, gravcomp, dof, tau_sum, tau_clock = torques
    if t > tau_clock[0]:
        for i in range(dof.shape[0]):
            tau_sum[i] = tau_sum[i] + actuator[dof[i]]
            tau_sum[i] = tau_sum[i] + gravcomp[dof[i]]
        tau_clock[1] += 1.0
        tau_clock[0] = t


@kernel
def servo_error(
    t: float,
    cmd_t: float,
    cmd_q: np.ndarray,
    cmd_qd: np.ndarray,
    acc: np.ndarray,
    kp: float,
    kd: float,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qpos_adr: np.ndarray,
    torques: Torques,
    acc_full: np.ndarray,
) -> None:
    """:func:`accumulate` of ``torques`` at time t (s), then ``acc_full[dof] = q̈_ff + kp·(q_cmd +
    q̇_cmd·(t − t_cmd) − q) + kd·(q̇_cmd − q̇)`` (rad/s²): command ``cmd_q`` (n,) rad,
    ``cmd_qd`` (n,) rad/s of time ``cmd_t`` s, feed-forward ``acc`` (n,) rad/s², the
    joints at ``qpos[qpos_adr]`` rad, ``qvel[dof]`` rad/s (``dof`` the torques'); ``kp``
    1/s², ``kd`` 1/s."""
    accumulate(t, torques)
    dof = torques[2]
    dt = t - cmd_t
    for i in range(dof.shape[0]):
        e = cmd_qd[i] * dt
        e = cmd_q[i] + e
        e = e - qpos[qpos_adr[i]]
        e_d = cmd_qd[i] - qvel[dof[i]]
        e = e * kp
        e_d = e_d * kd
        e = acc[i] + e
        acc_full[dof[i]] = e + e_d


@kernel
def saturate(
    tau_full: np.ndarray, dof: np.ndarray, limit: float, act: np.ndarray, ctrl: np.ndarray
) -> None:
    """``ctrl[act] = min(max(tau_full[dof], −limit), limit)`` (N·m); NaN stays NaN."""
    for i in range(dof.shape[0]):
        tau = tau_full[dof[i]]
        if tau != tau:
            ctrl[act[i]] = tau
            continue
        if tau < -limit:
            tau = -limit
        if tau > limit:
            tau = limit
        ctrl[act[i]] = tau


@kernel
def mean_torque(t: float, torques: Torques, tau_mean: np.ndarray) -> None:
    """:func:`accumulate` of ``torques`` at time t (s), then, if any step was added,
    ``tau_mean`` (n,) N·m = ``tau_sum`` / their count, the sum and count reset to 0 (else
    it is left)."""
    accumulate(t, torques)
    tau_sum, tau_clock = torques[3], torques[4]
    count = tau_clock[1]
    if count:
        for i in range(tau_sum.shape[0]):
            tau_mean[i] = tau_sum[i] / count
            tau_sum[i] = 0.0
        tau_clock[1] = 0.0


def example() -> tuple[tuple[object, ...], ...]:
    """Arguments of the types :class:`~safetouch.sim.robot.MujocoRobot` passes (C-ordered
    float64 vectors, int64 addresses, Python floats): ``(servo_error, saturate,
    mean_torque, accumulate)``'s."""
    v, i = np.zeros(1), np.zeros(1, np.int64)
    torques = (v, v, i, v.copy(), np.array([-np.inf, 0.0]))
    return (
        (0.0, 0.0, v, v, v, 1.0, 1.0, v, v, i, torques, v.copy()),
        (v, i, 1.0, i, v.copy()),
        (0.0, torques, v.copy()),
        (0.0, torques),
    )


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) for the argument types the robot passes."""
    e, s, m, a = example()
    servo_error(*e)
    saturate(*s)
    mean_torque(*m)
    accumulate(*a)
