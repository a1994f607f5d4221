"""From the task-space intent to a limit-safe joint command.

1. the resolver's IK at (hand pose, α) gives the joint target;
2. if the joints cannot follow that step, the whole task-space step is time-scaled
   (:func:`~safetouch.control.limits.feasible_scale`) so the hand stays on its path: a
   moving hand keeps the joints below ``cycle.joint_speed_share`` of their speed limit
   (so any joint can still reverse quickly), pure self-motion may use their full speed;
3. no IK solution: the intent stays where it was (counted in ``ik_failures``);
4. the command tracks the IK target — its velocity fed forward, the residual closed no
   faster than the braking curve allows — inside the position, velocity and
   acceleration limits (:func:`~safetouch.control.limits.track`);
5. if the limits hold the hand back more than ``RESYNC_DISTANCE``, the intent waits
   for it (re-sync).

Power and force limiting (ISO/TS 15066 Annex A) enters step 2: with a
:class:`~safetouch.control.power_force_limit.LinkSpeedLimiter`, the time scale is also
capped so that every link contact point moves no faster than its transient speed cap,
s ≤ min_k v_max,k / |J_k q̇_des|.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from safetouch.control import attractor
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.limits import KERNELS, joint_limits
from safetouch.control.power_force_limit import LinkSpeedLimiter
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState, intent_pose, prime_intent_pose
from safetouch.control.types import JointCommand
from safetouch.jit import entry_point, kernels, warm_up
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray, norm3
from safetouch.model.robot import Robot

_PFL_KERNELS = "safetouch.control.power_force_limit_kernels"

RESYNC_DISTANCE = 0.02
"""If the commanded hand lags its intent by more than this, the intent re-syncs (m)."""


def tool_reach(robot: Robot) -> float:
    """An upper bound L (m) on the distance from any joint axis to the tool point.

    Joint k's support point o_k lies on its axis, and o_{k+1} (and the tool point after
    the last joint) is fixed in link k, so |o_{k+1} − o_k| does not change with q and
    |p_tool − o_j| ≤ Σ_{k≥j} |o_{k+1} − o_k| ≤ L. The tool point then moves at most
    L Σ_j |Δq_j| for a joint step Δq.
    """
    z = np.zeros(robot.dof)
    points = np.vstack([robot.joint_frames(z)[:, :3, 3], robot.fk(z)[:3, 3]])
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


class JointTracking:
    """IK, time scaling and joint limiting of one cycle's intent."""

    def __init__(
        self,
        robot: Robot,
        config: ControllerConfig,
        resolver: SRSResolver,
        limiter: LinkSpeedLimiter | None = None,
    ) -> None:
        self.robot = robot
        self.config = config
        self.resolver = resolver
        self.dt = config.cycle.dt
        self.limiter = limiter
        self._n = n = robot.dof
        self.limits = joint_limits(
            robot.lower, robot.upper, robot.velocity_limit, robot.acceleration_limit
        )
        # The tool moves at most n·max|Δq|·L when the limits hold the joints back by
        # max|Δq| from the IK target (whose tool pose is the intent): below the re-sync
        # distance the forward kinematics need not run.
        # That needs the IK target's tool pose to be the intent (to ~1e-12 m): the closed
        # form's; a resolver with its own, approximate solve gets the FK check always.
        exact = type(resolver).solve is SRSResolver.solve
        self._held_back_ok = RESYNC_DISTANCE / (n * 1.01 * tool_reach(robot)) if exact else 0.0
        self._lo, self._hi = np.zeros(n), np.zeros(n)
        self._work = np.zeros((3, n))
        warm_up(KERNELS)
        k = kernels(KERNELS)
        # Every cycle hands these kernels the same types (the state's arrays are
        # C-ordered float64 (n,) arrays, the kernels' and the IK's outputs): their entry
        # points skip numba's dispatch (``safetouch.jit.entry_point``).
        z = np.zeros(n)
        self._bounds_and_scale = entry_point(
            k.step_bounds_and_scale, z, z, z, self.dt, self.limits, 1.0, z, z.copy(), self._work
        )
        self._track = entry_point(
            k.track_ik_into, z, z, z, z, z, self.limits, self.dt, z.copy(), z.copy(), z.copy()
        )
        # With link speed caps, the bounds and the caps' refresh in one call.
        self._bounds_and_caps: Callable[..., float] | None = None
        if limiter is not None and limiter.points:
            pfl = kernels(_PFL_KERNELS)
            bounds = (z, z, z, self.dt, self.limits, 1.0, z.copy(), z.copy(), self._work.copy())
            refresh = (
                np.tile(np.eye(4), (n, 1, 1)), np.eye(n), z, 0, 0, limiter.params,
                limiter.jacobians.copy(), limiter.caps.copy(),
            )  # fmt: skip
            self._bounds_and_caps = entry_point(pfl.bounds_and_caps, bounds, True, refresh)
        prime_time_scale()
        prime_intent_pose()
        self._qd_full = self._work[0]  # (q_ik − q)/dt, written by ``step_bounds_and_scale``
        self._v_ff = np.zeros(n)
        self._share = float(config.cycle.joint_speed_share)

    def command(self, cycle: Cycle, s: ControllerState) -> JointCommand | None:
        """The joint command of this cycle, or None if it came out non-finite."""
        dt = self.dt
        T_des = intent_pose(s)
        lo, hi = self._lo, self._hi
        hand_moves = any(s.hand_v.tolist())  # (a list: cheaper than ndarray.any)
        share = self._share if hand_moves else 1.0
        q_ik = self.resolver.solve(T_des, s)
        solved = q_ik is not None
        if q_ik is not None:
            # A longer step than the barrier allowed could enter a margin: at most 1 then.
            at_most_one = bool(s.obstacles) and hand_moves
            limiter = self.limiter
            if self._bounds_and_caps is not None and limiter is not None:
                start, count = limiter.advance()
                M = limiter.mass_matrix(cycle.q, cycle.mass_matrix)
                bounds = (s.q, s.qd, q_ik, dt, self.limits, share, lo, hi, self._work)
                refresh = (
                    cycle.frames, M, cycle.qd, start, count, limiter.params, limiter.jacobians,
                    limiter.caps,
                )  # fmt: skip
                scale = self._bounds_and_caps(bounds, at_most_one, refresh)
            else:
                scale = self._bounds_and_scale(
                    s.q, s.qd, q_ik, dt, self.limits, share, lo, hi, self._work
                )
                if scale > 1.0 and at_most_one:
                    scale = 1.0
                if limiter is not None:
                    scale = min(
                        scale,
                        limiter.update_and_scale(
                            cycle.q, cycle.qd, cycle.frames, cycle.mass_matrix, self._qd_full
                        ),
                    )
            if abs(scale - 1.0) > 1e-9:
                T_des = time_scale(s, cycle, scale)
                q_ik = self.resolver.solve(T_des, s)
                solved = q_ik is not None
        else:
            self._bounds_and_scale(s.q, s.qd, s.q, dt, self.limits, share, lo, hi, self._work)
        if q_ik is None:
            s.ik_failures += 1
            s.hand, s.alpha, s.alpha_rate = cycle.hand_prev, cycle.alpha_prev, 0.0
            s.hand_v = np.zeros(3)
            s.guide_v = np.zeros(3)
            q_ik = s.q_ik
        q_new, qd = np.empty(self._n), np.empty(self._n)
        # v_ff = (q_ik − q_ik,prev)/dt fed forward, the rest closed within the limits
        held_back = self._track(s.q, q_ik, s.q_ik, lo, hi, self.limits, dt, self._v_ff, q_new, qd)
        s.q_ik = q_ik
        if not math.isfinite(held_back):
            return None
        s.q, s.qd = q_new, qd
        if held_back > 1e-9 and not (solved and held_back <= self._held_back_ok):
            # Limited: if the hand falls far behind its intent, the intent waits for it.
            T_cmd = kin.fk(self.robot.chain, q_new)  # q_new: the kernel's own (n,) output
            if norm3(T_cmd[:3, 3] - T_des[:3, 3]) > RESYNC_DISTANCE:
                self.resolver.sync(s, q_new, qd)
        return JointCommand(cycle.t, q_new.copy(), qd.copy())


