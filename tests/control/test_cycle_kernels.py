"""The cycle's compiled steps against the Python they replaced (issue 11, the cycle time).

- hand guiding (``attractor_kernels.guide_step_into``) against the admittance oracle
  ``reference_guidance.py`` and the attractor's barrier;
- time scaling (``attractor_kernels.scale_step_into``) against R_prev exp(k log(R_prevᵀ R))
  of ``safetouch.model.lie``;
- the cycle's contacts in the base frame (``Sensing``) against ``SkinContact.in_base``:
  to 1e-15 (bit-identical where numpy's OpenBLAS rounds a 3 × 3 matrix-vector product
  as the kernel does, fma(r₂, x₂, fma(r₀, x₀, r₁x₁)), which keeps the recorded commands
  of ``test_command_replay.py``; another CPU's OpenBLAS kernel may round otherwise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import reference_guidance as ref

import safetouch
from safetouch.control import ControllerConfig
from safetouch.control import attractor as att
from safetouch.control.attractor_kernels import guide_step_into, scale_intent_into, scale_step_into
from safetouch.control.behaviours import HandGuiding
from safetouch.control.cycle import Sensing, invalid_input
from safetouch.control.state import ControllerState
from safetouch.control.types import JointState, SkinInput
from safetouch.model.lie import exp_so3, log_so3
from safetouch.skin.cuff import SkinContact


@pytest.mark.parametrize("seed", [0, 1])
def test_guiding_step_matches_the_admittance_oracle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    base = ControllerConfig()
    cfg = dataclasses.replace(
        base, guiding=dataclasses.replace(base.guiding, force_max=15.0, speed_max=0.1)
    )
    g, a = cfg.guiding, cfg.attractor
    params = HandGuiding(cfg).params
    margin = a.obstacle_margin + a.tracking_allowance
    for trial in range(300):
        k = int(rng.integers(0, 4))
        vectors = rng.normal(scale=rng.choice([0.5, 5.0, 30.0]), size=(k, 3))
        pushes = np.flatnonzero(rng.uniform(size=k) < 0.7).astype(np.int64)
        guiding = bool(rng.uniform() < 0.5)
        guide_v = rng.normal(scale=rng.choice([0.01, 0.2]), size=3)
        x = rng.normal(scale=0.3, size=3)
        obstacles = att.pack_obstacles(
            [safetouch.Sphere(x + rng.normal(scale=0.1, size=3), 0.03)] if trial % 3 else []
        )
        guide_new, v_new, x_new = np.full(3, np.nan), np.full(3, np.nan), np.full(3, np.nan)
        felt, speed = guide_step_into(
            vectors, pushes, guiding, guide_v, x, obstacles, params, guide_new, v_new, x_new
        )
        f = sum((vectors[i] for i in pushes), np.zeros(3))
        assert felt == (len(pushes) > 0 and np.linalg.norm(f) > g.deadband)
        if not (guiding or felt):
            assert speed == 0.0 and np.isnan(guide_new).all()
            continue
        want = ref.admittance_step(guide_v, f, g, cfg.cycle.dt)
        np.testing.assert_allclose(guide_new, want, rtol=0, atol=1e-15)
        assert speed == pytest.approx(np.linalg.norm(want), rel=1e-12, abs=1e-15)
        v = att.barrier(x, want, obstacles, margin, a.barrier_gain, cfg.cycle.dt)
        np.testing.assert_allclose(v_new, v, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(x_new, x + v_new * cfg.cycle.dt)  # numpy's rounding


def test_time_scaling_step_matches_the_geodesic() -> None:
    rng = np.random.default_rng(3)
    for trial in range(400):
        R_prev = exp_so3(rng.normal(size=3))
        angle = [1e-9, 1e-4, 0.01, 1.0, np.pi - 1e-4][trial % 5]
        axis = rng.normal(size=3)
        R = R_prev @ exp_so3(angle * axis / np.linalg.norm(axis))
        x_prev, x = rng.normal(size=3), rng.normal(size=3)
        k_s = float(rng.uniform(0.0, 2.0))
        x_new, R_new = np.empty(3), np.empty((3, 3))
        scale_step_into(x_prev, R_prev, x, R, k_s, x_new, R_new)
        want = R_prev @ exp_so3(k_s * log_so3(R_prev.T @ R))
        np.testing.assert_allclose(R_new, want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x_new, x_prev + k_s * (x - x_prev), rtol=0, atol=1e-15)
        # the cycle's one call: the same step, its pose and the scaled velocities
        vel, hand_v, guide_v = rng.normal(size=(3, 3))
        out = [np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)]
        T = np.full((4, 4), np.nan)
        scale_intent_into(x_prev, R_prev, x, R, vel, hand_v, guide_v, k_s, *out, T)
        k = min(k_s, 1.0)
        np.testing.assert_array_equal(out[0], x_new)
        np.testing.assert_array_equal(out[1], R_new)
        np.testing.assert_array_equal(T[:3, :3], R_new)
        np.testing.assert_array_equal(T[:3, 3], x_new)
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_array_equal(out[2], vel * k)
        np.testing.assert_array_equal(out[3], hand_v * k_s)
        np.testing.assert_array_equal(out[4], guide_v * k)


@pytest.mark.parametrize("name", ["cora", "panda"])
def test_sensed_contacts_are_in_base(name: str) -> None:
    robot = safetouch.load_robot(name)
    sensing = Sensing(robot, release_force=1.0)
    hand = ControllerState.empty(robot.dof, robot.description.n_prefix).hand
    rng = np.random.default_rng(4)
    names = list(robot.link_names)
    for _ in range(50):
        q = robot.random_configuration(rng)
        contacts = []
        for cuff in robot.description.cuffs:
            point = cuff.origin + rng.uniform() * cuff.length * cuff.axis + cuff.radius * cuff.zero
            force = float(rng.choice([0.5, 5.0]))
            contacts.append(SkinContact(cuff.name, cuff.link, point, -cuff.zero, force, 0, 0.0))
        skin = SkinInput(0.0, tuple(contacts))
        cycle = sensing.cycle(JointState(0.0, q, np.zeros(robot.dof)), skin, 0.0, hand, 0.0, q)
        for m, c in enumerate(contacts):
            b = c.in_base(cycle.frames[names.index(c.link)])
            np.testing.assert_allclose(cycle.points[m], b.point, rtol=0, atol=1e-15)
            np.testing.assert_allclose(cycle.normals[m], b.normal, rtol=0, atol=1e-15)
            np.testing.assert_allclose(cycle.force_vectors[m], b.force_vector, rtol=0, atol=1e-14)
        for role, idx in cycle.touching.items():
            assert all(contacts[i].force >= 1.0 for i in idx)
            assert all(sensing.roles[contacts[i].cuff] == role for i in idx)
        assert sum(len(v) for v in cycle.touching.values()) == sum(c.force >= 1.0 for c in contacts)


def test_sensing_keeps_a_bounded_pattern_cache_and_sorts_every_pattern(
    cora: safetouch.Robot,
) -> None:
    """Ten contacts pressed at random: ~2¹⁰ patterns of pressed roles, more than the cache
    keeps; each cycle's ``touching`` is still exactly the pressed contacts by role."""
    from safetouch.control import cycle as cycle_module

    sensing = Sensing(cora, release_force=1.0)
    hand = ControllerState.empty(cora.dof, cora.description.n_prefix).hand
    q = np.zeros(cora.dof)
    cuffs = cora.description.cuffs
    rng = np.random.default_rng(7)
    for _ in range(600):
        contacts = []
        for m in range(10):
            cuff = cuffs[m % len(cuffs)]
            force = float(rng.choice([0.5, 5.0]))
            point = cuff.origin + cuff.radius * cuff.zero
            contacts.append(SkinContact(cuff.name, cuff.link, point, -cuff.zero, force, 0, 0.0))
        cycle = sensing.cycle(
            JointState(0.0, q, np.zeros(cora.dof)), SkinInput(0.0, tuple(contacts)), 0.0, hand,
            0.0, q,
        )  # fmt: skip
        assert cycle is not None
        want: dict[str, list[int]] = {}
        for m, c in enumerate(contacts):
            if c.force >= 1.0:
                want.setdefault(sensing.roles[c.cuff], []).append(m)
        assert {r: list(ix) for r, ix in cycle.touching.items()} == want
        for role in want:
            points, _ = cycle.push_arrays(role)
            np.testing.assert_array_equal(points, cycle.points[cycle.touching[role]])
        assert len(sensing._touching) <= cycle_module._TOUCHING_PATTERNS


