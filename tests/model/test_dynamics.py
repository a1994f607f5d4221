"""RigidBodyDynamics (pinocchio) against MuJoCo on the exported MJCF, and its identities."""

from __future__ import annotations

import functools
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import DynamicsError, SafetouchError
from safetouch.model.dynamics import (
    ARMATURE_KG_M2,
    RigidBodyDynamics,
    nominal_parameters,
    perturbed_parameters,
)

ROBOTS = ["cora", "cora9", "iiwa14"]


@functools.cache
def _setup(name: str) -> tuple[safetouch.Robot, RigidBodyDynamics, mujoco.MjModel, mujoco.MjData]:
    robot = safetouch.load_robot(name)
    model = mujoco.MjModel.from_xml_string(robot.mjcf())
    return robot, RigidBodyDynamics(robot), model, mujoco.MjData(model)


def _mj_state(name: str, q: np.ndarray, qd: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData]:
    _, _, m, d = _setup(name)
    d.qpos[:] = q
    d.qvel[:] = qd
    mujoco.mj_forward(m, d)
    return m, d


def _mj_mass(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M


def _random_state(robot: safetouch.Robot, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return robot.random_configuration(rng), rng.normal(scale=1.5, size=robot.dof)


@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_and_bias_match_mujoco(name: str) -> None:
    robot, dyn, _, _ = _setup(name)
    for seed in range(25):
        q, qd = _random_state(robot, seed)
        m, d = _mj_state(name, q, qd)
        np.testing.assert_allclose(dyn.mass_matrix(q), _mj_mass(m, d), atol=1e-10)
        np.testing.assert_allclose(dyn.bias(q, qd), d.qfrc_bias, atol=1e-9)
        np.testing.assert_allclose(
            dyn.coriolis(q, qd) @ qd + dyn.gravity(q), d.qfrc_bias, atol=1e-9
        )
        _, d0 = _mj_state(name, q, np.zeros(robot.dof))
        np.testing.assert_allclose(dyn.gravity(q), d0.qfrc_bias, atol=1e-10)


@pytest.mark.parametrize("name", ROBOTS)
def test_armature_is_the_mjcf_exports(name: str) -> None:
    _, dyn, m, _ = _setup(name)
    np.testing.assert_array_equal(m.dof_armature, ARMATURE_KG_M2)
    np.testing.assert_array_equal(dyn.parameters.armature, ARMATURE_KG_M2)


@pytest.mark.parametrize("name", ROBOTS)
def test_observer_terms_are_fresh_views_of_one_pass(name: str) -> None:
    robot, dyn, _, _ = _setup(name)
    for seed in range(5):
        q, qd = _random_state(robot, 100 + seed)
        q2, qd2 = _random_state(robot, 200 + seed)
        terms = dyn.observer_terms(np.ascontiguousarray(q), np.ascontiguousarray(qd))
        # copy before the reference calls: they rerun pinocchio on the same Data
        M, C, g = (a.copy() for a in terms)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        np.testing.assert_allclose(M, dyn.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(C, dyn.coriolis(q, qd), atol=1e-12)
        np.testing.assert_allclose(g, dyn.gravity(q), atol=1e-12)
        # the next call overwrites the same arrays with the new state's terms
        again = dyn.observer_terms(np.ascontiguousarray(q2), np.ascontiguousarray(qd2))
        assert all(np.shares_memory(a, b) for a, b in zip(terms, again, strict=True))
        M2, C2, g2 = (a.copy() for a in terms)
        np.testing.assert_allclose(M2, dyn.mass_matrix(q2), atol=1e-12)
        np.testing.assert_allclose(C2, dyn.coriolis(q2, qd2), atol=1e-12)
        np.testing.assert_allclose(g2, dyn.gravity(q2), atol=1e-12)
        assert not np.allclose(M2, M)


@given(
    name=st.sampled_from(ROBOTS),
    seed=st.integers(0, 2**31 - 1),
)
def test_mass_matrix_derivative_is_c_plus_c_transpose(name: str, seed: int) -> None:
    """Ṁ = C + Cᵀ (pinocchio's C), Ṁ by central differences along q̇."""
    robot, dyn, _, _ = _setup(name)
    q, qd = _random_state(robot, seed)
    h = 1e-6
    Mdot = (dyn.mass_matrix(q + h * qd) - dyn.mass_matrix(q - h * qd)) / (2 * h)
    C = dyn.coriolis(q, qd)
    np.testing.assert_allclose(Mdot, C + C.T, atol=1e-6 * max(1.0, float(np.abs(Mdot).max())))
    # and the passivity property it implies: q̇ᵀ (Ṁ − 2C) q̇ = 0
    assert abs(qd @ (Mdot - 2 * C) @ qd) < 1e-5 * max(1.0, float(np.abs(Mdot).max()))


@pytest.mark.parametrize("name", ROBOTS)
def test_point_position_and_jacobian_match_mujoco(name: str) -> None:
    robot, dyn, _, _ = _setup(name)
    rng = np.random.default_rng(7)
    for seed in range(8):
        q, qd = _random_state(robot, 200 + seed)
        m, d = _mj_state(name, q, qd)
        for i, link in enumerate(robot.link_names):
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link)
            pt = rng.normal(scale=0.1, size=3)
            world = d.xmat[b].reshape(3, 3) @ pt + d.xpos[b]
            np.testing.assert_allclose(dyn.point_position(q, link, pt), world, atol=1e-12)
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, world, b)
            J = dyn.point_jacobian(q, i, pt)
            np.testing.assert_allclose(J, jacp, atol=1e-12)
            assert np.all(J[:, i + 1 :] == 0.0)


@pytest.mark.parametrize("name", ROBOTS)
def test_effective_mass_matches_its_definition_on_mujocos_matrices(name: str) -> None:
    robot, dyn, _, _ = _setup(name)
    rng = np.random.default_rng(3)
    for seed in range(10):
        q, qd = _random_state(robot, 300 + seed)
        m, d = _mj_state(name, q, qd)
        M = _mj_mass(m, d)
        for link in (robot.link_names[-1], robot.link_names[len(robot.link_names) // 2]):
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link)
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jacBodyCom(m, d, jacp, None, b)
            com = dyn.parameters.coms[dyn.link_index(link)]
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            # impulse view: a unit impulse along u at the point changes q̇ by M⁻¹Jᵀu and
            # the point's speed along u by uᵀJM⁻¹Jᵀu = 1/m_u
            dv = u @ jacp @ np.linalg.solve(M, jacp.T @ u)
            m_u = dyn.effective_mass(q, link, com, 3.0 * u)
            assert m_u == pytest.approx(1.0 / dv, rel=1e-9)
            assert dyn.max_effective_mass(q, link, com) >= m_u * (1 - 1e-9)


def test_effective_mass_of_a_point_mass_on_a_massless_lever() -> None:
    """A hand-checkable case: at the last link's CoM, the effective mass is at least the
    last link's own mass (everything before it only adds) and finite."""
    robot, dyn, _, _ = _setup("iiwa14")
    q = np.zeros(robot.dof) + 0.3
    last = dyn.parameters.masses[-1]
    for u in np.eye(3):
        m_u = dyn.effective_mass(q, robot.dof - 1, dyn.parameters.coms[-1], u)
        assert m_u >= last * (1 - 1e-9)
        assert np.isfinite(m_u)


def test_first_link_cannot_move_along_its_axis() -> None:
    robot, dyn, _, _ = _setup("iiwa14")
    q = np.zeros(robot.dof)
    axis = np.asarray(robot.description.joints[0].axis, dtype=float)
    assert dyn.effective_mass(q, 0, [0.05, 0.0, 0.1], axis) == float("inf")
    assert dyn.max_effective_mass(q, 0, [0.05, 0.0, 0.1]) == float("inf")


@pytest.mark.parametrize("name", ROBOTS)
def test_perturbed_parameters_stay_within_ten_percent_and_are_seeded(name: str) -> None:
    robot, dyn, _, _ = _setup(name)
    nom = nominal_parameters(robot)
    a = perturbed_parameters(nom, np.random.default_rng(5))
    b = perturbed_parameters(nom, np.random.default_rng(5))
    c = perturbed_parameters(nom, np.random.default_rng(6))
    np.testing.assert_array_equal(a.masses, b.masses)
    assert not np.allclose(a.masses, c.masses)
    assert np.all(np.abs(a.masses / nom.masses - 1) <= 0.1)
    reach = np.linalg.norm(nom.coms, axis=1, keepdims=True)
    assert np.all(np.abs(a.coms - nom.coms) <= 0.1 * reach + 1e-15)
    assert np.all(np.linalg.norm(a.coms - nom.coms, axis=1) > 0.0)
    ratio = (a.masses / nom.masses)[:, None, None]
    np.testing.assert_allclose(a.inertias, nom.inertias * ratio)
    assert not np.allclose(a.masses, nom.masses)
    np.testing.assert_array_equal(nom.masses, dyn.parameters.masses)
    other = RigidBodyDynamics(robot, parameters=a)
    q, _ = _random_state(robot, 1)
    M_nom, M_per = dyn.mass_matrix(q), other.mass_matrix(q)
    assert not np.allclose(M_nom, M_per)
    np.testing.assert_allclose(M_per, M_per.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M_per) > 0)
    assert np.abs(M_per - M_nom).max() < 0.35 * np.abs(M_nom).max()


def test_bad_inputs_raise_safetouch_errors() -> None:
    robot, dyn, _, _ = _setup("cora")
    with pytest.raises(DynamicsError, match="q: shape"):
        dyn.mass_matrix(np.zeros(3))
    with pytest.raises(DynamicsError, match="NaN"):
        dyn.gravity(np.full(robot.dof, np.nan))
    with pytest.raises(DynamicsError, match="link 'nope'"):
        dyn.point_jacobian(np.zeros(robot.dof), "nope", [0, 0, 0])
    with pytest.raises(DynamicsError, match="link = 99"):
        dyn.point_jacobian(np.zeros(robot.dof), 99, [0, 0, 0])
    with pytest.raises(DynamicsError, match="direction: zero"):
        dyn.effective_mass(np.zeros(robot.dof), 3, [0, 0, 0], [0, 0, 0])
    with pytest.raises(DynamicsError, match="fraction"):
        perturbed_parameters(dyn.parameters, np.random.default_rng(0), fraction=0.7)
    nom = nominal_parameters(safetouch.load_robot("iiwa14"))
    with pytest.raises(DynamicsError, match="parameters"):
        RigidBodyDynamics(robot, parameters=nom)
    assert issubclass(DynamicsError, SafetouchError)


def test_import_stays_light() -> None:
    """Importing the new modules loads neither pinocchio nor the observer's kernels (nor
    numba, beyond what ``safetouch.control`` itself imports)."""
    code = (
        "import sys, safetouch.control; before = 'numba' in sys.modules; "
        "import safetouch.model.dynamics, safetouch.control.collision, "
        "safetouch.control.power_force_limit; "
        "print('pinocchio' in sys.modules, ('numba' in sys.modules) == before, "
        "'safetouch.control.collision_kernels' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == ["False", "True", "False"]


@pytest.mark.parametrize("name", ROBOTS)
def test_effective_mass_matches_an_impulse_in_mujoco(name: str) -> None:
    """Hit the resting arm (no gravity, actuators or damping) with a short push F along u
    at a link's centre of mass: the point's speed along u after one step is F Δt / m_u."""
    robot, dyn, _, _ = _setup(name)
    m = mujoco.MjModel.from_xml_string(robot.mjcf())
    m.opt.gravity[:] = 0.0
    m.dof_damping[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    d = mujoco.MjData(m)
    rng = np.random.default_rng(9)
    impulse = 0.05  # N·s
    for _ in range(6):
        q = robot.random_configuration(rng)
        link = robot.dof - 1 - int(rng.integers(0, 3))
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, robot.link_names[link])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q
        d.xfrc_applied[b, :3] = u * impulse / m.opt.timestep
        mujoco.mj_step(m, d)
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacBodyCom(m, d, jacp, None, b)
        speed_along_u = float(u @ jacp @ d.qvel)
        m_u = dyn.effective_mass(q, link, dyn.parameters.coms[link], u)
        assert speed_along_u == pytest.approx(impulse / m_u, rel=0.02)
