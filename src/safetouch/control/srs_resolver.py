"""The redundancy path of an SRS arm: hand pose + arm angle α ↔ joints, in closed form.

The controller's behaviours work in task space (hand pose and α); this unit is the one
place that maps them to joints and back: the closed-form IK at (pose, α) on the branch
nearest the last target with the prefix (trunk) held, the rates of α the joints can
follow, the reach check of a target, and the re-sync of the intent to a configuration.
A non-SRS arm would bring its own resolver (damped least squares, null-space motion)
with the same methods.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property

import numpy as np

from safetouch import jit
from safetouch.control import attractor
from safetouch.control.config import ControllerConfig
from safetouch.control.state import ControllerState
from safetouch.model import srs
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot

_IK_KERNELS = "safetouch.model.ik_kernels"


class SRSResolver:
    """Closed-form IK of the SRS arm behind its prefix joints (:meth:`Robot.ik`).

    The cycle's IK calls go to :meth:`Robot.ik`'s kernel
    (:func:`safetouch.model.ik_kernels.ik_one`) directly, through its entry point
    (:func:`safetouch.jit.entry_point`): the cycle's poses, arm angles and joint arrays
    are already C-ordered float64 (the state's and the kernels' own arrays), so the
    public method's input boundary would only repeat checks. Any error status (out of
    reach, singular, no branch within the limits) is "no solution", as ``Robot.ik``'s
    exceptions were.
    """

    def __init__(self, robot: Robot, config: ControllerConfig) -> None:
        self.robot = robot
        self.config = config
        self._dof = robot.dof

    @cached_property
    def _ik(self) -> tuple[Callable[..., tuple[int, float, float]], srs.ArmParams]:
        """The IK kernel's entry point and this arm's parameters, built by :meth:`prime`
        (``HapticController.reset``, once it has compiled or loaded the kernel) or the
        first solve; not in the constructor, so a resolver that never solves in closed
        form (a subclass for an arm without one) never asks for the closed-form constants."""
        robot = self.robot
        n, p = robot.dof, robot.description.n_prefix
        params = srs.arm_params(robot.srs)
        robot.warm_up()
        entry = jit.entry_point(
            jit.kernels(_IK_KERNELS).ik_one,
            np.array(robot.description.T_base_tool_ref, dtype=float),
            0.0,
            np.zeros(p),
            0,
            np.zeros(n),
            params,
            True,
            np.empty((1, n)),
        )
        return entry, params

    def prime(self) -> None:
        """Build the IK kernel's entry point now (``HapticController.reset``), not in the
        first cycle (~1 ms of numba's typing)."""
        _ = self._ik

    def ik_near(
        self, T: FloatArray, alpha: float, prefix: FloatArray, near: FloatArray
    ) -> FloatArray | None:
        """``Robot.ik(T, alpha, prefix=prefix, near=near)``, or None where it raises.

        ``T`` (4, 4), ``prefix`` (p,) and ``near`` (n,): C-ordered float64 arrays (not
        checked: the cycle's own arrays)."""
        ik_one, params = self._ik
        out = np.empty((1, self._dof))
        count, _, _ = ik_one(T, float(alpha), prefix, 0, near, params, True, out)
        return out[0] if count == 1 else None

    def solve(self, T_des: FloatArray, s: ControllerState) -> FloatArray | None:
        """IK at the commanded α on the branch nearest the last target, or None."""
        return self.ik_near(T_des, s.alpha, s.prefix, s.q_ik)

    def reach_error(self, T: FloatArray, prefix: FloatArray) -> float:
        """How far (m) pose T's wrist centre lies outside the reachable shell around the
        shoulder at trunk angles ``prefix`` (≤ 0: reachable)."""
        return float(self.robot.redundancy_circle(T, prefix=prefix).reach[0])

    def sync(self, s: ControllerState, q: FloatArray, qd: FloatArray) -> None:
        """Make the task-space intent equal to configuration q (velocity qd)."""
        s.q = q.copy()
        s.qd = qd.copy()
        s.q_ik = q.copy()
        T = self.robot.fk(q)
        s.alpha = float(self.robot.arm_angle(q))
        s.alpha_pref = s.alpha
        s.alpha_rate = 0.0
        s.settling = False
        s.branch = int(self.robot.branch_of(q))
        s.prefix = q[: self.robot.description.n_prefix].copy()
        goal = s.target[:3, 3] if s.target is not None else T[:3, 3]
        s.hand = attractor.initial_hand_state(T[:3, 3], T[:3, :3], goal)
        s.hand_v = np.zeros(3)