def test_sensing_refuses_exactly_what_invalid_input_refuses(cora: safetouch.Robot) -> None:
    """The sensing kernel's finiteness test (q, q̇, each contact's force, point and
    normal) and its checks of the shapes, torques, time and stamp refuse a cycle
    (None) exactly where ``invalid_input`` gives a reason; a contact on an unknown link
    raises only when nothing else is wrong."""
    from safetouch.errors import SkinError

    sensing = Sensing(cora, release_force=1.0)
    n = cora.dof
    hand = ControllerState.empty(n, cora.description.n_prefix).hand
    rng = np.random.default_rng(7)
    cuffs = cora.description.cuffs
    bad_values = [math.nan, math.inf, -math.inf, 1e308]
    refused = 0
    for trial in range(400):
        q = cora.random_configuration(rng)
        qd, tau = rng.normal(size=n), rng.normal(size=n)
        t, stamp = 0.01, 0.01
        contacts = [
            SkinContact(c.name, c.link, rng.normal(size=3), rng.normal(size=3), 5.0, 0, 0.0)
            for c in cuffs[: rng.integers(0, len(cuffs) + 1)]
        ]
        where = trial % 9
        x = float(rng.choice(bad_values)) if trial % 3 else 0.0  # a third untouched
        if where == 0:
            q[rng.integers(n)] = x
        elif where == 1:
            qd[rng.integers(n)] = x
            qd[0] = 1e308 if x == 1e308 else qd[0]  # an overflowing sum counts as inf
        elif where == 2:
            tau[rng.integers(n)] = x
        elif where == 3:
            t = x if not math.isfinite(x) else t
        elif where == 4:
            stamp = x if not math.isfinite(x) else stamp
        elif contacts and where in (5, 6, 7):
            c = contacts[rng.integers(len(contacts))]
            if where == 5:
                c.point[rng.integers(3)] = x
            elif where == 6:
                c.normal[rng.integers(3)] = x
            else:
                contacts[contacts.index(c)] = dataclasses.replace(c, force=x)
        elif where == 8:
            q = q[:-1] if trial % 2 else q
        state = JointState(t, q, qd, tau if trial % 4 else None)
        skin = SkinInput(stamp, tuple(contacts))
        reason = invalid_input(state, skin, t, n)
        cycle = sensing.cycle(state, skin, t, hand, 0.0, np.zeros(n))
        assert (cycle is None) == (reason is not None), (trial, reason)
        refused += reason is not None
        if contacts:
            c = contacts[0]
            wrong = SkinInput(stamp, (dataclasses.replace(c, link="no_such_link"), *contacts[1:]))
            if invalid_input(state, wrong, t, n) is not None:  # a NaN stops before the link
                assert sensing.cycle(state, wrong, t, hand, 0.0, np.zeros(n)) is None
            else:
                with pytest.raises(SkinError):
                    sensing.cycle(state, wrong, t, hand, 0.0, np.zeros(n))
    assert 100 < refused < 300  # both outcomes are exercised


def test_intent_pose_is_the_hand_state_of_any_layout() -> None:
    """``intent_pose`` (one compiled call) is [R x; 0 0 0 1] of the hand state, also for
    a Fortran-ordered rotation and a strided position, built once per hand state."""
    from safetouch.control.state import intent_pose

    s = ControllerState.empty(8, 1)
    rng = np.random.default_rng(3)
    for R, x in (
        (exp_so3(rng.normal(size=3)), rng.normal(size=3)),
        (np.asfortranarray(exp_so3(rng.normal(size=3))), rng.normal(size=6)[::2]),
    ):
        s.hand = att.HandState(x, R, np.array([1.0, 0.0, 0.0]), 0.0, np.zeros(3))
        T = intent_pose(s)
        np.testing.assert_array_equal(T[:3, :3], R)
        np.testing.assert_array_equal(T[:3, 3], x)
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
        assert intent_pose(s) is T
