"""The numpy form of the null-space path (oracle of ``control/nullspace_kernels.py``).

The readable twin of the compiled damped least squares and null-space elbow motion
(:mod:`safetouch.control.nullspace` documents the equations): the damped pseudo-inverse
by SVD, N(q) formed as a matrix, one numpy operation at a time.
"""

from __future__ import annotations

import numpy as np

from safetouch.control.nullspace import (
    EPSILON,
    G_MAX,
    ITERATIONS,
    LAMBDA_MAX,
    LIMIT_GAIN,
    LIMIT_MARGIN,
    MAX_ERROR,
    TOLERANCE,
)
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray, cross, log_so3
from safetouch.model.robot import Robot


def point_jacobian(chain: kin.Chain, F: FloatArray, link: int, p: FloatArray) -> FloatArray:
    """(3, n) Jacobian of the base-frame velocity of point p (m) fixed on link ``link``."""
    cols = kin.space_columns(chain, F)  # (n, 6)
    J = np.zeros((3, chain.dof))
    w = cols[: link + 1, 3:]
    J[:, : link + 1] = (cols[: link + 1, :3] + cross(w, p)).T
    return J


def tool_jacobian(chain: kin.Chain, F: FloatArray, T: FloatArray) -> FloatArray:
    """(6, n) Jacobian of the tool point's velocity and the angular velocity (base frame)."""
    cols = kin.space_columns(chain, F)
    J = np.empty((6, chain.dof))
    J[:3] = (cols[:, :3] + cross(cols[:, 3:], T[:3, 3])).T
    J[3:] = cols[:, 3:].T
    return J


def damped_pinv(J: FloatArray) -> FloatArray:
    """(n, m) damped pseudo-inverse J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹ with λ from σ_min."""
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    smin = float(sv[-1])
    lam2 = LAMBDA_MAX**2 * (1.0 - (smin / EPSILON) ** 2) if smin < EPSILON else 0.0
    return (Vt.T * (sv / (sv * sv + lam2))) @ U.T


def pose_error(T_des: FloatArray, T: FloatArray) -> FloatArray:
    """(6,) position and orientation error of T against T_des, base frame (m, rad)."""
    e = np.empty(6)
    e[:3] = T_des[:3, 3] - T[:3, 3]
    e[3:] = log_so3(T_des[:3, :3] @ T[:3, :3].T)
    return e


def nullspace(robot: Robot, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Link frames (n, 4, 4), the tool Jacobian (6, n) and N(q) = I − J⁺_λ J (n, n)."""
    T, F = kin.fk_and_frames(robot.chain, q)
    J = tool_jacobian(robot.chain, F, T)
    return F, J, np.eye(robot.dof) - damped_pinv(J) @ J


def solve(
    robot: Robot, T_des: FloatArray, q_ik: FloatArray, null_qd: FloatArray, dt: float
) -> FloatArray | None:
    """The DLS joints for T_des from q_ik plus one period of null-space motion, or None."""
    q = np.array(q_ik, dtype=float)
    low = np.maximum(0.0, robot.lower + LIMIT_MARGIN - q)
    high = np.maximum(0.0, q - (robot.upper - LIMIT_MARGIN))
    qd_n = null_qd + LIMIT_GAIN * (low - high)
    if qd_n.any():
        q += dt * (nullspace(robot, q)[2] @ qd_n)
    e = np.zeros(6)
    for _ in range(ITERATIONS):
        T, F = kin.fk_and_frames(robot.chain, q)
        e = pose_error(T_des, T)
        if np.abs(e).max() < TOLERANCE:
            break
        q += damped_pinv(tool_jacobian(robot.chain, F, T)) @ e
    if not np.isfinite(q).all() or float(np.linalg.norm(e[:3])) > MAX_ERROR:
        return None
    return q


def elbow_null_qd(
    robot: Robot,
    q_ik: FloatArray,
    frames: FloatArray,
    pushes: list[tuple[int, FloatArray, FloatArray]],
    null_qd: FloatArray,
    deadband: float,
    admittance: float,
    share: float,
    dt: float,
) -> FloatArray:
    """The next null-space velocity from pushes (link, base point, base force)."""
    qd = np.zeros(robot.dof)
    if pushes:
        N = nullspace(robot, q_ik)[2]
        for link, point, f in pushes:
            size = float(np.linalg.norm(f)) - deadband
            if size <= 0.0:
                continue
            Jc = point_jacobian(robot.chain, frames, link, point)
            d = N @ (Jc.T @ f)
            v = float(np.linalg.norm(Jc @ d))
            if v < 1e-12:
                continue
            qd += min(admittance * size / v, G_MAX) * d
    over = float(np.max(np.abs(qd) / (share * robot.velocity_limit)))
    if over > 1.0:
        qd /= over
    step = qd - null_qd
    over = float(np.max(np.abs(step) / (0.5 * robot.acceleration_limit * dt)))
    return null_qd + (step / over if over > 1.0 else step)
