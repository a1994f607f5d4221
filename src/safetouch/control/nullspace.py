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

from typing import TYPE_CHECKING

import numpy as np

from safetouch import jit
from safetouch.control import attractor
from safetouch.control.behaviours.elbow_motion import ElbowMotion
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

if TYPE_CHECKING:
    from safetouch.control.nullspace_kernels import NullspaceParams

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


KERNELS = "safetouch.control.nullspace_kernels"
"""The compiled DLS and null-space kernels (warmed up by :class:`NullspaceResolver`)."""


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
        self._dof = robot.dof
        self.null_qd = np.zeros(robot.dof)
        c, e = robot.chain, config.elbow
        jit.warm_up(KERNELS)
        k = jit.kernels(KERNELS)
        self.params: NullspaceParams = k.NullspaceParams(
            c.B_first,  # read-only, as fk_one is compiled for them
            c.C_next_T,
            c.C_tool_T,
            c.C_link_T,
            np.array(c.axes, dtype=float),
            *(np.array(a, dtype=float) for a in (robot.lower, robot.upper)),
            *(np.array(a, dtype=float) for a in (robot.velocity_limit, robot.acceleration_limit)),
            float(config.cycle.dt),
            ITERATIONS,
            TOLERANCE,
            EPSILON,
            LAMBDA_MAX,
            LIMIT_MARGIN,
            LIMIT_GAIN,
            float(e.deadband),
            float(e.admittance),
            G_MAX,
            float(config.cycle.joint_speed_share),
        )
        # The cycle's arrays are C-ordered float64 (the state's, the kernels' own): the
        # entry points skip numba's per-call dispatch (``safetouch.jit.entry_point``).
        n, z = robot.dof, np.zeros(robot.dof)
        self._solve = jit.entry_point(k.solve_into, z, z, np.eye(4), self.params, z.copy())
        self.elbow_step = jit.entry_point(
            k.elbow_into,
            z,
            np.zeros((n, 4, 4)),
            np.zeros(1, dtype=np.int64),
            np.zeros((1, 3)),
            np.zeros((1, 3)),
            self.params,
            z.copy(),
        )
        """``elbow_into(q_ik, frames, links, points, forces, params, null_qd)`` (see
        :func:`~safetouch.control.nullspace_kernels.elbow_into`), dispatch skipped."""

    def prime(self) -> None:
        """Nothing to build: the constructor built this resolver's kernels (and there are
        no closed-form constants to ask for)."""

    def solve(self, T_des: FloatArray, s: ControllerState) -> FloatArray | None:
        """The joints that put the hand at T_des, from the last target plus this cycle's
        null-space motion (``null_qd``, plus the limit avoidance); None if the DLS does
        not get within ``MAX_ERROR`` (compiled: :func:`~safetouch.control.
        nullspace_kernels.solve_into`)."""
        q = np.empty(self._dof)
        if not self._solve(s.q_ik, self.null_qd, T_des, self.params, q) <= MAX_ERROR:
            return None
        return q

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

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """This cycle's null-space joint velocity q̇_n (rad/s), left in the resolver
        (compiled: :func:`~safetouch.control.nullspace_kernels.elbow_into`)."""
        r = self.resolver
        pushes = cycle.pushes(self.role)
        if not pushes.size and not r.null_qd.any():
            return  # no push and at rest: the kernel would leave q̇_n at zero
        points, forces = cycle.push_arrays(self.role)
        r.elbow_step(s.q_ik, cycle.frames, cycle.links[pushes], points, forces, r.params, r.null_qd)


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
