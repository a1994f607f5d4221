"""The haptic controller: skin contacts and a goal in, limit-safe joint commands out.

One call of :meth:`HapticController.step` is one fixed-rate cycle (default 1 kHz):

1. check the inputs (NaN/inf → protective stop) and express the contacts in the base
   frame from the measured configuration;
2. the :class:`~safetouch.control.safety.SafetySupervisor` decides whether to stop;
3. otherwise the behaviours update the task-space intent: forearm contacts guide the
   hand (admittance; the goal motion pauses), else the hand follows the attractor
   dynamics to its target; upper-arm contacts drive the arm angle α along the elbow's
   redundancy circle (null-space motion: the hand pose does not change), repelled from
   the forbidden sectors of :meth:`Robot.feasible_arm_angles`;
4. the closed-form IK at (hand pose, α) gives the joint target, on the branch closest to
   the last command, with the prefix (trunk) held;
5. if the joints cannot follow that step, the whole task-space step is time-scaled
   (:func:`~safetouch.control.limits.feasible_scale`) so the hand stays on its path, and
   :func:`~safetouch.control.limits.velocity_bounds` keeps the command inside the
   position, velocity and acceleration limits.

While stopped, the command decelerates every joint at its acceleration limit to
standstill (within ``safety.stop_time`` by construction) and holds it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from safetouch.control import attractor, attractor_kernels, guidance, limits_kernels, redundancy
from safetouch.control.config import ControllerConfig
from safetouch.control.limits import (
    feasible_scale,
    limit_velocity,
    stopping_velocity,
    track,
    velocity_bounds,
)
from safetouch.control.safety import SafetySupervisor
from safetouch.control.types import (
    ControllerStatus,
    JointCommand,
    JointState,
    SafetyEvent,
    SkinInput,
)
from safetouch.errors import ConfigError, SafetouchError, TargetError
from safetouch.model import kinematics as kin
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray, cross, exp_so3, log_so3, norm3
from safetouch.model.robot import Robot
from safetouch.skin.cuff import BaseContact, SkinContact

#: If the commanded hand lags its intent by more than this, the intent re-syncs (m).
_RESYNC_DISTANCE = 0.02


_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


def _finite(*arrays: FloatArray) -> bool:
    """Whether every entry is finite (a sum of finite numbers is; NaN or ±inf is not)."""
    return all(math.isfinite(float(a.sum())) for a in arrays)


def _pose(target: ArrayLike, rotation: FloatArray) -> FloatArray:
    T = np.asarray(target, dtype=float)
    if T.shape == (3,):
        out = np.eye(4)
        out[:3, :3] = rotation
        out[:3, 3] = T
        T = out
    if T.shape != (4, 4):
        raise TargetError(f"target must be a (3,) position or a (4, 4) pose, got {T.shape}")
    if not np.isfinite(T).all():
        raise TargetError("target contains NaN or inf")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise TargetError("target rotation is not a rotation matrix")
    return T


class HapticController:
    """Attractor dynamics, elbow self-motion, hand guiding and a protective stop.

    Args:
        robot: the robot model.
        config: controller settings (defaults if None).
        obstacles: obstacles the controller knows about (base frame).

    The controller initialises itself from the first measured state it sees (or call
    :meth:`reset`). It is deterministic: the same inputs give the same commands.
    """

    def __init__(
        self,
        robot: Robot,
        config: ControllerConfig | None = None,
        obstacles: Sequence[Sphere | Capsule] = (),
    ) -> None:
        self.robot = robot
        self.config = config or ControllerConfig()
        self.dt = self.config.cycle.dt
        self._obstacles: tuple[Sphere | Capsule, ...] = ()
        self.set_obstacles(obstacles)
        self.safety = SafetySupervisor(self.config)
        d = robot.description
        p = d.n_prefix
        self._upper_links = set(range(p, p + 3))
        self._fore_links = set(range(p + 3, p + 7))
        self._link_index = {name: i for i, name in enumerate(robot.link_names)}
        self._decel = robot.acceleration_limit.copy()
        worst = float(np.max(robot.velocity_limit / self._decel))
        if worst > self.config.safety.stop_time + 1e-9:
            raise ConfigError(
                f"safety.stop_time {self.config.safety.stop_time:g} s is shorter than the "
                f"{worst:.3g} s {robot.name} needs to stop from full speed"
            )
        self._n = robot.dof
        self._ready = False
        self._target: FloatArray | None = None
        self.ik_failures = 0

    # --- set-up --------------------------------------------------------------------

    def reset(self, state: JointState) -> None:
        """Take the measured state as the starting command and the current posture."""
        q = kin.check_q(state.q, self.robot.dof, "state.q")
        if not self.robot.within_limits(q, tol=1e-9):
            raise ValueError(f"state.q is outside the joint limits: {q}")
        q = np.clip(q, self.robot.lower, self.robot.upper)
        if self._target is not None and np.isnan(self._target[:3, :3]).any():
            self._target[:3, :3] = self.robot.fk(q)[:3, :3]
        self._sync(q, np.zeros(self.robot.dof))
        self._intervals: FloatArray = np.array([[-math.pi, math.pi]])
        self._arc: tuple[float, float] | None = None  # the arc of _intervals around α
        self._next_intervals = -math.inf
        self._guiding = False
        self._guide_v = np.zeros(3)
        self._last_guide_t = -math.inf
        # Compile (once per checkout) or load every kernel of the cycle now, not in the
        # first cycle: limits, attractor, IK and feasible arm angles (pure functions).
        limits_kernels.warm_up()
        attractor_kernels.warm_up()
        T = self.robot.fk(q)
        with contextlib.suppress(SafetouchError, ValueError):  # e.g. a singular start
            self.robot.ik(T, self._alpha, prefix=self._prefix, near=q)
            self.robot.feasible_arm_angles(
                T,
                prefix=self._prefix,
                branch=self._branch,
                obstacles=self._obstacles,
                margin=self.config.elbow.obstacle_margin,
            )
        self._ready = True

    def _sync(self, q: FloatArray, qd: FloatArray) -> None:
        """Make the task-space intent equal to configuration q."""
        self._q = q.copy()
        self._qd = qd.copy()
        self._q_ik = q.copy()
        T = self.robot.fk(q)
        self._alpha = float(self.robot.arm_angle(q))
        self._alpha_pref = self._alpha
        self._alpha_rate = 0.0
        self._settling = False
        self._branch = int(self.robot.branch_of(q))
        self._prefix = q[: self.robot.description.n_prefix].copy()
        goal = self._target[:3, 3] if self._target is not None else T[:3, 3]
        self._hand = attractor.initial_hand_state(T[:3, 3], T[:3, :3], goal)
        self._hand_v = np.zeros(3)

    def set_target(self, target: ArrayLike) -> None:
        """Goal of the hand: a (3,) position (orientation kept) or a (4, 4) pose.

        Raises:
            TargetError: malformed, NaN/inf or a non-rotation; the old target stays.
        """
        # Before the first cycle the hand's orientation is not known yet: a position-only
        # target takes it at reset.
        rot = self._hand.rotation if self._ready else np.full((3, 3), np.nan)
        T = _pose(target, np.eye(3))
        if np.asarray(target).shape == (3,):
            T[:3, :3] = rot
        self._target = T
        if self._ready:
            self._hand = attractor.initial_hand_state(
                self._hand.position, self._hand.rotation, self._target[:3, 3]
            )

    def clear_target(self) -> None:
        """No goal: the hand holds its pose."""
        self._target = None

    def set_obstacles(self, obstacles: Sequence[Sphere | Capsule]) -> None:
        """Replace the known obstacles (the feasible α are recomputed next cycle).

        Raises:
            ConfigError: a point obstacle (radius 0) with ``attractor.delta_theta`` 0: its
                repellor would have zero range σ.
        """
        obstacles = tuple(obstacles)
        if self.config.attractor.delta_theta <= 0 and any(o.radius <= 0 for o in obstacles):
            raise ConfigError(
                "attractor.delta_theta = 0 and an obstacle of radius 0: the repellor's range "
                "σ = atan(tan(Δθ/2) + R/(R + d)) would be 0; give one of them a size"
            )
        self._obstacles = obstacles
        self._packed_obstacles = attractor.pack_obstacles(self._obstacles)
        self._next_intervals = -math.inf

    def resume(self) -> None:
        """Request a resume after a protective stop (granted once contacts are released)."""
        self.safety.request_resume()

    @property
    def events(self) -> list[SafetyEvent]:
        """Every stop and resume so far."""
        return self.safety.events

    @property
    def obstacles(self) -> tuple[Sphere | Capsule, ...]:
        """The known obstacles (change them with :meth:`set_obstacles`)."""
        return self._obstacles

    @property
    def arm_angle(self) -> float:
        """Commanded arm angle α (rad, unwrapped)."""
        return self._alpha

    @property
    def target(self) -> FloatArray | None:
        """(4, 4) current goal pose, or None."""
        return None if self._target is None else self._target.copy()

    # --- the cycle -----------------------------------------------------------------

    def _base_contacts(
        self, contacts: Sequence[SkinContact], F: FloatArray, qd: FloatArray
    ) -> tuple[list[BaseContact], list[int], list[float]]:
        """Contacts in the base frame, their link indices and surface-point speeds (m/s)."""
        out: list[BaseContact] = []
        links: list[int] = []
        speeds: list[float] = []
        if not contacts:
            return out, links, speeds
        cols = kin.space_columns(self.robot.chain, F)  # (n, 6)
        for c in contacts:
            i = self._link_index.get(c.link)
            if i is None:
                raise ValueError(f"contact on unknown link {c.link!r}")
            b = c.in_base(F[i])
            # Velocity of the surface point: Σⱼ≤ᵢ (vⱼ + ωⱼ × p) q̇ⱼ = v_s + ω_s × p for the
            # link's spatial twist (v_s, ω_s) = Σⱼ≤ᵢ ξ'ⱼ q̇ⱼ.
            twist = qd[: i + 1] @ cols[: i + 1]
            out.append(b)
            links.append(i)
            speeds.append(norm3(twist[:3] + cross(twist[3:], b.point)))
        return out, links, speeds

    def _stop_command(self, t: float) -> JointCommand:
        qd_stop = stopping_velocity(self._qd, self.dt, self._decel)
        qd = limit_velocity(
            self._q,
            self._qd,
            qd_stop,
            self.dt,
            self.robot.lower,
            self.robot.upper,
            self.robot.velocity_limit,
            self.robot.acceleration_limit,
        )
        self._q = np.clip(self._q + qd * self.dt, self.robot.lower, self.robot.upper)
        self._qd = qd
        return JointCommand(t, self._q.copy(), qd.copy())

    def step(
        self, state: JointState, skin: SkinInput | Sequence[SkinContact] | None, t: float
    ) -> JointCommand:
        """One control cycle.

        Args:
            state: measured joint state.
            skin: a :class:`SkinInput` (stamp, contacts, faults) or a plain sequence of
                contacts (taken as a fresh frame at ``t``).
            t: cycle time (s).

        Returns:
            The command for this period, inside every limit and never NaN.
        """
        if not self._ready:
            self.reset(state)
        skin_in = SkinInput.coerce(skin, t)
        q_meas = np.asarray(state.q, dtype=float)
        qd_meas = np.asarray(state.qd, dtype=float)
        n = self._n
        reason = None
        if q_meas.shape != (n,) or qd_meas.shape != (n,):
            reason = f"measured state has shapes {q_meas.shape}, {qd_meas.shape}, not ({n},)"
        elif not _finite(q_meas, qd_meas):
            reason = "measured joint state contains NaN or inf"
        elif not math.isfinite(t) or not math.isfinite(skin_in.stamp):
            reason = "time or skin stamp is not finite"
        else:
            for c in skin_in.contacts:
                point, normal = np.asarray(c.point, float), np.asarray(c.normal, float)
                if not (_finite(point, normal) and math.isfinite(float(c.force))):
                    reason = f"contact on {c.cuff} contains NaN or inf"
                    break
        if reason is not None:
            self.safety.trigger(t, reason)
            return self._stop_command(t)
        err = float(np.max(np.abs(q_meas - self._q)))
        if err > self.config.safety.tracking_error_max:
            self.safety.trigger(
                t, f"tracking error {err:.3f} rad > {self.config.safety.tracking_error_max:g} rad"
            )
        _, F = kin.fk_and_frames(self.robot.chain, q_meas)
        contacts, links, speeds = self._base_contacts(skin_in.contacts, F, qd_meas)
        why = self.safety.check(t, skin_in, contacts, speeds)
        if why is not None:
            self.safety.trigger(t, why)
        if self.safety.stopped:
            cmd = self._stop_command(t)
            if not np.any(cmd.qd) and self.safety.update_release(t, contacts):
                self._sync(self._q, np.zeros(n))
                self._next_intervals = -math.inf
            return cmd
        return self._task_cycle(t, contacts, links, F)

    def _task_cycle(
        self, t: float, contacts: list[BaseContact], links: list[int], F: FloatArray
    ) -> JointCommand:
        """The task step (hand, arm angle, IK, limits); F: (n, 4, 4) measured link frames."""
        cfg, dt = self.config, self.dt
        touching = [
            (c, i)
            for c, i in zip(contacts, links, strict=True)
            if c.contact.force >= cfg.safety.release_force
        ]
        upper = [c for c, i in touching if i in self._upper_links]
        fore = [c for c, i in touching if i in self._fore_links]

        # Hand: guiding (forearm) or goal motion.
        hand_prev, alpha_prev = self._hand, self._alpha
        f_hand = sum((c.force_vector for c in fore), np.zeros(3)) if fore else _ZERO3
        if fore and norm3(f_hand) > cfg.guiding.deadband:
            self._last_guide_t = t
            self._guiding = True
        if self._guiding:
            self._guide_v = guidance.admittance_step(self._guide_v, f_hand, cfg.guiding, dt)
            v = attractor.barrier(
                self._hand.position,
                self._guide_v,
                self._packed_obstacles,
                cfg.attractor.obstacle_margin + cfg.attractor.tracking_allowance,
                cfg.attractor.barrier_gain,
                dt,
            )
            h = self._hand
            self._hand = attractor.HandState(h.position + v * dt, h.rotation, h.heading, 0.0, v)
            self._hand_v = v
            released = t - self._last_guide_t >= cfg.guiding.release_time
            if released and norm3(self._guide_v) < 1e-3:
                self._guiding = False
                self._guide_v = np.zeros(3)
                if not cfg.guiding.resume_task:
                    self._target = None  # hold the pose the person left it in
                goal = self._hand.position if self._target is None else self._target[:3, 3]
                self._hand = attractor.initial_hand_state(
                    self._hand.position, self._hand.rotation, goal
                )
        elif self._target is not None:
            self._hand, self._hand_v = attractor.hand_step(
                self._hand,
                self._target[:3, 3],
                self._target[:3, :3],
                self._packed_obstacles,
                cfg.attractor,
                dt,
            )
        else:
            self._hand_v = np.zeros(3)
        T_des = np.eye(4)
        T_des[:3, :3] = self._hand.rotation
        T_des[:3, 3] = self._hand.position

        # Elbow: α dynamics on the feasible arc.
        if t >= self._next_intervals:
            try:
                self._intervals = self.robot.feasible_arm_angles(
                    T_des,
                    prefix=self._prefix,
                    branch=self._branch,
                    obstacles=self.obstacles,
                    margin=cfg.elbow.obstacle_margin,
                )
            except (SafetouchError, ValueError):
                self._intervals = np.zeros((0, 2))
            self._next_intervals = t + cfg.elbow.interval_period
            self._arc = None
        # The arcs are disjoint: while α stays inside the last one, it is still the one.
        arc = self._arc
        if arc is None or not (arc[0] <= self._alpha <= arc[1]):
            arc = self._arc = redundancy.containing_arc(self._intervals, self._alpha)
        drive, felt = (
            redundancy.touch_drive(upper, kin.points_from_frames(self.robot.chain, F), cfg.elbow)
            if upper
            else (0.0, False)
        )
        if arc is None:
            # Outside every feasible arc (the constraints moved): head for the nearest.
            near = redundancy.nearest_feasible(self._intervals, self._alpha)
            rate = 0.0 if near is None else math.copysign(cfg.elbow.rate_max, near - self._alpha)
            if near is not None and abs(near - self._alpha) < cfg.elbow.rate_max * dt:
                rate = (near - self._alpha) / dt
        else:
            # Touched: the contact drives α. Just released: α̇ brakes to zero and the
            # posture where it comes to rest becomes the preferred one.
            if felt:
                self._settling = True
            elif self._settling and abs(self._alpha_rate) < 1e-9:
                self._settling = False
            push = drive if felt else (0.0 if self._settling else None)
            rate = redundancy.arm_angle_rate(self._alpha, self._alpha_pref, push, arc, cfg.elbow)
        rate_cap, accel_cap = (
            self._arm_angle_caps(T_des) if rate or self._alpha_rate else (math.inf, math.inf)
        )
        rate = redundancy.limit_rate(
            rate, self._alpha_rate, self._alpha, arc, cfg.elbow, dt, rate_cap, accel_cap
        )
        alpha = redundancy.clamp_to_arc(self._alpha + rate * dt, arc, cfg.elbow.boundary_margin)
        if self._settling:
            self._alpha_pref = alpha
        self._alpha_rate = (alpha - self._alpha) / dt
        self._alpha = alpha

        # IK on the closest branch, prefix held; time-scale the step if the joints cannot
        # follow it, so the hand stays on its path (and still during self-motion).
        lim = (
            self.robot.lower,
            self.robot.upper,
            self.robot.velocity_limit,
            self.robot.acceleration_limit,
        )
        lo, hi = velocity_bounds(self._q, self._qd, dt, *lim)
        # A moving hand is time-scaled to keep the joints below a share of their speed
        # limit, so that any joint can still reverse quickly when the path asks it to;
        # pure self-motion (the hand still) may use the joints' full speed.
        share = cfg.cycle.joint_speed_share if self._hand_v.any() else 1.0
        soft = share * self.robot.velocity_limit
        q_ik = self._solve(T_des)
        if q_ik is not None:
            scale = feasible_scale(
                (q_ik - self._q) / dt,
                np.maximum(lo, np.minimum(-soft, hi)),
                np.minimum(hi, np.maximum(soft, lo)),
            )
            if scale > 1.0 and self.obstacles and self._hand_v.any():
                # A longer step than the barrier allowed could enter a margin.
                scale = 1.0
            if abs(scale - 1.0) > 1e-9:
                T_des = self._blend(hand_prev, alpha_prev, scale)
                q_ik = self._solve(T_des)
        if q_ik is None:
            self.ik_failures += 1
            self._hand, self._alpha, self._alpha_rate = hand_prev, alpha_prev, 0.0
            self._hand_v = np.zeros(3)
            self._guide_v = np.zeros(3)
            q_ik = self._q_ik
        # Track the IK target: its velocity fed forward, plus any residual error closed no
        # faster than the braking curve allows (no overshoot under the acceleration limit).
        v_ff = (q_ik - self._q_ik) / dt
        self._q_ik = q_ik
        r = self.robot
        tracked = track(self._q, q_ik, v_ff, lo, hi, r.lower, r.upper, r.acceleration_limit, dt)
        if tracked is None:
            self.safety.trigger(t, "internal: non-finite command suppressed")
            return self._stop_command(t)
        q_new, qd, held_back = tracked
        self._q, self._qd = q_new, qd
        if held_back > 1e-9:
            # Limited: if the hand falls far behind its intent, the intent waits for it.
            T_cmd = self.robot.fk(q_new)
            if norm3(T_cmd[:3, 3] - T_des[:3, 3]) > _RESYNC_DISTANCE:
                self._sync(q_new, qd)
        return JointCommand(t, q_new.copy(), qd.copy())

    def _arm_angle_caps(self, T_des: FloatArray) -> tuple[float, float]:
        """|α̇| and |α̈| the joints can follow, from ∂q/∂α by a finite difference of the IK.

        Self-motion may use half of each joint's speed (the share left over when the hand
        moves) and half of its acceleration; the other half stays for the hand.
        """
        h = 1e-4
        try:
            q_a = self.robot.ik(T_des, self._alpha, prefix=self._prefix, near=self._q_ik)
            q_b = self.robot.ik(T_des, self._alpha + h, prefix=self._prefix, near=q_a)
        except (SafetouchError, ValueError):
            return math.inf, math.inf
        dq = np.abs(q_b - q_a) / h + 1e-9
        share = 0.5 * (1.0 if not self._hand_v.any() else self.config.cycle.joint_speed_share)
        rate = float(np.min(share * self.robot.velocity_limit / dq))
        accel = float(np.min(0.5 * self.robot.acceleration_limit / dq))
        return rate, accel

    def _solve(self, T_des: FloatArray) -> FloatArray | None:
        """IK at the commanded α on the branch nearest the last target, or None."""
        try:
            return self.robot.ik(T_des, self._alpha, prefix=self._prefix, near=self._q_ik)
        except (SafetouchError, ValueError):
            return None

    def _blend(self, hand_prev: attractor.HandState, alpha_prev: float, s: float) -> FloatArray:
        """Shrink this cycle's task-space step to a share s of it; returns the pose."""
        h = self._hand
        R = hand_prev.rotation @ exp_so3(s * log_so3(hand_prev.rotation.T @ h.rotation))
        p = hand_prev.position + s * (h.position - hand_prev.position)
        # Slowed down (s < 1): the behaviours' velocities are what was executed. Carried
        # on (s > 1, the joints cannot brake as hard as asked): the step was longer, but
        # the behaviours keep the velocities they asked for, or they would compound.
        k = min(s, 1.0)
        self._hand = attractor.HandState(p, R, h.heading, h.speed * k, h.velocity * k)
        self._hand_v = self._hand_v * s
        self._guide_v = self._guide_v * k
        self._alpha = alpha_prev + s * (self._alpha - alpha_prev)
        self._alpha_rate *= k
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        return T

    @property
    def mode(self) -> str:
        """What the controller does now: task, guiding, hold, stopping or stopped."""
        if self.safety.stopped:
            return "stopping" if np.any(self._qd) else "stopped"
        if self._guiding:
            return "guiding"
        return "task" if self._target is not None else "hold"

    def status(self) -> ControllerStatus:
        """A snapshot of the controller after the last cycle."""
        mode = self.mode
        goal = self._target[:3, 3] if self._target is not None else self._hand.position
        return ControllerStatus(
            mode=mode,
            arm_angle=self._alpha,
            arm_angle_rate=self._alpha_rate,
            hand_target=np.array(goal),
            hand_velocity=np.array(self._hand_v),
            events=tuple(self.safety.events),
            ik_failures=self.ik_failures,
        )