def time_scale(s: ControllerState, cycle: Cycle, k_s: float) -> FloatArray:
    """Shrink (or stretch) this cycle's task-space step to a share k_s of it.

    The hand moves k_s of the way from ``cycle.hand_prev`` (orientation along the
    geodesic, R = R_prev exp(k_s log(R_prevᵀ R)), compiled:
    :func:`~safetouch.control.attractor_kernels.scale_intent_into`) and α k_s of the way
    from ``cycle.alpha_prev``. Slowed down (k_s < 1): the behaviours' velocities are
    what was executed. Carried on (k_s > 1, the joints cannot brake as hard as asked):
    the step was longer, but the behaviours keep the velocities they asked for, or they
    would compound. Returns the (4, 4) scaled pose.
    """
    h, prev = s.hand, cycle.hand_prev
    k_s = float(k_s)
    k = min(k_s, 1.0)
    p, R, v, T = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty((4, 4))
    hand_v, guide_v = np.empty(3), np.empty(3)
    _SCALE[0](
        prev.position, prev.rotation, h.position, h.rotation, h.velocity, s.hand_v, s.guide_v,
        k_s, p, R, v, hand_v, guide_v, T,
    )  # fmt: skip
    s.hand = attractor.HandState(p, R, h.heading, h.speed * k, v)
    s.hand_v, s.guide_v = hand_v, guide_v
    s.alpha = cycle.alpha_prev + k_s * (s.alpha - cycle.alpha_prev)
    s.alpha_rate *= k
    return T


def prime_time_scale() -> None:
    """Build :func:`time_scale`'s kernel entry point (numba's dispatch costs more than the
    step, ``jit.entry_point``), once per process: :class:`JointTracking` builds it, so the
    first cycle that scales time does not pay for numba's typing (~1 ms)."""
    if not _SCALE:
        _SCALE.append(entry_point(kernels(attractor.KERNELS).scale_intent_into, *_example()))


def _example() -> tuple[object, ...]:
    """Arguments of the types :func:`time_scale` passes (the hand states' and the
    behaviours' C-ordered float64 arrays, a float share, fresh outputs)."""
    z, R = np.zeros(3), np.eye(3)
    v = (np.empty(3), np.empty(3), np.empty(3))
    return z, R, z, R, z, z, z, 0.5, np.empty(3), np.empty((3, 3)), *v, np.empty((4, 4))


_SCALE: list[Callable[..., None]] = []
"""The compiled entry point of ``scale_intent_into``, once built (:func:`prime_time_scale`)."""
