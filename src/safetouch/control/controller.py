"""The haptic controller: skin contacts and a goal in, limit-safe joint commands out.

One call of :meth:`HapticController.step` is one fixed-rate cycle (default 1 kHz):

1. check the inputs (NaN/inf → protective stop, :func:`~safetouch.control.cycle.invalid_input`)
   and express the contacts in the base frame, sorted by their cuff's declared role
   (:class:`~safetouch.control.cycle.Sensing`);
2. the monitors (:mod:`~safetouch.control.behaviours.monitors`) decide whether to stop;
   while stopped, :class:`~safetouch.control.behaviours.ProtectiveStop` decelerates every
   joint at its acceleration limit to standstill (within ``safety.stop_time``) and holds;
3. otherwise the behaviours update the task-space intent, in order: ``"hand"`` cuffs
   guide the hand (:class:`~safetouch.control.behaviours.HandGuiding`; the goal motion
   pauses), else the hand follows the attractor dynamics to its target
   (:class:`~safetouch.control.behaviours.GoalMotion`); ``"elbow"`` cuffs drive the arm
   angle α along the elbow's redundancy circle
   (:class:`~safetouch.control.behaviours.ElbowMotion`, null-space motion);
4. :class:`~safetouch.control.joint_tracking.JointTracking` turns the intent into joints
   through the resolver (closed-form IK, :class:`~safetouch.control.srs_resolver.SRSResolver`),
   time-scales the step when the joints cannot follow it and keeps the command inside
   the position, velocity and acceleration limits.

All cycle-to-cycle state is one :class:`~safetouch.control.state.ControllerState`
(plus the supervisor's stop/resume machine); the units hold configuration only.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

import safetouch.jit
from safetouch.control import attractor
from safetouch.control.behaviours import (
    Behaviour,
    CollisionMonitor,
    CollisionReaction,
    GoalMotion,
    HandGuiding,
    Monitor,
    ProtectiveStop,
    ShoulderElevation,
    SkinMonitor,
    TrackingMonitor,
    TrunkMotion,
)
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Sensing, invalid_input
from safetouch.control.joint_tracking import JointTracking
from safetouch.control.nullspace import elbow_behaviour, resolver_for
from safetouch.control.power_force_limit import (
    LinkContactPoint,
    LinkSpeedLimiter,
    default_contact_points,
)
from safetouch.control.safety import SafetySupervisor
from safetouch.control.state import ControllerState
from safetouch.control.types import (
    ControllerStatus,
    JointCommand,
    JointState,
    SafetyEvent,
    SkinInput,
)
from safetouch.errors import (
    JointInputError,
    SafetouchError,
    TargetError,
    UnreachableTargetError,
)
from safetouch.model import kinematics as kin
from safetouch.model.dynamics import (
    RigidBodyDynamics,
    nominal_parameters,
    perturbed_parameters,
)
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.skin.cuff import SkinContact

#: The kernel modules of one cycle, compiled (or loaded) by :meth:`HapticController.reset`.
CYCLE_KERNELS = (
    "safetouch.control.limits_kernels",
    "safetouch.control.attractor_kernels",
    "safetouch.control.redundancy_kernels",
)


def _controller_dynamics(robot: Robot, config: ControllerConfig) -> RigidBodyDynamics:
    """The controller's own model of the arm: the robot's inertial parameters, masses and
    centres of mass off by up to ``collision.model_error`` (seeded by ``model_seed``), as
    a real controller's identified model differs from the real arm."""
    c = config.collision
    params = nominal_parameters(robot)
    if c.model_error > 0.0:
        rng = np.random.default_rng(int(c.model_seed))
        params = perturbed_parameters(params, rng, c.model_error)
    return RigidBodyDynamics(robot, params)


