"""Which cuff moves the elbow and which guides the hand is the robot file's ``role``.

A robot whose cuffs swap roles, or that has a third cuff, works without code change.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Any

import numpy as np
import reference_redundancy
from control_helpers import CORA_Q0, make, run, touch

import safetouch
from safetouch.model.description import parse_description


def _cora(change: Any) -> safetouch.Robot:
    data = tomllib.loads((resources.files("safetouch") / "robots" / "cora.toml").read_text())
    change(data["cuffs"])
    return safetouch.Robot(parse_description(data, "cora-variant.toml"))


def _tangent(robot: safetouch.Robot, q: np.ndarray) -> np.ndarray:
    return reference_redundancy.circle_geometry(robot.arm_points(q))[2]


def _swap(cuffs: list[dict[str, Any]]) -> None:
    cuffs[0]["role"], cuffs[1]["role"] = "hand", "elbow"


def _third_cuff(cuffs: list[dict[str, Any]]) -> None:
    cuffs.append(
        {
            "name": "hand_cuff",
            "role": "hand",
            "link": "hand",
            "offset": 0.0,
            "length": 0.1,
            "radius": 0.05,
            "pads_around": 4,
            "pads_along": 1,
        }
    )


def _hand_moved(robot: safetouch.Robot, cuff: str, direction: np.ndarray) -> tuple[float, float]:
    """Push ``cuff`` for 0.5 s: how far the hand moved (m) and α turned (rad)."""
    ctl, kin = make(robot, CORA_Q0)
    a0 = ctl.arm_angle
    run(robot, ctl, kin, 0.5, lambda t, q: [touch(robot, q, cuff, direction, 10.0, stamp=t)])
    moved = robot.fk(kin.read_state().q)[:3, 3] - robot.fk(CORA_Q0)[:3, 3]
    assert not ctl.events
    return float(np.linalg.norm(moved)), abs(ctl.arm_angle - a0)


def test_swapped_roles_swap_the_behaviours() -> None:
    robot = _cora(_swap)
    up = np.array([0.0, 0.0, 1.0])
    # The upper-arm cuff now guides the hand …
    moved, turned = _hand_moved(robot, "upper_arm_cuff", up)
    assert moved > 0.02 and turned < 1e-6
    # … and the forearm cuff moves the elbow, the hand staying put.
    moved, turned = _hand_moved(robot, "forearm_cuff", _tangent(robot, CORA_Q0))
    assert moved < 1e-4 and turned > np.radians(3.0)


def test_a_third_cuff_guides_the_hand_too() -> None:
    robot = _cora(_third_cuff)
    moved, turned = _hand_moved(robot, "hand_cuff", np.array([0.0, 0.0, 1.0]))
    assert moved > 0.02 and turned < 1e-6


def test_a_sensing_only_cuff_moves_nothing_but_still_stops() -> None:
    robot = _cora(lambda cuffs: cuffs[1].update(role="none"))
    moved, turned = _hand_moved(robot, "forearm_cuff", np.array([0.0, 0.0, 1.0]))
    assert moved < 1e-9 and turned < 1e-9
    ctl, kin = make(robot, CORA_Q0)
    run(robot, ctl, kin, 0.05, lambda t, q: [touch(robot, q, "forearm_cuff", np.ones(3), 80.0)])
    assert ctl.events and "forearm_cuff" in ctl.events[0].reason
