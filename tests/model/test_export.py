"""URDF and MJCF exports: loadable by pinocchio and MuJoCo, consistent with our model."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import safetouch
from safetouch.model.export import link_inertia


def test_mjcf_compiles_and_matches_the_kinematics(robot: safetouch.Robot) -> None:
    model = mujoco.MjModel.from_xml_string(robot.mjcf())
    data = mujoco.MjData(model)
    assert model.nq == robot.dof
    assert model.nu == robot.dof
    rng = np.random.default_rng(0)
    tool = model.site(robot.description.tool_name).id
    for q in robot.random_configuration(rng, 50):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        T = robot.fk(q)
        np.testing.assert_allclose(data.site_xpos[tool], T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[tool].reshape(3, 3), T[:3, :3], atol=1e-9)
        frames = robot.joint_frames(q)
        for i, name in enumerate(robot.link_names):
            b = model.body(name).id
            np.testing.assert_allclose(data.xpos[b], frames[i, :3, 3], atol=1e-9)
            np.testing.assert_allclose(data.xmat[b].reshape(3, 3), frames[i, :3, :3], atol=1e-9)
    # Joint limits and names carry over.
    for i, j in enumerate(robot.description.joints):
        mj = model.joint(j.name)
        np.testing.assert_allclose(mj.range, [j.lower, j.upper])
        np.testing.assert_allclose(model.jnt_axis[mj.id], j.axis)
        assert model.jnt_limited[mj.id]
        assert model.actuator(j.name).trnid[0] == mj.id
        assert i == mj.id


def test_mjcf_steps_the_home_keyframe_without_warnings(robot: safetouch.Robot) -> None:
    """As mujoco_menagerie does: step the model and fail on any simulation warning."""
    model = mujoco.MjModel.from_xml_string(robot.mjcf())
    data = mujoco.MjData(model)
    key = model.key("home").id
    mujoco.mj_resetDataKeyframe(model, data, key)
    home = model.key_qpos[key].copy()
    assert robot.within_limits(home)
    for _ in range(2000):  # 2 s at 1 kHz
        mujoco.mj_step(model, data)
    assert np.all(data.warning.number == 0), data.warning.number
    assert np.all(np.isfinite(data.qpos))
    # The position servos hold the pose against gravity (to a few degrees).
    assert np.abs(data.qpos - home).max() < 0.1
    assert np.abs(data.qvel).max() < 0.05


def test_mjcf_cuffs_are_named_cylinders(robot: safetouch.Robot) -> None:
    model = mujoco.MjModel.from_xml_string(robot.mjcf())
    data = mujoco.MjData(model)
    q = robot.random_configuration(np.random.default_rng(1))
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    frames = robot.joint_frames(q)
    for cuff in robot.description.cuffs:
        g = model.geom(f"cuff_{cuff.name}")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
        np.testing.assert_allclose(g.size[:2], [cuff.radius, cuff.length / 2])
        T = frames[robot.link_names.index(cuff.link)]
        centre = T[:3, :3] @ (cuff.origin + cuff.axis * cuff.length / 2) + T[:3, 3]
        np.testing.assert_allclose(data.geom_xpos[g.id], centre, atol=1e-9)
        # A cylinder's local z is its axis.
        axis = data.geom_xmat[g.id].reshape(3, 3)[:, 2]
        assert abs(float(axis @ (T[:3, :3] @ cuff.axis))) == pytest.approx(1.0)
        assert model.body(g.bodyid[0]).name == cuff.link


def test_urdf_loads_in_pinocchio_with_limits_and_inertias(robot: safetouch.Robot) -> None:
    model = pin.buildModelFromXML(robot.urdf())
    assert model.nq == robot.dof
    np.testing.assert_allclose(model.lowerPositionLimit, robot.lower)
    np.testing.assert_allclose(model.upperPositionLimit, robot.upper)
    np.testing.assert_allclose(model.velocityLimit, robot.velocity_limit)
    total = sum(model.inertias[i].mass for i in range(1, model.njoints))
    assert total == pytest.approx(sum(lk.mass for lk in robot.description.links))
    # The collision model parses too, with the cuffs as named visuals.
    root = ET.fromstring(robot.urdf())
    visual_names = {v.get("name") for v in root.iter("visual")}
    for cuff in robot.description.cuffs:
        assert f"cuff_{cuff.name}" in visual_names


def test_inertias_are_physical(robot: safetouch.Robot) -> None:
    for link in robot.description.links:
        com, inertia = link_inertia(link)
        np.testing.assert_allclose(inertia, inertia.T, atol=1e-15)
        ev = np.linalg.eigvalsh(inertia)
        assert ev.min() > 0
        # Triangle inequality of principal moments.
        assert ev[0] + ev[1] >= ev[2] - 1e-12
        if link.capsules:
            lo = np.min([np.minimum(c.a, c.b) - c.radius for c in link.capsules], axis=0)
            hi = np.max([np.maximum(c.a, c.b) + c.radius for c in link.capsules], axis=0)
            assert np.all(com >= lo) and np.all(com <= hi)


def test_capsule_inertia_against_mujoco() -> None:
    """MuJoCo computes a capsule's inertia from its shape: ours must agree."""
    robot = safetouch.load_robot("iiwa14")
    link = robot.description.links[2]  # one capsule
    com, inertia = link_inertia(link)
    cap = link.capsules[0]
    xml = f"""<mujoco><worldbody><body><freejoint/>
      <geom type="capsule" fromto="{" ".join(map(str, cap.a))} {" ".join(map(str, cap.b))}"
            size="{cap.radius}" mass="{link.mass}"/>
    </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    np.testing.assert_allclose(m.body_ipos[1], com, atol=1e-12)
    np.testing.assert_allclose(
        np.sort(m.body_inertia[1]), np.sort(np.linalg.eigvalsh(inertia)), rtol=1e-9
    )
