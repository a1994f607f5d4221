"""Closed-form SRS inverse kinematics (issue 3): FK is the oracle (itself checked
against pinocchio in test_kinematics.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import reference_srs as rs
from hypothesis import assume, given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import (
    NoSolutionError,
    PoseInputError,
    RobotDescriptionError,
    SingularPoseError,
    UnreachableError,
)
from safetouch.model import srs

FIXTURE = Path(__file__).parent.parent / "fixtures" / "cora_rotated.toml"
ROBOTS = {name: safetouch.load_robot(name) for name in ("cora", "cora9", "iiwa14")}
ROBOTS["rotated"] = safetouch.load_robot(FIXTURE)


def _regular(robot: safetouch.Robot, q: np.ndarray) -> bool:
    """Away from the singular set: bent elbow, shoulder/wrist middle joints off 0 and π,
    shoulder–wrist axis not vertical (the arm-angle fallback)."""
    a = q[robot.n_prefix :]
    phi = robot.srs.phi
    pts = robot.arm_points(q)
    u = pts[2] - pts[0]
    u /= np.linalg.norm(u)
    return (
        abs(math.sin(a[3])) > 1e-3
        and abs(math.sin(a[1] - phi[0])) > 1e-3
        and abs(math.sin(a[5] - phi[1])) > 1e-3
        and math.hypot(u[0], u[1]) > 1e-4
    )


@st.composite
def configurations(draw: st.DrawFn, robot: safetouch.Robot) -> np.ndarray:
    return np.array(
        [draw(st.floats(lo, hi)) for lo, hi in zip(robot.lower, robot.upper, strict=True)]
    )


@pytest.mark.parametrize("name", list(ROBOTS))
def test_ik_of_fk_contains_q_and_every_solution_satisfies_fk(name: str) -> None:
    robot = ROBOTS[name]

    @given(configurations(robot))
    def check(q: np.ndarray) -> None:
        assume(_regular(robot, q))
        T = robot.fk(q)
        alpha = robot.arm_angle(q)
        p = robot.n_prefix
        sols = robot.ik(T, alpha, prefix=q[:p])
        assert len(sols) >= 1
        assert np.abs(sols - q).max(axis=1).min() < 1e-8
        every = robot.ik(T, alpha, prefix=q[:p], within_limits=False)
        assert every.shape == (8, robot.dof)
        assert np.abs(robot.fk(every) - T).max() <= 1e-9
        assert np.all(np.isfinite(every))
        # Each branch puts the elbow at the requested arm angle ...
        da = np.asarray(robot.arm_angle(every)) - alpha
        assert np.abs(np.angle(np.exp(1j * da))).max() < 1e-8
        # ... the 8 branches are distinct, and the within-limit ones are those returned.
        assert len({tuple(np.round(x, 6)) for x in every}) == 8
        inside = np.asarray(robot.within_limits(every))
        assert inside.sum() == len(sols)
        assert np.allclose(every[inside], sols)
        # Branch index of q matches the slot it comes back in.
        b = robot.branch_of(q)
        assert np.abs(every[b] - q).max() < 1e-8

    check()


@pytest.mark.parametrize("name", list(ROBOTS))
def test_batch_equals_scalar_and_recovers_q(name: str) -> None:
    robot = ROBOTS[name]
    rng = np.random.default_rng(7)
    Q = robot.random_configuration(rng, 2000)
    T = robot.fk(Q)
    alpha = robot.arm_angle(Q)
    p = robot.n_prefix
    sol = robot.ik_batch(T, alpha, Q[:, :p])
    assert sol.reachable.all()
    assert np.abs(robot.fk(sol.q) - T[:, None]).max() <= 1e-9
    assert np.abs(sol.q - Q[:, None]).max(axis=2).min(axis=1).max() < 1e-8
    assert np.array_equal(sol.within_limits, np.asarray(robot.within_limits(sol.q)))
    for i in range(0, 2000, 97):
        every = robot.ik(T[i], alpha[i], prefix=Q[i, :p], within_limits=False)
        assert np.abs(every - sol.q[i]).max() < 1e-11


@pytest.mark.parametrize("name", list(ROBOTS))
def test_near_returns_the_closest_within_limit_branch(name: str) -> None:
    robot = ROBOTS[name]
    rng = np.random.default_rng(3)
    for q in robot.random_configuration(rng, 200):
        T = robot.fk(q)
        a = robot.arm_angle(q)
        near = robot.ik(T, a, near=q)
        assert near.shape == (robot.dof,)
        assert np.abs(near - q).max() < 1e-8
        # From a perturbed configuration: the closest of all within-limit branches.
        q2 = q + rng.normal(0.0, 0.3, robot.dof)
        q2[: robot.n_prefix] = q[: robot.n_prefix]
        sols = robot.ik(T, a + 0.05, prefix=q[: robot.n_prefix])
        if len(sols) == 0:
            with pytest.raises(NoSolutionError):
                robot.ik(T, a + 0.05, near=q2)
            continue
        best = sols[np.argmin(np.sum((sols - q2) ** 2, axis=1))]
        assert np.allclose(robot.ik(T, a + 0.05, near=q2), best, atol=1e-12)


def test_trunk_rule_turns_the_shoulder_towards_the_object() -> None:
    robot = ROBOTS["cora"]
    rng = np.random.default_rng(5)
    for q in robot.random_configuration(rng, 100):
        T = robot.fk(q)
        trunk = robot.choose_prefix(T)
        assert trunk.shape == (1,)
        sols = robot.ik(T, robot.arm_angle(q), within_limits=False)
        assert np.allclose(sols[:, 0], trunk[0])
        assert np.abs(robot.fk(sols) - T).max() <= 1e-9
        # Shoulder and wrist centre have the same azimuth about the trunk axis.
        s, _, w = robot.arm_points(sols[0])
        if abs(trunk[0]) < robot.upper[0] - 1e-9:
            assert abs(math.atan2(s[1], s[0]) - math.atan2(w[1], w[0])) % (2 * math.pi) < 1e-9


def test_arm_angle_convention() -> None:
    """α = 0: elbow below the shoulder–wrist axis in its vertical plane; α grows
    counter-clockwise seen from the shoulder looking at the wrist."""
    robot = ROBOTS["cora"]
    rng = np.random.default_rng(11)
    for q in robot.random_configuration(rng, 50):
        T = robot.fk(q)
        circ = robot.redundancy_circle(T, prefix=q[:1])
        sol0 = robot.ik(T, 0.0, prefix=q[:1], within_limits=False)[0]
        s, e, w = robot.arm_points(sol0)
        u = (w - s) / np.linalg.norm(w - s)
        off = e - circ.centre[0]
        assert np.linalg.norm(off) == pytest.approx(circ.r[0], abs=1e-9)
        assert abs(np.cross(u, [0.0, 0.0, 1.0]) @ off) < 1e-9  # in the vertical plane
        assert off[2] < 0.0  # below the axis
        e1 = robot.arm_points(robot.ik(T, 0.1, prefix=q[:1], within_limits=False)[0])[1]
        # Seen looking along u, counter-clockwise = negative rotation about u.
        turn = np.cross(off, e1 - circ.centre[0]) @ u
        assert turn < 0.0


def test_unreachable_and_singular_poses_raise_with_the_amount() -> None:
    robot = ROBOTS["iiwa14"]
    q = np.array([0.3, 0.8, -0.2, 1.1, 0.4, -0.6, 0.2])
    T = robot.fk(q)
    circ = robot.redundancy_circle(T)
    far = T.copy()
    far[:3, 3] += 0.5 * circ.u[0]
    excess = (circ.d[0] + 0.5) - (robot.srs.l_u + robot.srs.l_f)
    with pytest.raises(UnreachableError) as ei:
        robot.ik(far, 0.0)
    assert ei.value.distance == pytest.approx(excess, abs=1e-9)
    assert isinstance(ei.value, ValueError)
    with pytest.raises(UnreachableError):
        robot.feasible_arm_angles(far)
    with pytest.raises(SingularPoseError):
        robot.ik(robot.fk(np.zeros(7)), 0.0)  # straight arm: r = 0
    near = T.copy()
    near[:3, 3] -= circ.d[0] * circ.u[0]  # wrist centre onto the shoulder
    with pytest.raises(SingularPoseError):
        robot.ik(near, 0.0)
    # In a batch: flagged, zeros, never NaN.
    sol = robot.ik_batch(np.stack([T, far, robot.fk(np.zeros(7))]), [0.1, 0.1, 0.1])
    assert sol.reachable.tolist() == [True, False, False]
    assert np.isfinite(sol.q).all()
    assert not sol.within_limits[1:].any()


@pytest.mark.parametrize(
    "bad",
    [np.eye(3), np.full((4, 4), np.nan), np.diag([1.0, 1.0, 2.0, 1.0]), np.diag([1, 1, -1, 1.0])],
)
def test_bad_pose_is_a_clear_error(bad: np.ndarray) -> None:
    with pytest.raises(PoseInputError):
        ROBOTS["iiwa14"].ik(bad, 0.0)
    with pytest.raises(PoseInputError):
        ROBOTS["iiwa14"].ik_batch(bad[None] if bad.ndim == 2 else bad, [0.0])


def test_bad_arm_angle_and_prefix() -> None:
    robot = ROBOTS["cora"]
    T = robot.fk(np.array([0.1, 0.2, 0.5, 0.1, 1.0, 0.2, 0.3, 0.1]))
    with pytest.raises(PoseInputError):
        robot.ik(T, float("nan"))
    with pytest.raises(PoseInputError):
        robot.ik(T, 0.0, prefix=[0.0, 1.0])


def test_non_perpendicular_spherical_axes_are_rejected(tmp_path: Path) -> None:
    text = (Path(safetouch.__file__).parent / "robots" / "iiwa14.toml").read_text()
    c, s = math.cos(0.3), math.sin(0.3)
    # A3 tilted towards x: still through the shoulder centre, no longer ⟂ A2 … and A2 ⟂.
    text = text.replace(
        'name = "A3"\naxis = [0.0, 0.0, 1.0]', f'name = "A3"\naxis = [{s!r}, {s * 0}, {c!r}]'
    )
    text = text.replace(
        'name = "A2"\naxis = [0.0, 1.0, 0.0]', f'name = "A2"\naxis = [0.0, {c!r}, {s!r}]'
    )
    path = tmp_path / "tilted.toml"
    path.write_text(text)
    robot = safetouch.load_robot(path)
    with pytest.raises(RobotDescriptionError, match="perpendicular"):
        _ = robot.srs


def test_pose_from_approach_builds_the_hand_direction_of_eq2() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        el, az, roll = rng.uniform(-1.5, 1.5), rng.uniform(-3, 3), rng.uniform(-3, 3)
        p = rng.normal(size=3)
        want = np.array([-math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
        T = safetouch.pose_from_approach(p, el, az, roll)
        assert np.allclose(T[:3, 1], want, atol=1e-12)
        assert np.allclose(T[:3, 3], p)
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
        Tz = safetouch.pose_from_approach(p, el, az, roll, hand_axis=(0, 0, 1))
        assert np.allclose(Tz[:3, :3] @ [0, 0, 1], want, atol=1e-12)
        T2 = safetouch.pose_from_approach(p, el, az, roll + 0.4)
        assert np.allclose(T2[:3, 1], want, atol=1e-12)
        assert not np.allclose(T2, T)
    with pytest.raises(PoseInputError):
        safetouch.pose_from_approach([0, 0], 0.0, 0.0)


def test_pose_from_approach_poses_are_solved_on_cora() -> None:
    robot = ROBOTS["cora"]
    T = safetouch.pose_from_approach([0.25, 0.55, 0.35], -0.4, 0.3)
    sols = robot.ik(T, 0.5, within_limits=False)
    assert np.abs(robot.fk(sols) - T).max() <= 1e-9
    assert srs.BRANCH_SIGNS.shape == (8, 3)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_compiled_kernels_agree_with_the_reference_paths(name: str) -> None:
    """The numba kernels behind ik / ik_batch equal the pure-Python ScalarSolver and the
    numpy solve_batch: 3000 random poses, all branches, near=, no prefix, errors."""
    robot = ROBOTS[name]
    rng = np.random.default_rng(21)
    p = robot.n_prefix
    Q = robot.random_configuration(rng, 3000)
    T = robot.fk(Q)
    A = np.asarray(robot.arm_angle(Q)) + rng.normal(0.0, 0.5, len(Q))
    for i in range(len(Q)):
        within = i % 3 != 0
        pre = Q[i, :p] if i % 5 else None
        try:
            ref = rs.ik_reference(robot, T[i], A[i], prefix=pre, within_limits=within)
        except (UnreachableError, SingularPoseError) as e:  # the trunk rule's prefix
            with pytest.raises(type(e)):
                robot.ik(T[i], A[i], prefix=pre, within_limits=within)
            continue
        fast = robot.ik(T[i], A[i], prefix=pre, within_limits=within)
        assert fast.shape == ref.shape
        assert np.abs(fast - ref).max(initial=0.0) < 1e-10
        q2 = Q[i] + rng.normal(0.0, 0.3, robot.dof)
        q2[:p] = Q[i, :p]
        try:
            want = rs.ik_reference(robot, T[i], A[i], near=q2, within_limits=within)
        except NoSolutionError:
            with pytest.raises(NoSolutionError):
                robot.ik(T[i], A[i], near=q2, within_limits=within)
            continue
        got = robot.ik(T[i], A[i], near=q2, within_limits=within)
        assert np.abs(got - want).max() < 1e-10
    # Batches: below and above the size that is split over threads.
    QB = robot.random_configuration(rng, 5000)
    TB = robot.fk(QB)
    AB = np.asarray(robot.arm_angle(QB)) + rng.normal(0.0, 0.5, len(QB))
    for prefix, n_b in ((QB[:, :p], 5000), (None, 5000), (QB[:300, :p], 300)):
        fast_b = robot.ik_batch(TB[:n_b], AB[:n_b], prefix)
        ref_b = rs.ik_batch_reference(robot, TB[:n_b], AB[:n_b], prefix)
        assert np.array_equal(fast_b.reachable, ref_b.reachable)
        assert np.array_equal(fast_b.within_limits, ref_b.within_limits)
        assert np.abs(fast_b.q - ref_b.q).max() < 1e-10
    # Errors: the same exception, with the amount, from the fast entry points.
    circ = robot.redundancy_circle(T[0], prefix=Q[0, :p])
    far = T[0].copy()
    far[:3, 3] += 2.0 * circ.u[0]
    with pytest.raises(UnreachableError) as ei:
        robot.ik(far, 0.0, prefix=Q[0, :p], near=Q[0])
    assert ei.value.distance > 1.0
    with pytest.raises(UnreachableError):
        robot.feasible_arm_angles(far, prefix=Q[0, :p])
    bad = T[0].copy()
    bad[0, 0] = np.nan
    with pytest.raises(PoseInputError):
        robot.ik(bad, 0.0, prefix=Q[0, :p])
    with pytest.raises(PoseInputError):
        robot.ik_batch(np.stack([T[0], bad]), [0.0, 0.0])
    nan_near = Q[0].copy()
    nan_near[-1] = np.inf
    with pytest.raises(ValueError, match="near"):
        robot.ik(T[0], 0.0, near=nan_near)


def _forms(T: np.ndarray) -> dict[str, object]:
    """The same pose as a C array, nested lists, read-only, Fortran-ordered and strided."""
    ro = T.copy()
    ro.flags.writeable = False
    wide = np.zeros((4, 8))
    wide[:, ::2] = T
    return {
        "C": T,
        "list": T.tolist(),
        "read-only": ro,
        "Fortran": np.asfortranarray(T),
        "strided": wide[:, ::2],
    }


@pytest.mark.parametrize("name", ["cora", "iiwa14"])
def test_every_input_form_gives_identical_answers(name: str) -> None:
    """One boundary: lists, read-only, Fortran-ordered and strided poses (and prefix /
    near in the same forms) reach the same kernel and give bit-identical results."""
    robot = ROBOTS[name]
    rng = np.random.default_rng(17)
    p = robot.n_prefix
    for q in robot.random_configuration(rng, 20):
        T = robot.fk(q)
        a = float(robot.arm_angle(q))
        pre = q[:p]
        want_all = robot.ik(T, a, prefix=pre, within_limits=False)
        want_near = robot.ik(T, a, near=q)
        want_iv = robot.feasible_arm_angles(T, prefix=pre)
        want_circ = robot.redundancy_circle(T, prefix=pre)
        for form, X in _forms(T).items():
            got = robot.ik(X, np.float64(a), prefix=pre.tolist(), within_limits=False)  # type: ignore[arg-type]
            assert np.array_equal(got, want_all), form
            assert np.array_equal(robot.ik(X, a, near=q.tolist()), want_near), form  # type: ignore[arg-type]
            assert np.array_equal(robot.feasible_arm_angles(X, prefix=tuple(pre)), want_iv), form  # type: ignore[arg-type]
            assert np.array_equal(robot.redundancy_circle(X, prefix=pre).centre, want_circ.centre)  # type: ignore[arg-type]
            assert np.array_equal(robot.choose_prefix(X), robot.choose_prefix(T)), form  # type: ignore[arg-type]
    Q = robot.random_configuration(rng, 50)
    TB = robot.fk(Q)
    A = np.asarray(robot.arm_angle(Q))
    want = robot.ik_batch(TB, A, Q[:, :p])
    for X in (TB.tolist(), np.asfortranarray(TB), TB[::-1][::-1]):
        got_b = robot.ik_batch(X, A.tolist(), Q[:, :p].tolist())  # type: ignore[arg-type]
        assert np.array_equal(got_b.q, want.q)
        assert np.array_equal(got_b.within_limits, want.within_limits)


def test_kernel_status_codes_become_the_documented_errors() -> None:
    """Errors found inside the kernel come back as status codes and are raised once,
    with the measured amount: no second (reference) solve."""
    robot = ROBOTS["cora"]
    q = np.array([0.1, 0.2, 0.5, 0.1, 1.0, 0.2, 0.3, 0.1])
    T = robot.fk(q)
    bad = T.copy()
    bad[:3, :3] *= 1.01
    with pytest.raises(PoseInputError, match="rotation"):
        robot.ik(bad, 0.0)
    row = T.copy()
    row[3, 0] = 1e-3
    with pytest.raises(PoseInputError, match="last row"):
        robot.feasible_arm_angles(row)
    with pytest.raises(PoseInputError, match=r"poses\[1\]"):
        robot.ik_batch(np.stack([T, bad]), 0.0)
    with pytest.raises(PoseInputError, match="prefix"):
        robot.ik(T, 0.0, prefix=[np.nan])
    with pytest.raises(PoseInputError, match="shape"):
        robot.ik(T[:3], 0.0)
    with pytest.raises(PoseInputError, match="numeric"):
        robot.ik([["a"] * 4] * 4, 0.0)  # type: ignore[list-item]
    with pytest.raises(SingularPoseError) as ei:
        robot.ik(robot.fk(np.zeros(robot.dof)), 0.0, prefix=[0.0])
    assert 0.0 <= ei.value.measure <= 1e-7
