"""Whole-arm collisions: the monitor on the joint torques and the reactions to it.

:class:`CollisionMonitor` runs the generalized-momentum observer
(:class:`~safetouch.control.collision.MomentumObserver`) on the controller's own model
of the arm (:class:`~safetouch.model.dynamics.RigidBodyDynamics` with masses and centres
of mass off by up to ``collision.model_error``, so the thresholds are honest) and the
measured joint torques ``JointState.tau``. The skin's own contacts (a deliberate press)
are subtracted, so a touch on a cuff stays the skin's business while a contact the skin
does not see is still a collision. The subtraction is matched to the observer in time and
in bandwidth:

    τ_skin,k = Σ J_cᵀ F_skin           (each contact at its measured point on its link)
    s_k = s_{k−1} + K_O Δt (τ_skin,k − s_{k−1})   (the observer's own first-order filter)
    r_eff,k = r_{k−L} − s_k              (L = ``skin_latency`` / Δt cycles)

The residual r is a first-order low-pass of the external torque (ṙ = K_O (τ_ext − r)),
so the skin torque goes through the same filter before it is subtracted; and the skin's
contacts reach the controller ``skin_latency`` after the joints feel them (board
sampling, frame, decoding: 2–4 ms), so the residual is compared L cycles late, with the
skin torque of the same physical instant. Without either, a press shows as a joint-torque
transient of K_O·latency ≈ 20 % of its torque at contact, and as a residual overshoot of
the unfiltered skin torque (issue 11, the touches sweep). The threshold widens by
``skin_uncertainty`` u · max(|τ_skin|, |s|) (the normal force's calibration) and by
``skin_friction`` μ · max(t, t_s): the skin reads normal forces only, and the friction
that comes with a press, up to μ F across the normal, torques joint j by at most
t_j = Σ F |J_c,j − (J_c,j·n) n| (t_s filtered like s):

    any |r_eff,i| > th_i + u max(|τ_skin,i|, |s_i|) + μ max(t_i, t_s,i)
        →  stop "collision (joints): joint k residual X N m > th, …"

:class:`CollisionReaction`, beside :class:`ProtectiveStop`, then drives the arm:

1. **category-1 stop** — the command jumps to q̇ = 0 at the measured q (the servo
   brakes at its effort limit: faster than the category-2 ramp);
2. **reflex retreat** (``collision.reaction = "retreat"``) — back off
   ``retreat_distance`` along the estimated contact force f̂ (the force *on* the robot,
   pointing away from what it hit) at the isolated link, Δq = J⁺ Δx, smooth over
   ``retreat_time`` (shortened to keep every joint's velocity limit; after a skin
   impact: at constant joint speed, as fast as the velocity limits allow), then hold;
3. **clamp release** (``collision.clamp_release``) — if, ``clamp_wait`` after
   standstill, a residual is still above its threshold (something is caught), the arm
   yields by joint-space admittance q̇ = K_a r_eff (|q̇_i| ≤ ``admittance_speed_max``)
   until every |r_eff,i| < ``release_fraction`` · th_i; a ``"clamp released"`` event is
   recorded — also when, ``clamp_wait`` after standstill, every |r_eff,i| is already
   below that (the stop and the retreat freed the contact).

An impact the skin stops for itself (rise rate, touch on a fast link: reasons
``collision: …``) takes the same reaction (:meth:`CollisionMonitor.skin_impact`), with the
retreat along the skin's force at the skin's contact point.

Resuming works as after any stop: contacts released and a resume request (or the
configured hold time).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from safetouch.control.behaviours.protective_stop import ProtectiveStop
from safetouch.control.collision import (
    CollisionThresholds,
    MomentumObserver,
    estimate_contact_force,
)
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.safety import SafetySupervisor
from safetouch.control.state import ControllerState
from safetouch.control.types import JointCommand, SafetyEvent
from safetouch.errors import ConfigError
from safetouch.jit import entry_point, kernels
from safetouch.model.dynamics import RigidBodyDynamics
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

_OBSERVER_KERNELS = "safetouch.control.collision_kernels"  # the skin compensation

STANDSTILL_SPEED = 0.02
"""Measured joint speeds below this count as standstill (rad/s)."""
RETREAT_SPREAD = 2.0
"""After a joint-torque detection no point of the arm retreats further than this many
times ``collision.retreat_distance``."""
REACH_MARGIN = 0.1
"""Added to the arm's reach (joint origins to the tool point) for the hand's and the
links' thickness (m)."""


