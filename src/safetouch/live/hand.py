"""The person's hand under the mouse: a press where the pointer grabbed a cuff.

:class:`MouseHand` is the scripted person of ``safetouch run`` (:class:`HumanScript`:
the same mocap wrist, the hand on its spring-damper slides, the force motor along the
push) with the script replaced by the pointer: :meth:`MouseHand.press` puts the hand on
the grabbed spot of a cuff, on the side the drag pushes against, and pushes with the
drag's force; :meth:`MouseHand.release` lets go and parks the hand out of the way.

The drag's force is the pointer's lead over the grabbed point along the push,
:data:`FORCE_PER_M` per metre, re-measured on every physics step from where the grabbed
point is *now* (it moves with the arm): a browser sends the pointer only when it moves,
and a force fixed at the last pointer move would keep the arm going after it has
caught up with a pointer held still (and never let a long drag's force build up
while the arm runs ahead of it). The force follows that goal through a slew limit
(:data:`FORCE_SLEW`) so that a jerk of the mouse is a quick press, not a collision-like
force step.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np

from safetouch.model.description import CuffSpec
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.sim.human import HumanScript
from safetouch.sim.scenario import HumanSpec
from safetouch.sim.world import World

#: Force per metre of drag (N/m): a 10 cm drag presses with 20 N.
FORCE_PER_M = 200.0
#: The strongest press the mouse can make (N).
FORCE_MAX = 80.0
#: How fast the hand's force follows the drag (N/s).
FORCE_SLEW = 100.0
#: Where the hand waits when nobody presses (m, world frame): out of sight, under the floor.
PARK = (0.0, -2.5, -1.5)
#: The force the hand comes in with until it touches the cuff (N): slow enough (on the
#: arm's damping) that arriving is a touch, not an impact.
APPROACH_N = 3.0
#: After the force is back at zero the hand keeps pulling back this long before it
#: leaves the cuff (s).
LET_GO_S = 0.15


def idle_spec(robot: Robot) -> HumanSpec:
    """The person of a live world: a hand that never presses on its own (its slides and
    motor are those of a scripted press, so :class:`MouseHand` can press any cuff)."""
    return HumanSpec(
        cuff=robot.description.cuffs[0].name,
        direction=(1.0, 0.0, 0.0),
        force=0.0,
        approach=0.0,
        press_start=math.inf,
        ramp=0.05,
        hold=0.0,
    )


class MouseHand(HumanScript):
    """The hand of a live world, pressed by the pointer.

    Args:
        robot: the robot (its cuffs).
        world: a world built with :func:`idle_spec` as its person.
    """

    def __init__(self, robot: Robot, world: World) -> None:
        self.robot = robot
        super().__init__(idle_spec(robot), robot, world)
        self.pressing = False
        self.force = 0.0  # N, the force the hand pushes with now
        self.goal = 0.0  # N, the force the drag asks for
        self._last_t = 0.0
        self._zero_since = -math.inf
        self.touching = False  # the fingertip touches the robot
        self._grab = np.zeros(3)  # the grabbed point, cuff link frame (m)
        self._pointer: FloatArray | None = None  # the pointer, world frame (m)
        self._unit = np.array([1.0, 0.0, 0.0])  # the push's direction, world frame

    def press(
        self, cuff: str, grab: FloatArray, direction: FloatArray, pointer: FloatArray, t: float
    ) -> None:
        """Press ``cuff`` where the pointer grabbed it, ``grab`` (3,) m in the cuff link's
        frame, pushing along ``direction`` (world frame, unit; its part across the cuff
        axis picks the side) towards the pointer at ``pointer`` (3,) m, world frame,
        from sim time ``t`` s. The force is :func:`drag_force` of the pointer's lead
        over the grabbed point where it is at each physics step."""
        c = next(c for c in self.robot.description.cuffs if c.name == cuff)
        u = np.asarray(direction, float)
        spec = replace(
            self.spec,
            cuff=cuff,
            direction=(float(u[0]), float(u[1]), float(u[2])),
            along=grab_along(c, grab),
            press_start=t,
            follow=True,
        )
        colliding = self._colliding
        super().__init__(spec, self.robot, self.world)
        self._colliding = colliding
        self._grab = np.asarray(grab, float).copy()
        self._pointer = np.asarray(pointer, float).copy()
        self._unit = u / float(np.linalg.norm(u))
        self.goal = 0.0  # set from the lead at the next physics step
        if not self.pressing:
            self.force = 0.0
            self._last_t = t
        self.pressing = True

    def release(self) -> None:
        """Let go: the force slews to zero, then the hand leaves the cuff."""
        self._pointer = None
        self.goal = 0.0

    def lead(self, data: mujoco.MjData) -> float:
        """The pointer's lead over the grabbed point along the push (m; 0 when not
        dragging): where the grabbed point is in ``data``, not where it was grabbed."""
        if self._pointer is None:
            return 0.0
        R = data.xmat[self._body].reshape(3, 3)
        grabbed = data.xpos[self._body] + R @ self._grab
        return float((self._pointer - grabbed) @ self._unit)

    def force_at(self, t: float) -> float:
        """The force the hand pushes with at sim time ``t`` (N): the drag's force,
        slew-limited (called once per physics step by :meth:`apply`)."""
        dt = max(t - self._last_t, 0.0)
        self._last_t = t
        step = FORCE_SLEW * dt
        goal = self.goal if self.touching else min(self.goal, APPROACH_N)
        self.force += min(max(goal - self.force, -step), step)
        return self.force

    def apply(self, data: mujoco.MjData) -> None:
        """Place the hand and set its push for the next physics step."""
        t = float(data.time)
        if self._pointer is not None:
            self.goal = drag_force(self.lead(data))
        tip = self.world.human_geom
        self.touching = any(tip in pair for pair in data.contact.geom.tolist())
        if self.pressing and self.goal == 0.0 and self.force == 0.0:
            if self._zero_since == -math.inf:
                self._zero_since = t
            if t - self._zero_since > LET_GO_S:
                self.pressing = False
        else:
            self._zero_since = -math.inf
        if self.pressing:
            super().apply(data)
            return
        w = self.world
        if self._colliding is not False:
            w.model.geom_contype[w.human_geom] = 0
            w.model.geom_conaffinity[w.human_geom] = 0
            self._colliding = False
        data.mocap_pos[w.human_mocap] = PARK
        data.mocap_quat[w.human_mocap] = (1.0, 0.0, 0.0, 0.0)
        q = float(data.qpos[w.human_push_qpos])
        data.ctrl[w.human_act] = -3.0 - self.spec.stiffness * min(q, 0.0)  # as at rest
        self._last_t = t


def drag_force(lead: float) -> float:
    """The force a drag asks for (N): :data:`FORCE_PER_M` per metre of the pointer's
    ``lead`` (m) over the grabbed point, 0…:data:`FORCE_MAX`."""
    return min(max(FORCE_PER_M * lead, 0.0), FORCE_MAX)


def grab_along(cuff: CuffSpec, p_link: FloatArray) -> float:
    """Where along ``cuff`` (0 = its start, 1 = its end) the link-frame point lies."""
    s = float(np.dot(np.asarray(p_link, float) - cuff.origin, cuff.axis)) / cuff.length
    return min(max(s, 0.0), 1.0)
