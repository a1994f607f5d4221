"""Helpers for the control tests: touches on the cuffs and closed-loop runs."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

import safetouch
from safetouch.control import (
    ControllerConfig,
    HapticController,
    JointCommand,
    KinematicRobot,
    SkinInput,
)
from safetouch.skin.cuff import SkinContact

# A comfortable, bent CORA posture well inside the limits (rad).
CORA_Q0 = np.array([0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0])


def touch(
    robot: safetouch.Robot,
    q: np.ndarray,
    cuff_name: str,
    direction: np.ndarray,
    force: float,
    stamp: float = 0.0,
    along: float = 0.5,
) -> SkinContact:
    """A touch on ``cuff_name`` whose inward normal points as close to ``direction``
    (base frame) as the cylinder allows, ``along`` of the way along the cuff."""
    cuff = next(c for c in robot.description.cuffs if c.name == cuff_name)
    i = robot.link_names.index(cuff.link)
    R = robot.joint_frames(q)[i, :3, :3]
    d_link = R.T @ np.asarray(direction, float)
    d_perp = d_link - (d_link @ cuff.axis) * cuff.axis
    inward = d_perp / np.linalg.norm(d_perp)
    point = cuff.origin + along * cuff.length * cuff.axis - cuff.radius * inward
    return SkinContact(cuff.name, cuff.link, point, inward, float(force), 0, stamp)


def forearm_push(
    robot: safetouch.Robot, direction: np.ndarray, force: float, until: float
) -> tuple[Callable[[float, np.ndarray], list[SkinContact]], list[np.ndarray]]:
    """A person's script for :func:`run`: ``force`` (N) on the forearm cuff toward
    ``direction`` until ``until`` (s); and the list it fills with the force's direction in
    the base frame at each press (the cuff turns with the forearm)."""
    applied: list[np.ndarray] = []

    def push(t: float, q: np.ndarray) -> list[SkinContact]:
        if t >= until:
            return []
        c = touch(robot, q, "forearm_cuff", direction, force, stamp=t)
        i = robot.link_names.index(c.link)
        applied.append(robot.joint_frames(q)[i, :3, :3] @ c.normal)
        return [c]

    return push, applied


def run(
    robot: safetouch.Robot,
    controller: HapticController,
    kin: KinematicRobot,
    seconds: float,
    contacts: Callable[[float, np.ndarray], Sequence[SkinContact] | SkinInput] | None = None,
    t0: float = 0.0,
) -> tuple[list[JointCommand], float]:
    """Closed loop for ``seconds``; contacts(t, q) gives each cycle's skin input."""
    t = t0
    out = []
    for _ in range(round(seconds / controller.dt)):
        s = kin.read_state()
        skin = contacts(t, s.q) if contacts else []
        cmd = controller.step(s, skin, t)
        kin.send(cmd)
        out.append(cmd)
        t += controller.dt
    return out, t


def make(
    robot: safetouch.Robot, q0: np.ndarray, config: ControllerConfig | None = None, **kw: object
) -> tuple[HapticController, KinematicRobot]:
    kin = KinematicRobot(robot, q0)
    ctl = HapticController(robot, config, **kw)  # type: ignore[arg-type]
    ctl.reset(kin.read_state())
    return ctl, kin
