"""The redundancy path of an arm without a closed form: damped least squares and
elbow self-motion in the hand task's null space (the Franka Panda's offset wrist).

An SRS arm maps (hand pose, arm angle α) to joints in closed form
(:class:`~safetouch.control.srs_resolver.SRSResolver`). For a general 7-joint arm
(``arm.joints`` in its robot file, ``RobotDescription.closed_form`` False) the
controller takes this path instead, chosen by :func:`resolver_for` and
:func:`elbow_behaviour` from the description:

* **goal motion and hand guiding** — the behaviours' hand intent T_des is tracked by
  damped least squares from the last joint target q_k:

      e = (p_des − p(q), log(R_des R(q)ᵀ))                 (6,), base frame
      q ← q + J⁺_λ e,   J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹            (a few Newton steps)

  with J the (6, n) Jacobian of the tool point (rows v, ω) and the damping
  λ² = λ_max² (1 − (σ_min/ε)²) only when the smallest singular value σ_min falls below
  ε (Nakamura & Hanafusa 1986; Maciejewski & Klein 1988), so far from singularities the
  solution is exact;
* **elbow self-motion** — a push f on an ``"elbow"`` cuff at a point c of link i moves
  the joints in the null space of the hand task:

      q̇_n = g · N(q) J_cᵀ f,   N = I − J⁺_λ J,

  J_c the (3, n) Jacobian of the contact point (columns j ≤ i). The gain g makes the
  contact point move at ``elbow.admittance`` · |f| (m/s) along the null-space direction,
  g = k |f| / |J_c N J_cᵀ f|, capped at ``G_MAX`` where that direction vanishes (a
  push the self-motion cannot follow moves nothing). The hand does not move to first
  order; the next DLS step removes the second-order drift. q̇_n is capped at
  ``cycle.joint_speed_share`` of the speed limits and ramped at half the acceleration
  limits. A small term in the same null space keeps the joints ``LIMIT_MARGIN`` away
  from their limits.
"""

from __future__ import annotations

import math

import numpy as np

from safetouch.control import attractor
from safetouch.control.behaviours.elbow_motion import ElbowMotion
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray, cross, log_so3
from safetouch.model.robot import Robot

EPSILON = 0.04
"""σ_min below which the least squares are damped (m or rad per rad)."""
LAMBDA_MAX = 0.04
"""The damping λ at a singularity (σ_min = 0)."""
ITERATIONS = 3
"""Newton steps of the DLS per solve (one is usually enough at 1 kHz)."""
TOLERANCE = 1e-7
"""Pose error (m, rad) below which the DLS stops early."""
MAX_ERROR = 0.01
"""Residual hand error (m) above which a solve counts as failed (the arm holds)."""
G_MAX = 50.0
"""Cap of the null-space gain g (rad/(N·m·s))."""
LIMIT_MARGIN = 0.1
"""Distance (rad) from a joint limit where the null-space limit avoidance starts."""
LIMIT_GAIN = 2.0
"""Rate (1/s) of the limit avoidance per radian inside the margin."""


def point_jacobian(chain: kin.Chain, F: FloatArray, link: int, p: FloatArray) -> FloatArray:
    """(3, n) Jacobian of the base-frame velocity of point p (m) fixed on link ``link``.

    Column j ≤ link is v_j + ω_j × p for joint j's moved twist (v_j, ω_j); later joints
    do not move the link (zero columns).
    """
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
    """(n, m) damped pseudo-inverse J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹ with λ from σ_min (above)."""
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