class CollisionMonitor:
    """Detects whole-arm collisions from the joint torques (inactive without ``tau``,
    without thresholds for the robot, or with ``collision.enabled = false``).

    Args:
        robot: the robot.
        config: the controller configuration (``[collision]``).
        supervisor: the stop/resume machine (a collision while already stopped is
            recorded as a ``"collision"`` event).
        dynamics: the controller's model of the arm.
    """

    def __init__(
        self,
        robot: Robot,
        config: ControllerConfig,
        supervisor: SafetySupervisor,
        dynamics: RigidBodyDynamics,
    ) -> None:
        c = config.collision
        self.robot = robot
        self.config = c
        self.supervisor = supervisor
        self.dynamics = dynamics
        th = c.thresholds_for(robot.name)
        self.thresholds = None if th is None else CollisionThresholds(th)
        if th is not None and len(th) != robot.dof:
            raise ConfigError(
                f"collision.thresholds.{robot.name}: {len(th)} values, the robot has "
                f"{robot.dof} joints"
            )
        self.active = c.enabled and self.thresholds is not None
        self._th = np.zeros(robot.dof) if self.thresholds is None else self.thresholds.as_array()
        self.observer = MomentumObserver(dynamics, c.observer_gain, config.cycle.dt)
        self._started = False
        self.contact_point: FloatArray | None = None
        """Where the handled contact acts, link frame (m): the skin's point after a skin
        impact; None after a joint-torque detection (the link's centre of mass is
        assumed)."""
        self._M = np.zeros((robot.dof, robot.dof))
        # r_{k−L}: the last L + 1 residuals, a ring; s: the filtered skin torque
        self._lag = max(0, round(c.skin_latency / config.cycle.dt))
        self._ring = np.zeros((self._lag + 1, robot.dof))
        self._ring_k = 0
        self._skin_lp = np.zeros(robot.dof)
        self._th_eff = np.zeros(robot.dof)
        self._skin_tan_lp = np.zeros(robot.dof)
        self._lp_gain = np.minimum(self.observer.params.gain * config.cycle.dt, 1.0)
        # The cycle hands ``observe_and_check`` the same types every time (its own (n,)
        # float64 arrays, pinocchio's M): its compiled entry point, from the first check,
        # skips numba's dispatch (the kernels are warmed up by the observer).
        self._check: Callable[..., tuple[int, bool]] | None = None

    def reset(self) -> None:
        """Restart the observer at the next cycle's state."""
        self._started = False
        self.contact_point = None
        self._ring[:] = 0.0
        self._skin_lp[:] = 0.0
        self._skin_tan_lp[:] = 0.0

    @property
    def residual(self) -> FloatArray | None:
        """The observer's residual r (n,) N·m of the last cycle, None while inactive (the
        runner records it beside :attr:`thresholds`)."""
        return self.observer.residual if self.active and self._started else None

    def skin_impact(self, cycle: Cycle, s: ControllerState) -> bool:
        """Hand a skin impact stop to the collision reaction; whether it did.

        An impact the skin has just stopped for (its rise-rate or moving-link check, a
        reason starting ``collision:``) gets the category-1 stop and the reflex retreat
        instead of the category-2 ramp: the skin measures where the force acts and its
        direction, so the retreat goes along the skin's total force on the robot at the
        most loaded cuff's link."""
        ev = self.supervisor.events
        if not (
            self.config.enabled
            and cycle.contacts
            and s.collision.phase == "none"
            and ev
            and ev[-1].t == cycle.t
            and ev[-1].kind == "stop"
            and ev[-1].reason.startswith("collision:")
        ):
            return False
        col = s.collision
        main = max(range(len(cycle.contacts)), key=lambda c: cycle.contacts[c].force)
        col.link = int(cycle.links[main])
        self.contact_point = np.asarray(cycle.contacts[main].point, float).copy()
        col.force = cycle.force_vectors.sum(axis=0)
        col.phase = "detected"
        col.since = cycle.t
        return True

    def check(self, cycle: Cycle, s: ControllerState) -> str | None:
        """Update the observer; the reason to stop, or None."""
        self.skin_impact(cycle, s)
        if not self.active or cycle.tau is None:
            return None
        col = s.collision
        if not self._started:
            self.observer.reset(cycle.q, cycle.qd)
            self._started = True
            col.residual[:] = 0.0
            return None
        # One kernel: the observer's step (M, C, g from pinocchio), M(q) once per cycle,
        # C-ordered (the speed limiter takes it from the cycle); with
        # ``skin_compensation``, r_{k−L} minus the filtered skin torque and the threshold
        # widened by the share of it the skin may misread and by the friction it cannot
        # read (τ_skin = Σ J_cᵀ F and the tangential bound Σ F |J_c,j ⊥ n| come from the
        # cycle's sensing, zero when nothing touches); then the detection.
        obs, c = self.observer, self.config
        if not obs.integrates:  # its update supplies r (e.g. the robot's own estimate)
            obs.update(cycle.q, cycle.qd, cycle.tau)
        terms = self.dynamics.observer_terms(cycle.q, cycle.qd)
        args = (
            terms, cycle.qd, cycle.tau, obs.params, obs.state, self._M, self._ring,
            self._ring_k, cycle.skin_torque, cycle.skin_tangential, self._lp_gain,
            self._skin_lp, self._skin_tan_lp, self._th, c.skin_uncertainty, c.skin_friction,
            bool(cycle.contacts), c.skin_compensation, col.residual, self._th_eff,
            obs.integrates,
        )  # fmt: skip
        if self._check is None:  # the entry point for the cycle's types (M, C: pinocchio's)
            self._check = entry_point(
                kernels(_OBSERVER_KERNELS).observe_and_check, *(_scratch(a) for a in args)
            )
        self._ring_k, hit = self._check(*args)
        cycle.mass_matrix = self._M
        th = self._th_eff if c.skin_compensation else self._th
        if col.phase != "none" or not hit:
            return None
        ratio = np.abs(col.residual) / th
        above = np.flatnonzero(ratio > 1.0)
        link = int(above[-1])
        k = int(np.argmax(ratio))
        f = self.force_estimate(cycle.q, link, col.residual)
        col.link, col.force = link, f
        self.contact_point = None
        col.detections += 1
        col.phase = "detected"
        col.since = cycle.t
        reason = (
            f"collision (joints): joint {k} residual {col.residual[k]:.2f} N m > "
            f"{th[k]:.2f}, contact at link ≥ {self.robot.link_names[link]}, "
            f"|f̂| ≈ {float(np.linalg.norm(f)):.0f} N"
        )
        if self.supervisor.stopped:
            self.supervisor.events.append(SafetyEvent(cycle.t, "collision", reason))
            return None
        return reason

    def force_estimate(self, q: FloatArray, link: int, residual: FloatArray) -> FloatArray:
        """f̂ (3,) N on the robot at the centre of mass of ``link`` explaining ``residual``."""
        J = self.dynamics.point_jacobian(q, link, self.dynamics.parameters.coms[link])
        return estimate_contact_force(J, residual)

    def above(self, residual: FloatArray, fraction: float = 1.0) -> bool:
        """Whether some |r_i| > fraction · th_i."""
        return bool(np.any(np.abs(residual) > fraction * self._th))


