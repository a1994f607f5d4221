"""Forward kinematics and Jacobians against pinocchio on the exported URDF."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import safetouch
from safetouch.errors import JointInputError
from safetouch.model.lie import exp_so3, log_so3

N_CONFIGS = 1000


@pytest.fixture(scope="module")
def oracles() -> dict[str, tuple[safetouch.Robot, pin.Model]]:
    out = {}
    for name in ("cora", "cora9", "iiwa14"):
        robot = safetouch.load_robot(name)
        out[name] = (robot, pin.buildModelFromXML(robot.urdf()))
    return out


@pytest.mark.parametrize("name", ["cora", "cora9", "iiwa14"])
def test_fk_and_joint_frames_match_pinocchio(
    oracles: dict[str, tuple[safetouch.Robot, pin.Model]], name: str
) -> None:
    robot, model = oracles[name]
    data = model.createData()
    tool = model.getFrameId(robot.description.tool_name)
    rng = np.random.default_rng(1)
    # Beyond the limits too: the kinematics do not care about them.
    Q = rng.uniform(-np.pi, np.pi, size=(N_CONFIGS, robot.dof))
    T_tool = robot.fk(Q)
    frames = robot.joint_frames(Q)
    worst_tool = worst_frame = 0.0
    for k, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        worst_tool = max(worst_tool, np.abs(data.oMf[tool].homogeneous - T_tool[k]).max())
        for i in range(robot.dof):
            worst_frame = max(worst_frame, np.abs(data.oMi[i + 1].homogeneous - frames[k, i]).max())
    assert worst_tool <= 1e-10
    assert worst_frame <= 1e-10
    # The single-configuration path (compiled) against the same oracle.
    for q in Q[:100]:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        np.testing.assert_allclose(robot.fk(q), data.oMf[tool].homogeneous, atol=1e-10)
        F = robot.joint_frames(q)
        for i in range(robot.dof):
            np.testing.assert_allclose(F[i], data.oMi[i + 1].homogeneous, atol=1e-10)


@pytest.mark.parametrize("name", ["cora", "cora9", "iiwa14"])
def test_jacobians_match_pinocchio(
    oracles: dict[str, tuple[safetouch.Robot, pin.Model]], name: str
) -> None:
    robot, model = oracles[name]
    data = model.createData()
    tool = model.getFrameId(robot.description.tool_name)
    rng = np.random.default_rng(2)
    Q = rng.uniform(-np.pi, np.pi, size=(200, robot.dof))
    Js, Jb = robot.jacobian(Q, "space"), robot.jacobian(Q, "body")
    for k, q in enumerate(Q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J_world = pin.getFrameJacobian(model, data, tool, pin.ReferenceFrame.WORLD)
        J_local = pin.getFrameJacobian(model, data, tool, pin.ReferenceFrame.LOCAL)
        np.testing.assert_allclose(Js[k], J_world, atol=1e-10)
        np.testing.assert_allclose(Jb[k], J_local, atol=1e-10)


def test_jacobian_matches_finite_differences(robot: safetouch.Robot) -> None:
    rng = np.random.default_rng(3)
    h = 1e-6
    for q in robot.random_configuration(rng, 20):
        T = robot.fk(q)
        Jb = robot.jacobian(q, "body")
        Js = robot.jacobian(q, "space")
        for i in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[i] = h
            Tp, Tm = robot.fk(q + dq), robot.fk(q - dq)
            # Body twist: T⁻¹ dT/dθ; space twist: dT/dθ T⁻¹.
            dT = (Tp - Tm) / (2 * h)
            body = np.linalg.inv(T) @ dT
            space = dT @ np.linalg.inv(T)
            for J, X in ((Jb, body), (Js, space)):
                np.testing.assert_allclose(J[:3, i], X[:3, 3], atol=1e-7)
                np.testing.assert_allclose(J[3:, i], [X[2, 1], X[0, 2], X[1, 0]], atol=1e-7)


def test_arm_points_are_fixed_where_the_kinematics_say(robot: safetouch.Robot) -> None:
    rng = np.random.default_rng(4)
    Q = robot.random_configuration(rng, 50)
    pts = robot.arm_points(Q)
    d = robot.description
    frames = robot.joint_frames(Q)
    p = d.n_prefix
    # The shoulder centre lies on all three shoulder axes, the wrist on the wrist axes.
    for k in range(len(Q)):
        for joint_idx, point in ((p, 0), (p + 1, 0), (p + 2, 0), (p + 4, 2), (p + 6, 2)):
            T = frames[k, joint_idx]
            w = T[:3, :3] @ d.joints[joint_idx].axis
            # Link frames sit at the joint's support point, which is on its axis.
            off = np.cross(pts[k, point] - T[:3, 3], w)
            assert np.linalg.norm(off) < 1e-12
    # Segment lengths are preserved.
    np.testing.assert_allclose(
        np.linalg.norm(pts[:, 1] - pts[:, 0], axis=-1), d.upper_arm_length, atol=1e-12
    )
    np.testing.assert_allclose(
        np.linalg.norm(pts[:, 2] - pts[:, 1], axis=-1), d.forearm_length, atol=1e-12
    )
    np.testing.assert_allclose(robot.wrist_centre(Q), pts[:, 2])
    np.testing.assert_allclose(robot.elbow(Q[0]), pts[0, 1])
    np.testing.assert_allclose(robot.shoulder_centre(Q[3]), pts[3, 0])


def test_any_leading_shape(robot: safetouch.Robot) -> None:
    rng = np.random.default_rng(5)
    Q = robot.random_configuration(rng, 24).reshape(2, 3, 4, robot.dof)
    T = robot.fk(Q)
    assert T.shape == (2, 3, 4, 4, 4)
    np.testing.assert_allclose(T[1, 2, 3], robot.fk(Q[1, 2, 3]), atol=1e-15)
    F = robot.joint_frames(Q)
    assert F.shape == (2, 3, 4, robot.dof, 4, 4)
    np.testing.assert_allclose(F[0, 1, 2], robot.joint_frames(Q[0, 1, 2]), atol=1e-15)
    assert robot.jacobian(Q).shape == (2, 3, 4, 6, robot.dof)
    assert robot.jacobian(Q[0, 0, 0], "body").shape == (6, robot.dof)
    assert robot.arm_points(Q).shape == (2, 3, 4, 3, 3)
    assert robot.fk(Q[:0]).shape == (0, 3, 4, 4, 4)


@given(st.lists(st.floats(-10, 10), min_size=1, max_size=12))
def test_wrong_lengths_are_rejected(values: list[float]) -> None:
    robot = safetouch.load_robot("cora")
    if len(values) == robot.dof:
        assert robot.fk(values).shape == (4, 4)
    else:
        with pytest.raises(JointInputError, match=r"shape \(8,\)"):
            robot.fk(values)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_is_rejected_everywhere(robot: safetouch.Robot, bad: float) -> None:
    q = np.zeros((3, robot.dof))
    q[1, 2] = bad
    for f in (robot.fk, robot.joint_frames, robot.jacobian, robot.arm_points):
        with pytest.raises(JointInputError, match=r"non-finite value at index \(1, 2\)"):
            f(q)
    with pytest.raises(JointInputError):
        robot.fk(np.zeros((robot.dof, 1)))  # no silent broadcasting of a transposed q
    with pytest.raises(JointInputError):
        robot.fk(0.3)
    with pytest.raises(JointInputError, match="numeric"):
        robot.fk(["a"] * robot.dof)
    with pytest.raises(ValueError, match="frame must be"):
        robot.jacobian(np.zeros(robot.dof), "world")  # type: ignore[arg-type]


@given(arrays(np.float64, 8, elements=st.floats(-np.pi, np.pi)))
def test_trunk_rotates_the_whole_arm_about_z(q: np.ndarray) -> None:
    """CORA's trunk (joint 1, z through the origin) turns the tool pose rigidly."""
    robot = safetouch.load_robot("cora")
    q0 = q.copy()
    q0[0] = 0.0
    Rz = np.eye(4)
    Rz[:3, :3] = exp_so3(np.array([0.0, 0.0, q[0]]))
    np.testing.assert_allclose(robot.fk(q), Rz @ robot.fk(q0), atol=1e-12)
    # And the orientation is the product of the joint rotations (all axes through zero).
    R = np.eye(3)
    for j, th in zip(robot.description.joints, q, strict=True):
        R = R @ exp_so3(j.axis * th)
    np.testing.assert_allclose(log_so3(robot.fk(q)[:3, :3]), log_so3(R), atol=1e-9)


def test_fk_of_every_input_form_is_identical() -> None:
    """One boundary: a list, a read-only and a strided q give the C-ordered answer."""
    robot = safetouch.load_robot("cora")
    q = robot.random_configuration(np.random.default_rng(4))
    ro = q.copy()
    ro.flags.writeable = False
    wide = np.zeros(2 * robot.dof)
    wide[::2] = q
    want = robot.fk(q)
    for x in (q.tolist(), ro, wide[::2]):
        assert np.array_equal(robot.fk(x), want)
        assert np.array_equal(robot.joint_frames(x), robot.joint_frames(q))
