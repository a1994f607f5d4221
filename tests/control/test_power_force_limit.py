"""ISO/TS 15066 power and force limiting: the formula, the table, and the link caps."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import reference_power_force_limit as reference
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.control.config import ISO_TS_15066_QUASI_STATIC_N
from safetouch.control.power_force_limit import (
    BODY_REGIONS,
    DEFAULT_REGION,
    BodyRegion,
    LinkContactPoint,
    LinkSpeedLimiter,
    body_region,
    crude_robot_mass,
    default_contact_points,
    link_speed_caps,
    max_speed,
    reduced_mass,
)
from safetouch.errors import ConfigError
from safetouch.model.dynamics import RigidBodyDynamics


@functools.cache
def _dyn(name: str) -> RigidBodyDynamics:
    return RigidBodyDynamics(safetouch.load_robot(name))


def test_hand_computed_speed_caps() -> None:
    hand = BODY_REGIONS["hand"]
    # μ = (1/0.6 + 1/10)⁻¹ = 6/10.6 kg; k = 75 000 N/m; v = 280 / √(μ k)
    assert reduced_mass(0.6, 10.0) == pytest.approx(6.0 / 10.6)
    assert max_speed(hand, 10.0) == pytest.approx(280.0 / math.sqrt(6.0 / 10.6 * 75_000.0))
    assert max_speed(hand, 10.0) == pytest.approx(1.35896, abs=1e-5)
    chest = BODY_REGIONS["chest"]  # μ = (1/40 + 1/20)⁻¹ = 40/3 kg, k = 25 000 N/m
    assert max_speed(chest, 20.0) == pytest.approx(280.0 / math.sqrt(40.0 / 3.0 * 25_000.0))
    assert max_speed(chest, 20.0) == pytest.approx(0.48497, abs=1e-5)
    # a robot point that cannot yield: μ = m_H
    assert max_speed(hand, math.inf) == pytest.approx(280.0 / math.sqrt(0.6 * 75_000.0))
    assert max_speed(BODY_REGIONS["skull"], 5.0) == 0.0  # no transient contact permitted
    assert crude_robot_mass(17.5, 1.0) == pytest.approx(9.75)


@given(
    m_r=st.floats(0.1, 1e4),
    factor=st.floats(1.01, 100.0),
    region=st.sampled_from(sorted(set(BODY_REGIONS) - {"skull", "face"})),
)
def test_cap_falls_with_robot_mass_and_bounds_the_energy(
    m_r: float, factor: float, region: str
) -> None:
    r = BODY_REGIONS[region]
    v = max_speed(r, m_r)
    assert max_speed(r, m_r * factor) < v
    assert max_speed(r, m_r * factor) >= max_speed(r, math.inf)
    stiffer = BodyRegion(r.name, r.force_quasi_static_n, r.force_transient_n,
                         r.stiffness_n_per_m * factor, r.effective_mass_kg)  # fmt: skip
    assert max_speed(stiffer, m_r) < v
    stronger = BodyRegion(r.name, r.force_quasi_static_n, r.force_transient_n * factor,
                          r.stiffness_n_per_m, r.effective_mass_kg)  # fmt: skip
    assert max_speed(stronger, m_r) > v
    # the impact at the cap stores exactly F_T²/(2k) in the region's spring
    mu = reduced_mass(r.effective_mass_kg, m_r)
    energy = 0.5 * mu * v * v
    assert energy == pytest.approx(r.force_transient_n**2 / (2 * r.stiffness_n_per_m))


def test_table_matches_the_config_and_the_two_to_one_rule() -> None:
    assert set(BODY_REGIONS) == set(ISO_TS_15066_QUASI_STATIC_N)
    for name, region in BODY_REGIONS.items():
        assert region.force_quasi_static_n == ISO_TS_15066_QUASI_STATIC_N[name]
        if name in ("skull", "face"):
            assert region.force_transient_n == 0.0
        else:
            assert region.force_transient_n == 2.0 * region.force_quasi_static_n
    hand = BODY_REGIONS[DEFAULT_REGION]
    assert (hand.force_transient_n, hand.stiffness_n_per_m, hand.effective_mass_kg) == (
        280.0,
        75_000.0,
        0.6,
    )


@pytest.mark.parametrize("name", ["cora", "iiwa14"])
def test_link_caps_use_the_effective_mass_along_the_motion(name: str) -> None:
    dyn = _dyn(name)
    robot = dyn.robot
    rng = np.random.default_rng(11)
    points = [
        LinkContactPoint(i, tuple(float(x) for x in dyn.parameters.coms[i]), region)
        for i, region in ((robot.dof - 1, "hand"), (robot.dof - 3, "lower_arm"))
    ]
    for _ in range(10):
        q = robot.random_configuration(rng)
        qd = rng.normal(scale=1.5, size=robot.dof)
        caps = link_speed_caps(dyn, q, qd, points)
        for k, c in enumerate(points):
            v = dyn.point_jacobian(q, c.link, c.point) @ qd
            assert caps.speed[k] == pytest.approx(np.linalg.norm(v))
            m_u = dyn.effective_mass(q, c.link, c.point, v)
            assert caps.effective_mass[k] == pytest.approx(m_u)
            assert caps.v_max[k] == pytest.approx(max_speed(body_region(c.region), m_u))
        assert 0.0 < caps.scale <= 1.0
        assert np.all(caps.scale * caps.speed <= caps.v_max * (1 + 1e-12))
        if caps.scale < 1.0:
            assert np.any(np.isclose(caps.scale * caps.speed, caps.v_max))
    # at rest: the worst direction's (largest) mass, so the lowest cap
    q = robot.random_configuration(rng)
    rest = link_speed_caps(dyn, q, np.zeros(robot.dof), points)
    moving = link_speed_caps(dyn, q, rng.normal(size=robot.dof), points)
    assert rest.scale == 1.0
    assert np.all(rest.v_max <= moving.v_max * (1 + 1e-9))


def test_effective_mass_cap_versus_the_crude_half_mass() -> None:
    """On the iiwa14 the crude m_R = M/2 = 8.75 kg is too cautious in typical postures
    and unsafe near a stretched arm moving along its own axis."""
    dyn = _dyn("iiwa14")
    robot = dyn.robot
    crude = crude_robot_mass(dyn.parameters.total_mass)
    assert crude == pytest.approx(8.75)
    hand = BODY_REGIONS["hand"]
    crude_cap = max_speed(hand, crude)
    rng = np.random.default_rng(2)
    point = dyn.parameters.coms[-1]
    typical = np.array(
        [
            dyn.effective_mass(robot.random_configuration(rng), robot.dof - 1, point, u)
            for u in rng.normal(size=(40, 3))
        ]
    )
    assert np.median(typical) < 0.7 * crude
    # with a 0.6 kg hand the reduced mass is ~m_H either way; on the chest it is not
    assert max_speed(hand, float(np.median(typical))) > crude_cap
    chest = BODY_REGIONS["chest"]
    assert max_speed(chest, float(np.median(typical))) > 1.3 * max_speed(chest, crude)
    # nearly straight up (elbow bent 0.1 rad), pushed along the arm: the joints barely
    # move the hand that way, so nearly the whole arm's inertia is felt
    q = np.zeros(robot.dof)
    q[3] = 0.1
    along = dyn.effective_mass(q, robot.dof - 1, point, [0.0, 0.0, 1.0])
    assert along > 5.0 * crude
    assert max_speed(hand, along) < crude_cap


def test_bad_regions_and_points_raise_config_errors() -> None:
    with pytest.raises(ConfigError, match="body_region = 'elbowz'"):
        body_region("elbowz")
    with pytest.raises(ConfigError, match="stiffness_n_per_m"):
        BodyRegion("x", 10.0, 20.0, 0.0, 1.0)
    with pytest.raises(ConfigError, match="force_transient_n"):
        BodyRegion("x", 10.0, -1.0, 1.0, 1.0)
    with pytest.raises(ConfigError, match="m_R"):
        reduced_mass(1.0, 0.0)
    with pytest.raises(ConfigError, match=r"LinkContactPoint\.point"):
        LinkContactPoint(0, (0.0, math.nan, 0.0))
    with pytest.raises(ConfigError, match="body_region"):
        LinkContactPoint(0, (0.0, 0.0, 0.0), "knee")
    with pytest.raises(ConfigError, match="crude_robot_mass"):
        crude_robot_mass(0.0)


@pytest.mark.parametrize("name", ["cora", "iiwa14"])
def test_compiled_limiter_matches_the_numpy_oracle(name: str) -> None:
    """The limiter's kernel (Cholesky of M, Jacobi eigenvalue) gives the oracle's
    Jacobians, caps and scale (explicit M⁻¹, eigvalsh), moving and at rest, and its
    round robin refreshes ⌈k/period⌉ points a call."""
    dyn = _dyn(name)
    robot = dyn.robot
    points = default_contact_points(robot, "hand")
    points[-1] = LinkContactPoint(points[-1].link, points[-1].point, "skull")  # cap 0
    lim = LinkSpeedLimiter(dyn, points, period=3)
    links = [int(c.link) for c in points]
    pts = [np.array(c.point) for c in points]
    regions = [body_region(c.region) for c in points]
    rng = np.random.default_rng(5)
    for trial in range(8):
        q = robot.random_configuration(rng)
        qd = np.zeros(robot.dof) if trial % 4 == 0 else rng.normal(scale=1.0, size=robot.dof)
        frames = robot.joint_frames(q)
        fresh = LinkSpeedLimiter(dyn, points, period=3)
        fresh.update(q, qd, frames)  # the first call refreshes every point
        jac, caps = reference.refresh(dyn, q, qd, frames, links, pts, regions)
        np.testing.assert_allclose(fresh.jacobians, jac, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fresh.caps, caps, rtol=1e-9)
        assert fresh.caps[-1] == 0.0
        qd_des = rng.normal(scale=0.5, size=robot.dof)
        assert fresh.scale(qd_des) == pytest.approx(reference.scale(jac, caps, qd_des), rel=1e-9)
        # round robin: the next call refreshes the next ⌈k/3⌉ points only
        before = lim.caps.copy()
        lim.update(q, qd, frames)
        if trial:
            changed = np.flatnonzero(~np.isclose(lim.caps, before, rtol=0, atol=0))
            assert len(changed) <= -(-len(points) // 3)


def test_skin_torque_kernel_is_the_point_jacobian_transpose() -> None:
    """The cycle's skin torque Σ J_cᵀ F (compiled with the sensing, from the measured
    link frames; the collision monitor's skin compensation) equals pinocchio's point
    Jacobians transposed times the forces, and each contact's point speed |J_c q̇|."""
    from safetouch.control.cycle import Sensing
    from safetouch.control.state import ControllerState
    from safetouch.control.types import JointState, SkinInput
    from safetouch.skin.cuff import SkinContact

    dyn = _dyn("cora")
    robot = dyn.robot
    sensing = Sensing(robot, release_force=0.5)
    hand = ControllerState.empty(robot.dof, robot.description.n_prefix).hand
    rng = np.random.default_rng(2)
    names = robot.link_names
    for _ in range(5):
        q = robot.random_configuration(rng)
        qd = rng.normal(size=robot.dof)
        frames = robot.joint_frames(q)
        contacts, expected, speeds = [], np.zeros(robot.dof), []
        for i in rng.choice(robot.dof, size=3):
            local, normal = rng.normal(scale=0.1, size=3), rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            c = SkinContact("cuff", names[int(i)], local, normal, float(rng.uniform(1, 30)), 0, 0)
            b = c.in_base(frames[int(i)])
            contacts.append(c)
            J = dyn.point_jacobian(q, int(i), local)
            expected += J.T @ b.force_vector
            speeds.append(np.linalg.norm(J @ qd))
        skin = SkinInput(0.0, tuple(contacts))
        cycle = sensing.cycle(JointState(0.0, q, qd), skin, 0.0, hand, 0.0, q)
        np.testing.assert_allclose(cycle.skin_torque, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cycle.point_speeds, speeds, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(cycle.frames, frames)
        assert cycle.tracking_error == 0.0


def test_the_cycle_compiles_nothing_after_reset() -> None:
    """Every kernel the cycle calls (limiter, skin compensation, contact speeds,
    observer, limits) is compiled for the argument types the cycle passes before the
    first cycle: no compile lands inside the loop."""
    from tests.control.control_helpers import CORA_Q0, touch

    import safetouch.jit
    from safetouch.control import HapticController, JointState, KinematicRobot

    robot = safetouch.load_robot("cora")
    arm = KinematicRobot(robot, CORA_Q0)
    ctl = HapticController(robot)
    ctl.reset(arm.read_state())
    modules = [
        "safetouch.control.power_force_limit_kernels",
        "safetouch.control.collision_kernels",
        "safetouch.control.limits_kernels",
        "safetouch.control.cycle_kernels",
        "safetouch.control.attractor_kernels",
    ]

    def signatures() -> dict[str, int]:
        out = {}
        for m in modules:
            mod = safetouch.jit.kernels(m)
            for name in dir(mod):
                sig = getattr(getattr(mod, name), "signatures", None)
                if sig is not None:
                    out[f"{m}.{name}"] = len(sig)
        return out

    before = signatures()
    ctl.set_target(robot.fk(CORA_Q0)[:3, 3] + np.array([0.05, 0.0, 0.0]))
    for k in range(30):
        s = arm.read_state()
        press = (
            [touch(robot, s.q, "forearm_cuff", np.array([0.0, 0.0, -1.0]), 2.0)] if k > 10 else []
        )
        tau = ctl.dynamics.bias(s.q, s.qd)
        arm.send(ctl.step(JointState(s.t, s.q, s.qd, tau), press, (k + 1) * ctl.dt))
    grown = {k: (before.get(k), v) for k, v in signatures().items() if before.get(k) != v}
    assert not grown
