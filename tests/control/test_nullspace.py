"""The null-space redundancy path (Franka Panda, wrist not spherical): the same behaviour
tests as CORA's closed form — an upper-arm push moves the elbow, not the hand; a forearm
push guides the hand along the force."""

from __future__ import annotations

import numpy as np
import pytest
from control_helpers import forearm_push, make, run, touch

import safetouch
from safetouch.control.nullspace import (
    NullspaceResolver,
    damped_pinv,
    point_jacobian,
    resolver_for,
)
from safetouch.control.srs_resolver import SRSResolver
from safetouch.model import kinematics as kin
from safetouch.model.lie import log_so3

# Franka's "ready" pose (franka_ros), well inside the limits.
PANDA_Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def panda() -> safetouch.Robot:
    return safetouch.load_robot("panda")


def _null_direction(panda: safetouch.Robot, q: np.ndarray) -> np.ndarray:
    """The upper-arm cuff centre's velocity along the hand task's (1-D) null space."""
    r = NullspaceResolver(panda, safetouch.control.ControllerConfig())
    F, _, N = r.nullspace(q)
    cuff = panda.description.cuffs[0]
    i = panda.link_names.index(cuff.link)
    p = F[i, :3, :3] @ (cuff.origin + 0.5 * cuff.length * cuff.axis) + F[i, :3, 3]
    v = point_jacobian(panda.chain, F, i, p) @ N @ np.ones(panda.dof)
    return v / np.linalg.norm(v)


def test_the_description_picks_the_path(panda: safetouch.Robot) -> None:
    cfg = safetouch.control.ControllerConfig()
    assert isinstance(resolver_for(panda, cfg), NullspaceResolver)
    assert type(resolver_for(safetouch.load_robot("iiwa14"), cfg)) is SRSResolver


def test_damped_pinv_is_exact_away_from_singularities_and_bounded_at_one() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    np.testing.assert_allclose(J @ damped_pinv(J), np.eye(6), atol=1e-9)
    J[:, :] = 0.0
    J[0, 0] = 1e-9  # rank-deficient: the damping keeps the inverse finite and small
    assert np.abs(damped_pinv(J)).max() < 1e-3


def test_upper_arm_push_moves_the_elbow_not_the_hand(panda: safetouch.Robot) -> None:
    ctl, arm = make(panda, PANDA_Q0)
    T0 = panda.fk(PANDA_Q0)
    e0 = kin.fk_and_frames(panda.chain, PANDA_Q0)[1][3, :3, 3]  # the elbow joint

    def push(t: float, q: np.ndarray) -> list:
        if t < 1.0:
            d = _null_direction(panda, q)
            return [touch(panda, q, "upper_arm_cuff", d, 15.0, stamp=t)]
        return []

    cmds, _ = run(panda, ctl, arm, 1.5, push)
    Q = np.array([c.q for c in cmds])
    T = panda.fk(Q)
    elbow = kin.fk_and_frames(panda.chain, Q[-1])[1][3, :3, 3]
    assert np.linalg.norm(elbow - e0) >= 0.03
    assert np.linalg.norm(T[:, :3, 3] - T0[:3, 3], axis=-1).max() <= 1e-3
    rot = np.linalg.norm(log_so3(np.swapaxes(T[:, :3, :3], -1, -2) @ T0[:3, :3]), axis=-1)
    assert rot.max() <= 1e-2
    # Released: the arm keeps the posture it was given and comes to rest.
    assert np.abs(Q[-1] - Q[-100]).max() < 1e-3
    assert not ctl.events and ctl.ik_failures == 0


def test_forearm_push_guides_the_hand_along_the_force(panda: safetouch.Robot) -> None:
    ctl, arm = make(panda, PANDA_Q0)
    T0 = panda.fk(PANDA_Q0)
    direction = np.array([0.0, 1.0, 0.0])  # sideways: perpendicular to the forearm cuff
    push, applied = forearm_push(panda, direction, 10.0, until=1.0)

    cmds, _ = run(panda, ctl, arm, 1.0, push)
    T = panda.fk(np.array([c.q for c in cmds]))
    moved = T[-1, :3, 3] - T0[:3, 3]
    assert np.linalg.norm(moved) >= 0.03
    mean_force = np.mean(applied, axis=0)
    cos = moved @ mean_force / np.linalg.norm(moved) / np.linalg.norm(mean_force)
    assert np.degrees(np.arccos(cos)) <= 10.0
    assert ctl.ik_failures == 0
