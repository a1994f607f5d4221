"""The null-space redundancy path (Franka Panda, wrist not spherical): the same behaviour
tests as CORA's closed form — an upper-arm push moves the elbow, not the hand; a forearm
push guides the hand along the force."""

from __future__ import annotations

import numpy as np
import pytest
import reference_nullspace as ref
from control_helpers import forearm_push, make, run, touch
from hypothesis import given, settings
from hypothesis import strategies as st

import safetouch
from safetouch import jit
from safetouch.control.nullspace import KERNELS, NullspaceResolver, resolver_for
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState
from safetouch.model import kinematics as kin
from safetouch.model.lie import log_so3

# Franka's "ready" pose (franka_ros), well inside the limits.
PANDA_Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def panda() -> safetouch.Robot:
    return safetouch.load_robot("panda")


def _null_direction(panda: safetouch.Robot, q: np.ndarray) -> np.ndarray:
    """The upper-arm cuff centre's velocity along the hand task's (1-D) null space."""
    F, _, N = ref.nullspace(panda, q)
    cuff = panda.description.cuffs[0]
    i = panda.link_names.index(cuff.link)
    p = F[i, :3, :3] @ (cuff.origin + 0.5 * cuff.length * cuff.axis) + F[i, :3, 3]
    v = ref.point_jacobian(panda.chain, F, i, p) @ N @ np.ones(panda.dof)
    return v / np.linalg.norm(v)


def test_the_description_picks_the_path(panda: safetouch.Robot) -> None:
    cfg = safetouch.control.ControllerConfig()
    assert isinstance(resolver_for(panda, cfg), NullspaceResolver)
    assert type(resolver_for(safetouch.load_robot("iiwa14"), cfg)) is SRSResolver


def test_damped_pinv_is_exact_away_from_singularities_and_bounded_at_one() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    np.testing.assert_allclose(J @ ref.damped_pinv(J), np.eye(6), atol=1e-9)
    J[:, :] = 0.0
    J[0, 0] = 1e-9  # rank-deficient: the damping keeps the inverse finite and small
    assert np.abs(ref.damped_pinv(J)).max() < 1e-3


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1.0, 1e-2, 1e-4, 0.0]))
def test_the_compiled_pseudo_inverse_is_the_svd_form(seed: int, smallest: float) -> None:
    """J⁺_λ e and N v through the Cholesky factor of J Jᵀ + λ² I equal the SVD form,
    damped or not (σ_min from 1 down to 0)."""
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    V = np.linalg.qr(rng.normal(size=(7, 7)))[0]
    sv = np.sort(rng.uniform(0.3, 2.0, 6))[::-1]
    sv[-1] = smallest
    J = (U * sv) @ V[:6]
    e, v = rng.normal(size=6), rng.normal(size=7)
    k = jit.kernels(KERNELS)
    jit.warm_up(KERNELS)
    L = np.zeros((6, 6))
    assert k._factor(J, 0.04, 0.04, np.empty((6, 6)), L)  # damped: never singular
    out = np.empty(7)
    k._pinv_times(J, L, e, np.empty(6), out)
    P = ref.damped_pinv(J)
    np.testing.assert_allclose(out, P @ e, rtol=0, atol=1e-9 * np.abs(P).max())
    k._project(J, L, v, out)
    np.testing.assert_allclose(out, v - P @ (J @ v), rtol=0, atol=1e-9 * np.abs(P).max())


def test_the_compiled_solve_and_elbow_step_match_the_numpy_form(panda: safetouch.Robot) -> None:
    cfg = safetouch.control.ControllerConfig()
    r = NullspaceResolver(panda, cfg)
    rng = np.random.default_rng(3)
    dt, e = cfg.cycle.dt, cfg.elbow
    cuff = panda.description.cuffs[0]
    link = panda.link_names.index(cuff.link)
    for q in panda.random_configuration(rng, 30):
        T_des = panda.fk(q + rng.normal(0.0, 2e-3, panda.dof))
        null_qd = rng.normal(0.0, 0.2, panda.dof)
        s = ControllerState.empty(panda.dof, 0)
        s.q_ik, r.null_qd = q, null_qd
        got, want = r.solve(T_des, s), ref.solve(panda, T_des, q, null_qd, dt)
        assert (got is None) == (want is None)
        if got is not None:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        F = kin.fk_and_frames(panda.chain, q)[1]
        point = F[link, :3, :3] @ (cuff.origin + cuff.radius * cuff.zero) + F[link, :3, 3]
        force = rng.normal(0.0, 10.0, 3)
        prev = rng.normal(0.0, 0.01, panda.dof)
        want = ref.elbow_null_qd(
            panda,
            q,
            F,
            [(link, point, force)],
            prev,
            e.deadband,
            e.admittance,
            cfg.cycle.joint_speed_share,
            dt,
        )
        got = prev.copy()
        r.elbow_step(q, F, np.array([link]), point[None], force[None], r.params, got)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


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
