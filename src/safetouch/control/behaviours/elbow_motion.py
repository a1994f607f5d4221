"""Elbow self-motion: the ``"elbow"`` cuffs' pushes drive the arm angle α.

The dynamics are :mod:`safetouch.control.redundancy`'s (touch drive, preferred posture,
repellors at the edges of the feasible arc); this unit keeps α on the feasible arcs of
:meth:`Robot.feasible_arm_angles` (recomputed every ``elbow.interval_period``), heads
for the nearest arc when the constraints moved α out of every one, and limits α̇ and α̈
to what the joints can follow (the resolver's ∂q/∂α). Moving α at a fixed hand pose is
null-space motion: the hand does not move.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from safetouch.control import redundancy
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState, intent_pose
from safetouch.jit import entry_point, kernels
from safetouch.model import srs
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

if TYPE_CHECKING:
    from safetouch.control.redundancy_kernels import ElbowParams
    from safetouch.model.srs import ArmParams

_ARC_KERNELS = "safetouch.model.arc_kernels"

ARM_ANGLE_STEP = 1e-4
"""The finite difference (rad) of α by which ∂q/∂α is taken for the joints' caps."""


class ElbowMotion:
    """α as a behavioural variable on its feasible arc (SRS arms)."""

    role = "elbow"

    def __init__(self, robot: Robot, config: ControllerConfig, resolver: SRSResolver) -> None:
        self.robot = robot
        self.config = config
        self.resolver = resolver
        self.dt = config.cycle.dt
        e, c = config.elbow, robot.chain
        self._params: ElbowParams = kernels(redundancy.KERNELS).ElbowParams(
            e.deadband, e.admittance, e.lambda_preferred, e.repel_strength, e.repel_range,
            e.rate_max, e.accel_max, e.boundary_margin, self.dt, ARM_ANGLE_STEP,
            np.array(robot.velocity_limit, dtype=float),
            np.array(robot.acceleration_limit, dtype=float),
            np.array(c.point_frame, dtype=np.int64), np.array(c.point_joint, dtype=np.int64),
            np.array(c.points_local, dtype=float), np.array(c.points_ref, dtype=float),
        )  # fmt: skip
        self._obstacles: object = None  # the obstacle set ``_tables`` was built for
        self._tables = (np.zeros((0, 4)), np.zeros((0, 7)))

    @cached_property
    def _arm(self) -> ArmParams:
        """The closed-form IK's constants of the arm (built by :meth:`prime`)."""
        return srs.arm_params(self.robot.srs)

    @cached_property
    def _feasible(self) -> Callable[..., tuple[int, float, float, FloatArray]]:
        """:meth:`Robot.feasible_arm_angles`' kernel
        (:func:`~safetouch.model.arc_kernels.feasible_one`) through its entry point, built
        by :meth:`prime` in ``HapticController.reset``, after it loaded the kernel: the
        intent pose, the prefix and the obstacle tables are C-ordered float64 arrays, the
        branch an int and the margin a float every time, so the public method's input
        boundary (and the tables it packs on each call) would only repeat work."""
        arc = kernels(_ARC_KERNELS)
        p = self.robot.description.n_prefix
        return entry_point(
            arc.feasible_one, np.eye(4), np.zeros(p), 0, self._arm, 0, arc.NO_SPHERES,
            arc.NO_CAPSULES, 0.0, True, True,
        )  # fmt: skip

    def prime(self) -> None:
        """Build the IK constants and the entry points of the feasible arcs and of the α
        step now (``HapticController.reset``), not in the first cycle (~4 ms of numba's
        typing)."""
        _ = self._feasible
        redundancy.prime_alpha_step(self.robot, self._arm, self._params)

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """One step of α (and α̇) at this cycle's hand intent."""
        cfg, dt = self.config.elbow, self.dt
        T_des = intent_pose(s)
        self._update_arcs(cycle.t, T_des, s)
        # The arcs are disjoint: while α stays inside the last one, it is still the one.
        arc = s.arc
        if arc is None or not (arc[0] <= s.alpha <= arc[1]):
            arc = s.arc = redundancy.containing_arc(s.intervals, s.alpha)
        points, forces = cycle.push_arrays(self.role)
        rate = 0.0
        if arc is None:
            # Outside every feasible arc (the constraints moved): head for the nearest.
            near = redundancy.nearest_feasible(s.intervals, s.alpha)
            rate = 0.0 if near is None else math.copysign(cfg.rate_max, near - s.alpha)
            if near is not None and abs(near - s.alpha) < cfg.rate_max * dt:
                rate = (near - s.alpha) / dt
        moving = any(s.hand_v.tolist())  # (a list: cheaper than ndarray.any)
        share = 0.5 * (self.config.cycle.joint_speed_share if moving else 1.0)
        redundancy.alpha_step(
            s, cycle.frames, (points, forces), arc, rate, T_des, self._arm, share, self._params
        )

    def _update_arcs(self, t: float, T_des: np.ndarray, s: ControllerState) -> None:
        """Recompute the feasible arm angles when they are due: ``Robot.feasible_arm_angles
        (T_des, prefix=s.prefix, branch=s.branch, obstacles=s.obstacles,
        margin=elbow.obstacle_margin)``, none where it would raise (the kernel returns
        no intervals with an error status)."""
        if t < s.next_intervals:
            return
        cfg = self.config.elbow
        if s.obstacles is not self._obstacles:  # the tables, once per obstacle set
            self._obstacles = s.obstacles
            self._tables = kernels(_ARC_KERNELS).obstacle_tables(s.obstacles, cfg.obstacle_margin)
        spheres, capsules = self._tables
        _, _, _, s.intervals = self._feasible(
            T_des, s.prefix, 0, self._arm, int(s.branch), spheres, capsules,
            float(cfg.obstacle_margin), True, True,
        )  # fmt: skip
        s.next_intervals = t + cfg.interval_period
        s.arc = None