class NullspaceResolver(SRSResolver):
    """Damped least squares and null-space self-motion for an arm without a closed form.

    It keeps the interface of :class:`SRSResolver` (the behaviours and the joint tracking
    use either); α is not defined here and stays 0. The elbow behaviour
    (:class:`NullspaceElbowMotion`) leaves this cycle's null-space joint velocity in
    :attr:`null_qd`, which the next :meth:`solve` integrates.
    """

    def __init__(self, robot: Robot, config: ControllerConfig) -> None:
        super().__init__(robot, config)
        d = robot.description
        tool = np.asarray(d.T_base_tool_ref)[:3, 3]
        self._reach = (
            d.upper_arm_length
            + d.forearm_length
            + float(np.linalg.norm(tool - np.asarray(d.wrist_ref)))
        )
        self.null_qd = np.zeros(robot.dof)
        self._last: tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]] | None = None

    def nullspace(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Link frames (n, 4, 4), the tool Jacobian (6, n) and N(q) = I − J⁺_λ J (n, n).

        The elbow behaviour and the next solve ask at the same q (the last target): the
        last answer is kept for that q."""
        if self._last is not None and np.array_equal(self._last[0], q):
            return self._last[1]
        T, F = kin.fk_and_frames(self.robot.chain, q)
        J = tool_jacobian(self.robot.chain, F, T)
        out = (F, J, np.eye(self.robot.dof) - damped_pinv(J) @ J)
        self._last = (np.array(q, dtype=float), out)
        return out

    def solve(self, T_des: FloatArray, s: ControllerState) -> FloatArray | None:
        """The joints that put the hand at T_des, from the last target plus this cycle's
        null-space motion; None if the DLS does not get within ``MAX_ERROR``."""
        r = self.robot
        q = np.array(s.q_ik, dtype=float)
        qd_n = self.null_qd + self._limit_avoidance(q)
        if qd_n.any():
            q += self.config.cycle.dt * (self.nullspace(q)[2] @ qd_n)
        e = np.zeros(6)
        for _ in range(ITERATIONS):
            T, F = kin.fk_and_frames(r.chain, q)
            e = pose_error(T_des, T)
            if np.abs(e).max() < TOLERANCE:
                break
            q += damped_pinv(tool_jacobian(r.chain, F, T)) @ e
        if not np.isfinite(q).all() or float(np.linalg.norm(e[:3])) > MAX_ERROR:
            return None
        return q

    def _limit_avoidance(self, q: FloatArray) -> FloatArray:
        """Joint velocity (rad/s) pushing joints inside ``LIMIT_MARGIN`` of a limit back."""
        r = self.robot
        low = np.maximum(0.0, r.lower + LIMIT_MARGIN - q)
        high = np.maximum(0.0, q - (r.upper - LIMIT_MARGIN))
        return LIMIT_GAIN * (low - high)

    def arm_angle_caps(self, T_des: FloatArray, s: ControllerState) -> tuple[float, float]:
        """No arm angle on this path: no caps on α̇ (the joint limits bound the motion)."""
        return math.inf, math.inf

    def reach_error(self, T: FloatArray, prefix: FloatArray) -> float:
        """How far (m) the tool point of T lies beyond the arm's straight length from the
        shoulder centre (≤ 0: possibly reachable; the DLS finds out)."""
        d = self.robot.description
        return float(np.linalg.norm(T[:3, 3] - np.asarray(d.shoulder_ref))) - self._reach

    def sync(self, s: ControllerState, q: FloatArray, qd: FloatArray) -> None:
        """Make the task-space intent equal to configuration q (velocity qd)."""
        s.q = q.copy()
        s.qd = qd.copy()
        s.q_ik = q.copy()
        T = self.robot.fk(q)
        s.alpha = s.alpha_pref = s.alpha_rate = 0.0
        s.settling = False
        s.branch = 0
        s.prefix = q[: self.robot.description.n_prefix].copy()
        goal = s.target[:3, 3] if s.target is not None else T[:3, 3]
        s.hand = attractor.initial_hand_state(T[:3, 3], T[:3, :3], goal)
        s.hand_v = np.zeros(3)
        self.null_qd = np.zeros(self.robot.dof)


class NullspaceElbowMotion:
    """Pushes on ``"elbow"`` cuffs move the joints in the hand task's null space."""

    role = "elbow"

    def __init__(self, robot: Robot, config: ControllerConfig, resolver: NullspaceResolver):
        self.robot = robot
        self.config = config
        self.resolver = resolver
        self._link = {name: i for i, name in enumerate(robot.link_names)}

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """This cycle's null-space joint velocity q̇_n (rad/s), left in the resolver."""
        cfg = self.config.elbow
        qd = np.zeros(self.robot.dof)
        pushes = cycle.touching.get(self.role, [])
        if pushes:
            N = self.resolver.nullspace(s.q_ik)[2]
            for c in pushes:
                f = c.force_vector
                size = float(np.linalg.norm(f)) - cfg.deadband
                if size <= 0.0:
                    continue
                Jc = point_jacobian(
                    self.robot.chain, cycle.frames, self._link[c.contact.link], c.point
                )
                d = N @ (Jc.T @ f)
                v = float(np.linalg.norm(Jc @ d))
                if v < 1e-12:
                    continue
                g = min(cfg.admittance * size / v, G_MAX)
                qd += g * d
        r, dt = self.robot, self.config.cycle.dt
        share = self.config.cycle.joint_speed_share
        over = float(np.max(np.abs(qd) / (share * r.velocity_limit)))
        if over > 1.0:
            qd /= over
        # Ramp q̇_n at half the joints' acceleration limits (the other half stays for the
        # hand), so that the tracked joints follow the targets exactly and the hand with them.
        step = qd - self.resolver.null_qd
        over = float(np.max(np.abs(step) / (0.5 * r.acceleration_limit * dt)))
        self.resolver.null_qd = self.resolver.null_qd + (step / over if over > 1.0 else step)


def resolver_for(robot: Robot, config: ControllerConfig) -> SRSResolver:
    """The closed-form resolver for an SRS arm, the null-space one otherwise."""
    if robot.description.closed_form:
        return SRSResolver(robot, config)
    return NullspaceResolver(robot, config)


def elbow_behaviour(
    robot: Robot, config: ControllerConfig, resolver: SRSResolver
) -> ElbowMotion | NullspaceElbowMotion:
    """α on its feasible arc (SRS arms) or null-space elbow motion (the others)."""
    if isinstance(resolver, NullspaceResolver):
        return NullspaceElbowMotion(robot, config, resolver)
    return ElbowMotion(robot, config, resolver)
