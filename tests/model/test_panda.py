"""The Franka Panda robot file: its kinematics against a public Panda model by others,
its exports, and the general (non-SRS) arm description it needs."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import safetouch
from safetouch.errors import RobotDescriptionError
from safetouch.model.description import load_description, parse_description

# Flange (link8) poses of MuJoCo Menagerie's franka_emika_panda/panda.xml
# (github.com/google-deepmind/mujoco_menagerie, commit 1b428b08bb26ca6024e7b21e8ff21a59f847eb87),
# computed with mujoco.mj_kinematics from its body pos/quat chain link0 … link8; and the
# position of its link4 body (the elbow joint). Rows: q (rad), p_link8 (m), R_link8, p_link4.
MENAGERIE = [
    (
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.088, 0.0, 0.926],
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        [0.0825, 0.0, 0.649],
    ),
    (
        [0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853],
        [0.554499, 0.0, 0.624502],
        [[0.707176, 0.707037, 0.0], [0.707037, -0.707176, 0.0], [0.0, 0.0, -1.0]],
        [0.0825, 0.0, 0.649],
    ),
    (
        [0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.6],
        [0.339647, 0.249705, 0.681516],
        [
            [0.986038, -0.118789, 0.116694],
            [-0.155525, -0.907376, 0.390487],
            [0.0595, -0.403184, -0.913183],
        ],
        [-0.081787, -0.008143, 0.64908],
    ),
    (
        [-1.0, 0.8, -0.7, -1.2, -1.5, 2.5, -2.0],
        [0.094442, -0.78101, 0.44002],
        [
            [-0.635551, 0.45265, -0.625446],
            [0.484806, -0.396491, -0.779589],
            [-0.600864, -0.798688, 0.032543],
        ],
        [0.101508, -0.256457, 0.507895],
    ),
    (
        [2.0, 1.2, 1.5, -0.5, 2.2, 0.3, 1.0],
        [-0.33713, 0.486054, 0.652045],
        [
            [-0.279272, -0.39813, 0.873785],
            [-0.520491, -0.701936, -0.486184],
            [0.806905, -0.590575, -0.011192],
        ],
        [-0.198275, 0.235487, 0.442066],
    ),
]


@pytest.fixture(scope="module")
def panda() -> safetouch.Robot:
    return safetouch.load_robot("panda")


@pytest.mark.parametrize(("q", "p", "R", "elbow"), MENAGERIE)
def test_flange_matches_menagerie_within_a_millimetre(
    panda: safetouch.Robot, q: list[float], p: list[float], R: list[list[float]], elbow: list[float]
) -> None:
    T = panda.fk(q)
    assert np.linalg.norm(T[:3, 3] - p) <= 1e-3
    assert np.abs(T[:3, :3] - np.array(R)).max() <= 1e-3  # ≈ 1 mrad
    # The elbow joint (link 4's frame origin) as well: the whole chain, not only its end.
    assert np.linalg.norm(panda.joint_frames(q)[3, :3, 3] - elbow) <= 1e-3


def test_panda_is_a_general_arm_with_its_three_points(panda: safetouch.Robot) -> None:
    d = panda.description
    assert not d.closed_form and d.dof == 7 and d.n_prefix == 0
    np.testing.assert_allclose(d.shoulder_ref, [0.0, 0.0, 0.333])
    np.testing.assert_allclose(d.elbow_ref, [0.0825, 0.0, 0.649])
    np.testing.assert_allclose(d.wrist_ref, [0.0, 0.0, 1.033])
    assert safetouch.load_robot("iiwa14").description.closed_form
    assert "panda" in safetouch.available_robots()


def test_urdf_and_mjcf_exports_match_the_kinematics(panda: safetouch.Robot) -> None:
    model = pin.buildModelFromXML(panda.urdf())
    data = model.createData()
    mj = mujoco.MjModel.from_xml_string(panda.mjcf())
    md = mujoco.MjData(mj)
    tool = mj.site(panda.description.tool_name).id
    fid = model.getFrameId(panda.description.tool_name)
    for q in panda.random_configuration(np.random.default_rng(1), 20):
        pin.framesForwardKinematics(model, data, q)
        md.qpos[:] = q
        mujoco.mj_kinematics(mj, md)
        T = panda.fk(q)
        np.testing.assert_allclose(data.oMf[fid].homogeneous, T, atol=1e-9)
        np.testing.assert_allclose(md.site_xpos[tool], T[:3, 3], atol=1e-9)
    home = mj.key_qpos[mj.key("home").id]
    assert panda.within_limits(home)  # joint 4's range excludes 0: home is mid-range there


def _general_arm_data() -> dict:
    import tomllib
    from importlib import resources

    text = (resources.files("safetouch") / "robots" / "panda.toml").read_text()
    return tomllib.loads(text)


def test_arm_needs_exactly_one_of_srs_or_joints() -> None:
    data = _general_arm_data()
    data["arm"]["srs"] = list(data["arm"]["joints"])
    with pytest.raises(RobotDescriptionError, match=r"arm: give exactly one of srs"):
        parse_description(data, "panda.toml")
    # As an SRS arm the Panda is refused: its wrist axes do not meet.
    del data["arm"]["joints"]
    with pytest.raises(RobotDescriptionError, match=r"wrist axes do not intersect"):
        parse_description(data, "panda.toml")
    data = _general_arm_data()
    data["arm"]["joints"] = data["arm"]["joints"][:6]
    with pytest.raises(RobotDescriptionError, match=r"arm\.joints: the arm has 7 joints, got 6"):
        parse_description(data, "panda.toml")


def test_load_description_reads_the_file() -> None:
    from importlib import resources

    with resources.as_file(resources.files("safetouch") / "robots" / "panda.toml") as p:
        assert load_description(p).tool_name == "panda_link8"


def test_the_closed_form_refuses_a_non_srs_arm_by_name() -> None:
    """The Panda has no spherical wrist: IK and the redundancy circle say so, instead of
    returning numbers of a model that does not apply."""
    from safetouch.errors import NotClosedFormError

    robot = safetouch.load_robot("panda")
    pose = robot.fk(np.zeros(robot.dof) + 0.1)
    for call in (
        lambda: robot.ik(pose, 0.0),
        lambda: robot.redundancy_circle(pose),
        lambda: robot.feasible_arm_angles(pose),
    ):
        with pytest.raises(NotClosedFormError, match="panda: its arm is not SRS"):
            call()
    assert np.isfinite(robot.arm_angle(np.zeros(robot.dof) + 0.1))  # still defined


def test_a_panda_scenario_with_a_target_out_of_reach_says_by_how_much() -> None:
    """Scenario checks on an arm without the closed form: the chain's reach bounds it."""
    import tomllib
    from importlib.resources import files

    from safetouch.errors import ScenarioError
    from safetouch.sim.scenario import parse_scenario

    text = (files("safetouch") / "sim" / "scenarios" / "panda-elbow.toml").read_text()
    data = tomllib.loads(text)
    parse_scenario(data, "panda-elbow.toml")  # the shipped target is fine
    data["target"] = [2.0, 0.0, 0.5]
    with pytest.raises(ScenarioError, match=r"target: .* out of reach by 1\.1\d m"):
        parse_scenario(data, "panda-elbow.toml")