def _scratch(a: object) -> object:
    """A copy of an argument of the same numba type (arrays in their own order, the
    arrays of a NamedTuple too), for building an entry point without side effects."""
    if isinstance(a, np.ndarray):
        return a.copy(order="K")
    if isinstance(a, tuple):
        items = [_scratch(x) for x in a]
        make: Any = type(a)
        return make(*items) if hasattr(a, "_fields") else tuple(items)
    return a


def _smooth(x: float) -> tuple[float, float]:
    """Smoothstep σ(x) = 3x² − 2x³ on [0, 1] and its derivative."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)


class CollisionReaction:
    """The command while a whole-arm collision is handled (category-1 stop, retreat,
    clamp release), and the way back (stateless: the state is ``s.collision``).

    Args:
        stop: the controller's protective stop (its robot, supervisor, resolver and
            period are this unit's too).
        config: the controller configuration (``[collision]``).
        monitor: the collision monitor (its observer, dynamics and thresholds).
    """

    def __init__(
        self, stop: ProtectiveStop, config: ControllerConfig, monitor: CollisionMonitor
    ) -> None:
        self.robot, self.supervisor, self.resolver = stop.robot, stop.supervisor, stop.resolver
        self.dt = stop.dt
        self.config = config.collision
        self.monitor = monitor
        self._t_retreat = config.collision.retreat_time

    def _tool(self, q: FloatArray) -> FloatArray:
        """The tool point (3,) m, base frame."""
        return np.asarray(self.robot.fk(q)[:3, 3])

    def engaged(self, s: ControllerState) -> bool:
        """Whether a collision is being handled."""
        return s.collision.phase != "none"

    def _start(self, cycle: Cycle, s: ControllerState) -> None:
        """Category-1 stop now: hold the measured posture; plan the retreat."""
        r, col, c = self.robot, s.collision, self.config
        s.q = np.clip(cycle.q, r.lower, r.upper)
        s.qd = np.zeros(r.dof)
        col.q_from = s.q.copy()
        col.q_goal = s.q.copy()
        col.still_since = math.inf
        f = col.force
        fn = float(np.linalg.norm(f))
        if c.reaction == "retreat" and c.retreat_distance > 0.0 and fn > 1e-9:
            dyn = self.monitor.dynamics
            p = self.monitor.contact_point
            J = dyn.point_jacobian(s.q, col.link, dyn.parameters.coms[col.link] if p is None else p)
            dx = c.retreat_distance * f / fn
            lam = 1e-2
            dq = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(3), dx)
            if p is None:
                # Joint-torque detection (point and direction estimated): the isolated
                # link is a lower bound, so the assumed point (its centre of mass) may be
                # near an axis the contact is far from, and J⁺Δx a large rotation (a
                # retreat "at the torso" swung cora's arm into an obstacle at 585 N).
                # No point of the arm moves more than RETREAT_SPREAD × the distance:
                # |Δx_any| ≤ Σ |Δq_i| R with R the arm's reach from any joint.
                frames = self.robot.joint_frames(s.q)
                reach = float(np.max(np.linalg.norm(frames[:, :3, 3] - self._tool(s.q), axis=1)))
                spread = float(np.sum(np.abs(dq))) * (reach + REACH_MARGIN)
                dq *= min(1.0, RETREAT_SPREAD * c.retreat_distance / max(spread, 1e-12))
                # A smoothstep over retreat_time, shortened so that its peak speed
                # 1.5 |Δq| / T keeps every joint's velocity limit.
                peak = 1.5 * np.abs(dq) / c.retreat_time
                with np.errstate(divide="ignore"):
                    k = float(np.min(np.where(peak > 0.0, r.velocity_limit / peak, np.inf)))
                dq *= min(1.0, k)
                self._t_retreat = -c.retreat_time  # < 0: smoothstep
            else:
                # Skin impact (point and direction measured): at constant joint speed
                # from the first cycle, as fast as the velocity limits allow,
                # T = max_i |Δq_i| / v_max,i (the command steps, as in the stop).
                fastest = float(np.max(np.abs(dq) / r.velocity_limit))
                self._t_retreat = max(fastest, 2 * self.dt)
            col.q_goal = np.clip(s.q + dq, r.lower, r.upper)
            col.phase = "retreat"
        else:
            col.phase = "hold"
        col.since = cycle.t

    def hold(self, cycle: Cycle, s: ControllerState) -> JointCommand:
        """This cycle's command; at standstill, resume if the supervisor grants it."""
        r, col, c, t = self.robot, s.collision, self.config, cycle.t
        if col.phase == "detected":
            self._start(cycle, s)
        if col.phase == "retreat":
            T = abs(self._t_retreat)
            step = col.q_goal - col.q_from
            if self._t_retreat < 0.0:
                x, dx = _smooth((t + self.dt - col.since) / T)
            else:
                x, dx = min((t + self.dt - col.since) / T, 1.0), 1.0
            s.q = col.q_from + x * step
            s.qd = np.clip(step * dx / T, -r.velocity_limit, r.velocity_limit)
            if x >= 1.0:
                s.qd = np.zeros(r.dof)
                col.phase, col.since = "hold", t
        elif col.phase == "clamp":
            th = self.monitor
            if not th.above(col.residual, c.release_fraction):
                s.qd = np.zeros(r.dof)
                col.phase = "released"
                self.supervisor.events.append(
                    SafetyEvent(
                        t,
                        "clamp released",
                        f"clamp released: residual below {c.release_fraction:g} × "
                        f"threshold after {t - col.since:.3f} s of yielding",
                    )
                )
                col.since = t
            else:
                vmax = np.minimum(c.admittance_speed_max, r.velocity_limit)
                s.qd = np.clip(c.admittance_gain * col.residual, -vmax, vmax)
                s.q = np.clip(s.q + s.qd * self.dt, r.lower, r.upper)
        else:
            s.qd = np.zeros(r.dof)
        if col.phase == "hold":
            if float(np.max(np.abs(cycle.qd))) < STANDSTILL_SPEED:
                col.still_since = min(col.still_since, t)
            if c.clamp_release and t - col.still_since >= c.clamp_wait:
                if self.monitor.above(col.residual):
                    col.phase, col.since = "clamp", t
                elif not self.monitor.above(col.residual, c.release_fraction):
                    # Nothing left to yield to: the stop and the retreat freed the contact.
                    col.phase = "released"
                    self.supervisor.events.append(
                        SafetyEvent(
                            t,
                            "clamp released",
                            f"clamp released: residual below {c.release_fraction:g} × "
                            f"threshold at standstill {t - col.since:.3f} s after the retreat",
                        )
                    )
                    col.since = t
        cmd = JointCommand(t, s.q.copy(), s.qd.copy())
        if (
            col.phase in ("hold", "released")
            and float(np.max(np.abs(cycle.qd))) < STANDSTILL_SPEED
            and self.supervisor.update_release(t, cycle.contacts)
        ):
            self.resolver.sync(s, s.q, np.zeros(r.dof))
            s.next_intervals = -math.inf
            col.phase = "none"
        return cmd
