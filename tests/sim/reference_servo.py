"""The numpy formulation of the simulated robot's servo arithmetic: the oracle of
:mod:`safetouch.sim.servo_kernels` (what ``MujocoRobot.apply`` and ``read_state`` ran
before)."""

from __future__ import annotations

import numpy as np


def servo_error(
    t: float,
    cmd_t: float,
    cmd_q: np.ndarray,
    cmd_qd: np.ndarray,
    acc: np.ndarray,
    kp: float,
    kd: float,
    q: np.ndarray,
    qd: np.ndarray,
) -> np.ndarray:
    """(n,) q̈_ff + kp·(q_cmd + q̇_cmd·(t − t_cmd) − q) + kd·(q̇_cmd − q̇) (rad/s²)."""
    e, e_d = np.empty_like(q), np.empty_like(q)
    np.multiply(cmd_qd, t - cmd_t, out=e)
    np.add(cmd_q, e, out=e)
    np.subtract(e, q, out=e)
    np.subtract(cmd_qd, qd, out=e_d)
    np.multiply(e, kp, out=e)
    np.multiply(e_d, kd, out=e_d)
    np.add(acc, e, out=e)
    np.add(e, e_d, out=e)
    return e


def saturate(tau: np.ndarray, limit: float) -> np.ndarray:
    """(n,) τ clipped to ±limit (N·m)."""
    e = np.empty_like(tau)
    np.maximum(tau, -limit, out=e)
    np.minimum(e, limit, out=e)
    return e


def accumulate(tau_sum: np.ndarray, actuator: np.ndarray, gravcomp: np.ndarray) -> np.ndarray:
    """(n,) the sum of torques with one step's motor and gravity-compensation torques added."""
    out = tau_sum.copy()
    out += actuator
    out += gravcomp
    return out