def _limiter(ctl: HapticController) -> LinkSpeedLimiter | None:
    """The ISO/TS 15066 link speed limiter of the configuration, or None if disabled."""
    p = ctl.config.pfl
    if not p.enabled:
        return None
    names = ctl.robot.link_names
    points = [
        LinkContactPoint(c.link, c.point, p.links.get(names[int(c.link)], p.body_region))
        for c in default_contact_points(ctl.robot, p.body_region)
    ]
    period = max(1, round(p.update_period / ctl.dt))
    return LinkSpeedLimiter(ctl.dynamics, points, period)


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
        robot: the robot model; its cuffs' declared ``role`` says which touches move the
            elbow and which guide the hand.
        config: controller settings (defaults if None).
        obstacles: obstacles the controller knows about (base frame).

    The controller initialises itself from the first measured state it sees (or call
    :meth:`reset`). It is deterministic: the same inputs give the same commands.

    Raises:
        ConfigError: ``safety.stop_time`` too short for the robot.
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
        self.safety = SafetySupervisor(self.config)
        self.state = ControllerState.empty(robot.dof, robot.description.n_prefix)
        self.set_obstacles(obstacles)
        self.resolver = resolver_for(robot, self.config)  # closed form or null space
        self.sensing = Sensing(robot, self.config.safety.release_force)
        self.dynamics = _controller_dynamics(robot, self.config)
        self.collision = CollisionMonitor(robot, self.config, self.safety, self.dynamics)
        # The skin first: it is the first and fastest signal where there is skin.
        self.monitors: tuple[Monitor, ...] = (
            TrackingMonitor(self.config),
            SkinMonitor(self.safety),
            self.collision,
        )
        self.stop = ProtectiveStop(robot, self.config, self.safety, self.resolver)
        self.reaction = CollisionReaction(self.stop, self.config, self.collision)
        self.trunk = TrunkMotion(robot, self.config, self.resolver)
        self.behaviours: tuple[Behaviour, ...] = (
            HandGuiding(self.config),
            self.trunk,
            ShoulderElevation(robot, self.config, self.resolver),
            GoalMotion(self.config),
            elbow_behaviour(robot, self.config, self.resolver),
        )
        # The loop skips the behaviours this robot and configuration switch off for good
        # (``active`` False from the start: no trunk, no shoulder elevation joint).
        self._running = tuple(b for b in self.behaviours if getattr(b, "active", True))
        self.joints = JointTracking(robot, self.config, self.resolver, _limiter(self))
        self._ready = False
        self._dof = robot.dof

    # --- set-up --------------------------------------------------------------------

    def reset(self, state: JointState) -> None:
        """Take the measured state as the starting command and the current posture.

        Raises:
            JointInputError: ``state.q`` malformed or outside the joint limits.
            UnreachableTargetError: a target set before the first state is out of reach
                (it is dropped).
        """
        r, s = self.robot, self.state
        q = kin.check_q(state.q, r.dof, "state.q")
        if not r.within_limits(q, tol=1e-9):
            bad = np.flatnonzero((q < r.lower - 1e-9) | (q > r.upper + 1e-9)).tolist()
            raise JointInputError(f"state.q is outside the joint limits (joints {bad}): {q}")
        q = np.clip(q, r.lower, r.upper)
        if s.target is not None and np.isnan(s.target[:3, :3]).any():
            s.target = s.target.copy()  # a new target (the behaviours cache per target)
            s.target[:3, :3] = r.fk(q)[:3, :3]
        unreachable = None
        if s.target is not None:
            unreachable = self._reach_problem(s.target, q[: r.description.n_prefix])
            if unreachable is not None:
                s.target = None
        self.resolver.sync(s, q, np.zeros(r.dof))
        if self.config.elbow.preferred_shift:
            # A scripted elbow self-motion: α relaxes to the shifted posture, hand held.
            s.alpha_pref = s.alpha + self.config.elbow.preferred_shift
        s.restart_behaviours()
        self.collision.reset()
        # Compile (once per checkout) or load every kernel of the cycle now, not in the
        # first cycle: limits, attractor, IK and feasible arm angles (pure functions).
        safetouch.jit.warm_up(*CYCLE_KERNELS)
        r.warm_up()  # the IK and feasible-arc kernels, before the first cycle
        self.resolver.prime()  # and the entry points the first cycle would otherwise build
        for b in self.behaviours:
            prime = getattr(b, "prime", None)
            if prime is not None:
                prime()
        T = r.fk(q)
        with contextlib.suppress(SafetouchError, ValueError):  # e.g. a singular start
            r.ik(T, s.alpha, prefix=s.prefix, near=q)
            r.feasible_arm_angles(
                T,
                prefix=s.prefix,
                branch=s.branch,
                obstacles=s.obstacles,
                margin=self.config.elbow.obstacle_margin,
            )
        self._ready = True
        if unreachable is not None:
            raise unreachable

    def set_target(self, target: ArrayLike) -> None:
        """Goal of the hand: a (3,) position (orientation kept) or a (4, 4) pose.

        Raises:
            TargetError: malformed, NaN/inf or a non-rotation; the old target stays.
            UnreachableTargetError: (a ``TargetError`` and an ``UnreachableError``) the
                arm cannot reach it with the trunk held: the message and ``distance``
                say by how much (m); the old target stays. Before the first state the
                check waits for :meth:`reset`.
        """
        s = self.state
        # Before the first cycle the hand's orientation is not known yet: a position-only
        # target takes it at reset.
        rot = s.hand.rotation if self._ready else np.full((3, 3), np.nan)
        T = _pose(target, np.eye(3))
        if np.asarray(target).shape == (3,):
            T[:3, :3] = rot
        if self._ready:
            unreachable = self._reach_problem(T, self.trunk.reach_prefix(T, s))
            if unreachable is not None:
                raise unreachable
        s.target = T
        if self._ready:
            s.hand = attractor.initial_hand_state(s.hand.position, s.hand.rotation, T[:3, 3])

    def _reach_problem(self, T: FloatArray, prefix: FloatArray) -> UnreachableTargetError | None:
        """The error for a target T out of reach at trunk angles ``prefix``, or None."""
        out = self.resolver.reach_error(T, prefix)
        if out <= 0.0:
            return None
        p = ", ".join(f"{x:.3f}" for x in T[:3, 3])
        return UnreachableTargetError(
            f"target at ({p}) m is out of reach by {out:.4f} m: its wrist centre lies that "
            f"far outside the shell the {self.robot.name} arm reaches with the trunk held",
            out,
        )

    def clear_target(self) -> None:
        """No goal: the hand holds its pose."""
        self.state.target = None

    def set_obstacles(self, obstacles: Sequence[Sphere | Capsule]) -> None:
        """Replace the known obstacles (the feasible α are recomputed next cycle)."""
        obstacles = tuple(obstacles)
        s = self.state
        s.obstacles = obstacles
        s.packed_obstacles = attractor.pack_obstacles(obstacles)
        s.next_intervals = -np.inf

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
        return self.state.obstacles

    @property
    def arm_angle(self) -> float:
        """Commanded arm angle α (rad, unwrapped)."""
        return self.state.alpha

    @property
    def target(self) -> FloatArray | None:
        """(4, 4) current goal pose, or None."""
        return None if self.state.target is None else self.state.target.copy()

    @property
    def ik_failures(self) -> int:
        """Cycles in which no IK solution was found (the arm held)."""
        return self.state.ik_failures

    # --- the cycle -----------------------------------------------------------------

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
        s = self.state
        skin_in = SkinInput.coerce(skin, t)
        cycle = self.sensing.cycle(state, skin_in, t, s.hand, s.alpha, s.q)
        if cycle is None:  # the inputs fail ``invalid_input``: it says why
            self.safety.trigger(t, str(invalid_input(state, skin_in, t, self._dof)))
            return self.stop.command(s, t)
        for monitor in self.monitors:
            why = monitor.check(cycle, s)
            if why is not None:
                self.safety.trigger(t, why)
        if self.safety.stopped:
            if self.reaction.engaged(s):
                return self.reaction.hold(cycle, s)
            return self.stop.hold(cycle, s)
        for behaviour in self._running:
            behaviour.update(cycle, s)
        cmd = self.joints.command(cycle, s)
        if cmd is None:
            self.safety.trigger(t, "internal: non-finite command suppressed")
            return self.stop.command(s, t)
        return cmd

    @property
    def mode(self) -> str:
        """What the controller does now: task, guiding, hold, stopping or stopped."""
        s = self.state
        if self.safety.stopped:
            return "stopping" if np.any(s.qd) else "stopped"
        if s.guiding:
            return "guiding"
        return "task" if s.target is not None else "hold"

    def status(self) -> ControllerStatus:
        """A snapshot of the controller after the last cycle."""
        s = self.state
        goal = s.target[:3, 3] if s.target is not None else s.hand.position
        return ControllerStatus(
            mode=self.mode,
            arm_angle=s.alpha,
            arm_angle_rate=s.alpha_rate,
            hand_target=np.array(goal),
            hand_velocity=np.array(s.hand_v),
            events=tuple(self.safety.events),
            ik_failures=s.ik_failures,
        )
