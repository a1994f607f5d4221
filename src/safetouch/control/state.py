"""The controller's whole state, in one place: what the behaviours read and write.

:class:`ControllerState` is complete after ``HapticController.__init__`` (placeholders
until the first measured state, see :meth:`ControllerState.empty`); no unit keeps
cycle-to-cycle state of its own except the :class:`~safetouch.control.safety.SafetySupervisor`
(the stop/resume machine and its event log).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from safetouch.control import attractor
from safetouch.control.attractor import HandState
from safetouch.jit import entry_point, kernels
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray


@dataclass(eq=False)
class CollisionState:
    """The collision handling's part of the controller state.

    Attributes:
        phase: ``"none"``, ``"detected"``, ``"retreat"``, ``"hold"``, ``"clamp"`` or ``"released"``.
        since: when the phase began (s).
        residual: (n,) skin-compensated residual r_eff of the last cycle (N·m).
        link: isolated contact link (lower bound) of the detection, or -1.
        force: (3,) estimated contact force on the robot at detection (N, base frame).
        q_from, q_goal: (n,) the retreat's start and end (rad).
        still_since: when the measured joints came to standstill (s), or inf.
        detections: collisions detected so far.
    """

    residual: FloatArray
    phase: str = "none"
    since: float = 0.0
    link: int = -1
    force: FloatArray = field(default_factory=lambda: np.zeros(3))
    q_from: FloatArray = field(default_factory=lambda: np.zeros(0))
    q_goal: FloatArray = field(default_factory=lambda: np.zeros(0))
    still_since: float = math.inf
    detections: int = 0


@dataclass(eq=False)
class ControllerState:
    """Mutable state of one :class:`~safetouch.control.controller.HapticController`.

    Attributes:
        q, qd: (n,) last command (rad, rad/s).
        q_ik: (n,) last IK target (rad).
        alpha: commanded arm angle α (rad, unwrapped).
        alpha_pref: preferred arm angle, where α rests untouched (rad).
        alpha_rate: α̇ of the last cycle (rad/s).
        settling: the elbow was just released and α̇ is braking to rest.
        branch: IK branch of the posture (0–7).
        prefix: (p,) trunk (prefix) angles, held (rad).
        hand: behavioural state of the hand (pose intent, heading, speed).
        hand_v: (3,) hand velocity commanded this cycle (m/s).
        guiding: a person guides the hand (goal motion paused).
        guide_v: (3,) admittance velocity of the guiding (m/s).
        last_guide_t: last time a guiding force was felt (s).
        intervals: (k, 2) feasible arm angles of the last recomputation (rad).
        arc: the arc of ``intervals`` that holds α, unwrapped, or None.
        next_intervals: when the feasible arm angles are recomputed next (s).
        target: (4, 4) goal pose of the hand, or None (hold).
        obstacles: the obstacles the controller knows (base frame).
        packed_obstacles: the same, packed (k, 7) for the kernels.
        collision: the whole-arm collision handling's state.
        ik_failures: cycles in which no IK solution was found (the arm held).
    """

    q: FloatArray
    qd: FloatArray
    q_ik: FloatArray
    alpha: float
    alpha_pref: float
    alpha_rate: float
    settling: bool
    branch: int
    prefix: FloatArray
    hand: HandState
    hand_v: FloatArray
    guiding: bool
    guide_v: FloatArray
    last_guide_t: float
    intervals: FloatArray
    arc: tuple[float, float] | None
    next_intervals: float
    target: FloatArray | None
    obstacles: tuple[Sphere | Capsule, ...]
    packed_obstacles: FloatArray
    collision: CollisionState
    ik_failures: int = 0

    @classmethod
    def empty(cls, dof: int, n_prefix: int) -> ControllerState:
        """Placeholders before the first measured state (``reset`` fills them)."""
        z3 = np.zeros(3)
        return cls(
            q=np.zeros(dof),
            qd=np.zeros(dof),
            q_ik=np.zeros(dof),
            alpha=0.0,
            alpha_pref=0.0,
            alpha_rate=0.0,
            settling=False,
            branch=0,
            prefix=np.zeros(n_prefix),
            hand=HandState(z3.copy(), np.eye(3), np.array([1.0, 0.0, 0.0]), 0.0, z3.copy()),
            hand_v=z3.copy(),
            guiding=False,
            guide_v=z3.copy(),
            last_guide_t=-math.inf,
            intervals=np.array([[-math.pi, math.pi]]),
            arc=None,
            next_intervals=-math.inf,
            target=None,
            obstacles=(),
            packed_obstacles=np.empty((0, 7)),
            collision=CollisionState(np.zeros(dof)),
        )

    def restart_behaviours(self) -> None:
        """Forget the behaviours' memory (guiding, the feasible arcs) for a fresh start."""
        self.intervals = np.array([[-math.pi, math.pi]])
        self.arc = None
        self.next_intervals = -math.inf
        self.guiding = False
        self.guide_v = np.zeros(3)
        self.last_guide_t = -math.inf


_pose_cache: list[tuple[HandState, FloatArray]] = []
_POSE: list[Callable[..., None]] = []
"""The compiled entry point of ``attractor_kernels.pose_into``, once built."""


def prime_intent_pose() -> None:
    """Build :func:`intent_pose`'s kernel entry point (once per process; ``JointTracking``
    does, so that no cycle pays for numba's typing). The kernel takes float64 arrays of
    any layout: every hand state's rotation and position are float64 (kernel outputs,
    ``np.array(..., float)`` copies)."""
    if not _POSE:
        module = kernels(attractor.KERNELS)
        _POSE.append(entry_point(module.pose_into, *module.ANY_LAYOUT_POSE, np.empty((4, 4))))


def intent_pose(s: ControllerState) -> FloatArray:
    """(4, 4) the hand pose the behaviours ask for now (base frame); do not modify it.

    Built once per hand state (``HandState`` is frozen: a new intent is a new object), in
    one compiled call (a few numpy slice assignments cost several times more).
    """
    if _pose_cache and _pose_cache[0][0] is s.hand:
        return _pose_cache[0][1]
    if not _POSE:
        prime_intent_pose()
    T = np.empty((4, 4))
    _POSE[0](s.hand.rotation, s.hand.position, T)
    _pose_cache[:] = [(s.hand, T)]
    return T
