"""The compiled attractor dynamics against the numpy version they replaced.

``reference_attractor.py`` is a frozen copy of the numpy ``heading_rate``, ``barrier``,
``hand_step`` and ``closest_point``. Seeded and hypothesis-drawn states — positions,
headings (also exactly away from the target, exactly at an obstacle, on the axes and on
the ties of the perpendicular's choice), speeds, velocities, orientation errors from 0
to π, targets at and near the arrive tolerance, 0–4 spheres and capsules (degenerate
ones, zero radii, the hand inside a margin or on a core), several dt — must give the
same new state to 1e-12 through sequences of shapes and through packed arrays, and NaN
must come out where (and only where) it did.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import reference_attractor as ref
from hypothesis import given
from hypothesis import strategies as st

from safetouch.control import ControllerConfig, attractor_kernels
from safetouch.control import attractor as att
from safetouch.control.attractor import HandState
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import exp_so3

TOL = 1e-12
CFG = ControllerConfig().attractor
CFGS = [
    CFG,
    dataclasses.replace(CFG, delta_theta=0.0, obstacle_margin=0.0, tracking_allowance=0.0),
    dataclasses.replace(CFG, beta1=0.0, accel_max=0.05, arrive_tolerance=1e-3),
    dataclasses.replace(
        CFG, lambda_target=40.0, beta2=0.2, barrier_gain=1.0, speed_max=1.0, hand_radius=0.2
    ),
    dataclasses.replace(CFG, rotation_gain=50.0, rotation_speed_max=5.0, accel_max=20.0),
]
DTS = [1e-3, 2e-4, 5e-3, 1e-2]
TOLERANCE_FACTORS = [0.0, 1.0, 1.0 - 1e-6, 1.0 + 1e-6, 1e-9, 0.5, 2.0, 5.0]
AXES = np.eye(3)
TIES = [
    np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0),
    np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0),
    np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0),
    np.array([-1.0, 1.0, -1.0]) / math.sqrt(3.0),
]


def within(new: np.ndarray, old: np.ndarray) -> bool:
    """Equal to TOL (relative above 1), NaN exactly where the reference has NaN."""
    nan = np.isnan(old)
    return bool(
        np.array_equal(nan, np.isnan(new))
        and np.all(np.abs(new[~nan] - old[~nan]) <= TOL * (1.0 + np.abs(old[~nan])))
    )


def _flat(state: HandState, v: np.ndarray) -> np.ndarray:
    """A step's whole result as one vector: the fields :func:`same_step` compares."""
    return np.concatenate(
        [state.position, np.ravel(state.rotation), state.heading, state.velocity, [state.speed], v]
    )


def close(new: np.ndarray, old: np.ndarray, what: object) -> None:
    """Equal to TOL (relative above 1), with NaN exactly where the reference has NaN.

    (Inside a margin with a short dt, the barrier asks for ~100 m/s: there the two
    differ in the last ~50 ulps, 1e-12 of the value.)
    """
    new, old = np.asarray(new), np.asarray(old)
    if within(new, old):
        return
    if callable(what):
        what = what()
    if not isinstance(what, str):
        what = " ".join(map(str, what))
    np.testing.assert_allclose(new, old, rtol=TOL, atol=TOL, equal_nan=True, err_msg=what)


def same_step(
    state: HandState, tp: np.ndarray, tR: np.ndarray, obs: list, cfg, dt: float
) -> tuple[HandState, np.ndarray, HandState] | None:
    """hand_step through shapes and through the packed array, both equal to the reference;
    the kernel's new state and velocity, and the reference's new state.

    Where the reference divides floats by zero (a zero-radius obstacle with Δθ = 0 has
    σ = 0), the kernel raises the same ZeroDivisionError.
    """
    packed = att.pack_obstacles(obs)
    try:
        with np.errstate(all="ignore"):
            old, v_old = ref.hand_step(state, tp, tR, obs, cfg, dt)
    except ZeroDivisionError:
        for o in (obs, packed):
            with pytest.raises(ZeroDivisionError):
                att.hand_step(state, tp, tR, o, cfg, dt)
        return None
    flat_old = _flat(old, v_old)
    for label, o in (("shapes", obs), ("packed", packed)):
        new, v_new = att.hand_step(state, tp, tR, o, cfg, dt)
        assert v_new is new.velocity
        assert isinstance(new.speed, float)
        if within(_flat(new, v_new), flat_old):  # all fields at once; else name the one
            continue

        def what(label: str = label) -> str:
            return f"{label}: {state}, target {tp}, {tR}, {obs}, dt {dt}"

        for field in ("position", "rotation", "heading", "velocity", "speed"):
            close(getattr(new, field), getattr(old, field), lambda f=field: f + " " + what())
        close(v_new, v_old, lambda: "returned velocity " + what())
        raise AssertionError(f"within() and close() disagree: {what()}")
    return new, v_new, old


def random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_obstacles(rng: np.random.Generator, x: np.ndarray, k: int) -> list:
    """k spheres and capsules around x: near and far, degenerate, x inside or on a core."""
    obs: list = []
    for _ in range(k):
        kind = rng.integers(0, 8)
        r = 0.0 if rng.random() < 0.1 else rng.uniform(0.005, 0.08)
        if kind == 0:  # the hand exactly at the centre
            obs.append(Sphere(x, r))
        elif kind == 1:  # the hand inside radius + margin
            obs.append(Sphere(x + random_unit(rng) * rng.uniform(0.0, r + 0.035), r))
        elif kind == 2:
            obs.append(Sphere(x + random_unit(rng) * rng.uniform(0.0, 0.4), r))
        elif kind == 3:  # degenerate capsule (a == b)
            a = x + random_unit(rng) * rng.uniform(0.0, 0.2)
            obs.append(Capsule(a, a, r))
        elif kind == 4:  # the hand on the axis, or beyond an end
            d = random_unit(rng) * rng.uniform(0.01, 0.2)
            t = rng.choice([0.0, 0.3, -0.5])
            obs.append(Capsule(x - d * (1.0 + t), x + d * (1.0 - t), r))
        elif kind == 5:  # a nearly degenerate capsule
            a = x + random_unit(rng) * rng.uniform(0.0, 0.2)
            obs.append(Capsule(a, a + random_unit(rng) * 1e-9, r))
        else:
            a = x + random_unit(rng) * rng.uniform(0.0, 0.3)
            obs.append(Capsule(a, a + random_unit(rng) * rng.uniform(0.0, 0.3), r))
    return obs


def special_heading(
    rng: np.random.Generator, x: np.ndarray, target: np.ndarray, obs: list
) -> np.ndarray:
    """A random heading, or one of the cases with a branch of its own."""
    kind = rng.integers(0, 8)
    d = target - x
    if kind == 0 and np.linalg.norm(d) > 1e-12:  # exactly away from the target
        return -d / np.linalg.norm(d)
    if kind == 1 and np.linalg.norm(d) > 1e-12:  # straight at it
        return d / np.linalg.norm(d)
    if kind in (2, 3) and obs:  # exactly at (or away from) an obstacle's closest point
        c, _ = ref.closest_point(obs[rng.integers(0, len(obs))], x)
        r = c - x
        if np.linalg.norm(r) > 1e-12:
            return (1.0 if kind == 2 else -1.0) * r / np.linalg.norm(r)
    if kind == 4:
        return AXES[rng.integers(0, 3)] * rng.choice([-1.0, 1.0])
    if kind == 5:
        return TIES[rng.integers(0, len(TIES))]
    return random_unit(rng)


def orientation_error(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """R and R_tar with the angle of Rᵀ R_tar from 0 to π (near π: the log's other form)."""
    kind = rng.integers(0, 9)
    if kind == 0:  # exactly π, in exact arithmetic: signed permutations
        perm = np.eye(3)[rng.permutation(3)] * rng.choice([-1.0, 1.0], size=3)[:, None]
        R = perm * np.sign(np.linalg.det(perm))
        flip = np.diag(np.roll([1.0, -1.0, -1.0], rng.integers(0, 3)))
        return R, R @ flip
    theta = {
        1: 0.0,
        2: 1e-9,
        3: 1e-6 * rng.uniform(0.9, 1.1),
        4: math.pi - 1e-3 * rng.uniform(0.999, 1.001),
        5: math.pi - rng.uniform(1e-8, 1e-3),
    }.get(int(kind), rng.uniform(0.0, math.pi))
    R = exp_so3(random_unit(rng) * rng.uniform(0.0, math.pi))
    return R, R @ exp_so3(random_unit(rng) * theta)


def random_case(rng: np.random.Generator) -> tuple:
    x = np.zeros(3) if rng.random() < 0.1 else rng.normal(size=3) * 0.3
    cfg = CFGS[rng.integers(0, len(CFGS))]
    dt = DTS[rng.integers(0, len(DTS))]
    if rng.random() < 0.4:  # at or near the arrive tolerance
        factor = TOLERANCE_FACTORS[rng.integers(0, len(TOLERANCE_FACTORS))]
        # Exactly at it only along an axis, where |d| has no rounding: elsewhere the
        # last bit of |d| decides, and may differ between the two (≤ 1 ulp).
        scale = cfg.arrive_tolerance * factor
        axis = scale in (cfg.arrive_tolerance, 1e-3) or rng.random() < 0.5
        direction = AXES[rng.integers(0, 3)] if axis else random_unit(rng)
        target = x + direction * scale
    elif rng.random() < 0.2:  # around 1 mm, where the orientation gain switches
        target = x + random_unit(rng) * 1e-3 * rng.uniform(0.5, 1.5)
    else:
        target = x + random_unit(rng) * rng.uniform(0.0, 0.5)
    obs = random_obstacles(rng, x, int(rng.integers(0, 5)))
    h = special_heading(rng, x, target, obs)
    speed = float(rng.choice([0.0, cfg.speed_max, rng.uniform(0.0, 1.2 * cfg.speed_max)]))
    velocity = {
        0: np.zeros(3),
        1: speed * h,
        2: rng.normal(size=3) * 0.1,
        3: random_unit(rng) * 1.0,
    }[int(rng.integers(0, 4))]
    R, tR = orientation_error(rng)
    return HandState(x, R, h, speed, velocity), target, tR, obs, cfg, dt


@pytest.mark.parametrize("seed", range(4))
def test_hand_step_matches_the_numpy_version(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(1500):
        same_step(*random_case(rng))


@pytest.mark.parametrize("seed", range(2))
def test_heading_rate_and_barrier_match_the_numpy_version(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    for _ in range(1500):
        state, target, _, obs, cfg, dt = random_case(rng)
        x, h = state.position, state.heading
        try:
            with np.errstate(all="ignore"):
                old = ref.heading_rate(x, h, target, obs, cfg)
        except ZeroDivisionError:  # σ = 0: a zero-radius obstacle with Δθ = 0
            with pytest.raises(ZeroDivisionError):
                att.heading_rate(x, h, target, obs, cfg)
        else:
            for o in (obs, att.pack_obstacles(obs)):
                close(att.heading_rate(x, h, target, o, cfg), old, ("heading_rate", x, h, obs))
        v = state.velocity + rng.normal(size=3) * 0.2
        margin = cfg.obstacle_margin + cfg.tracking_allowance
        for accel in (math.inf, cfg.accel_max, 0.3):
            old = ref.barrier(x, v, obs, margin, cfg.barrier_gain, dt, accel)
            for o in (obs, att.pack_obstacles(obs)):
                new = att.barrier(x, v, o, margin, cfg.barrier_gain, dt, accel)
                close(new, old, ("barrier", x, v, obs, accel))
        new = att.barrier(x, v, obs, margin, 0.5, dt)  # accel defaults to ∞
        close(new, ref.barrier(x, v, obs, margin, 0.5, dt), "barrier, default accel")


def test_closest_point_matches_the_numpy_version() -> None:
    rng = np.random.default_rng(7)
    for _ in range(500):
        x = rng.normal(size=3) * 0.3
        for ob in random_obstacles(rng, x + rng.normal(size=3) * 0.05, 4):
            c_new, r_new = att.closest_point(ob, x)
            c_old, r_old = ref.closest_point(ob, x)
            close(c_new, c_old, ("closest point", ob, x))
            assert r_new == r_old
    assert np.array_equal(att.closest_point(Sphere([1, 2, 3], 0.5), np.zeros(3))[0], [1, 2, 3])


def test_the_perpendicular_choice_is_kept() -> None:
    """Exactly away from the target: the side numpy's argmin picked (first minimum)."""
    for h in [*AXES, *(-AXES), *TIES]:
        target = -h
        old = ref.heading_rate(np.zeros(3), h, target, [], CFG)
        new = att.heading_rate(np.zeros(3), h, target, [], CFG)
        close(new, old, f"away from the target, h = {h}")
        assert np.linalg.norm(new) == pytest.approx(CFG.lambda_target)
        # and exactly at an obstacle: the floor of the kick, to the same side
        ob = [Sphere(h * 0.1, 0.02)]
        close(
            att.heading_rate(np.zeros(3), h, h, ob, CFG),
            ref.heading_rate(np.zeros(3), h, h, ob, CFG),
            f"at an obstacle, h = {h}",
        )


def test_steps_along_reaches_around_obstacles() -> None:
    """Realistic states: the reference's own reaches, checked one step at a time."""
    rng = np.random.default_rng(3)
    for _ in range(6):
        x0 = rng.normal(size=3) * 0.2
        goal = x0 + random_unit(rng) * rng.uniform(0.1, 0.4)
        mid = (x0 + goal) / 2 + random_unit(rng) * 0.01
        side = np.array([0.0, 0.05, 0.05])
        obs = [Sphere(mid, 0.03), Capsule(mid - side * [0, -1, 1], mid + side, 0.01)]
        R0 = exp_so3(random_unit(rng) * rng.uniform(0, math.pi))
        tR = R0 @ exp_so3(random_unit(rng) * rng.uniform(0, math.pi))
        state = att.initial_hand_state(x0, R0, goal)
        for _ in range(1500):
            out = same_step(state, goal, tR, obs, CFG, 1e-3)
            assert out is not None
            state = out[2]  # the reference's step (computed once, in same_step)


unit_floats = st.floats(-1.0, 1.0, allow_nan=False)
vec = st.tuples(unit_floats, unit_floats, unit_floats).map(np.array)
shape = st.one_of(
    st.builds(lambda c, r: Sphere(c * 0.3, r), vec, st.floats(0.0, 0.1)),
    st.builds(lambda a, b, r: Capsule(a * 0.3, b * 0.3, r), vec, vec, st.floats(0.0, 0.1)),
    st.builds(lambda a, r: Capsule(a * 0.3, a * 0.3, r), vec, st.floats(0.0, 0.1)),
)


@given(
    x=vec,
    h=vec.filter(lambda v: np.linalg.norm(v) > 1e-3),
    target=vec,
    obs=st.lists(shape, max_size=4),
    speed=st.floats(0.0, 0.4),
    velocity=vec,
    rot=vec,
    err=vec,
    dt=st.floats(1e-4, 1e-2),
    cfg=st.sampled_from(CFGS),
)
def test_hand_step_matches_on_drawn_states(x, h, target, obs, speed, velocity, rot, err, dt, cfg):
    R = exp_so3(rot * math.pi / math.sqrt(3.0))
    tR = R @ exp_so3(err * math.pi / math.sqrt(3.0))
    state = HandState(x * 0.3, R, h / np.linalg.norm(h), speed, velocity * 0.3)
    same_step(state, x * 0.3 + target * 0.3, tR, obs, cfg, dt)


@pytest.mark.parametrize(
    "where", ["target", "target_rotation", "position", "heading", "speed", "velocity", "obstacle"]
)
def test_nan_goes_where_it_went(where: str) -> None:
    """NaN in: the same NaN (or, where Python's min/max swallowed it, the same number) out.

    A NaN target position gives a finite step in the numpy version too: min(s_max, NaN)
    and min(k_R, s/NaN) take the finite side, and the target's pull is skipped. The
    controller never passes one (``set_target`` refuses NaN).
    """
    rng = np.random.default_rng(5)
    for _ in range(50):
        state, target, tR, obs, cfg, dt = random_case(rng)
        obs = [*obs, Sphere(state.position + random_unit(rng) * 0.05, 0.02)]
        fields = dataclasses.asdict(state)
        nan3 = np.array([np.nan, 0.0, 0.0])
        if where == "target":
            target = target + nan3
        elif where == "target_rotation":
            tR = tR.copy()
            tR[rng.integers(0, 3), rng.integers(0, 3)] = np.nan
        elif where == "speed":
            fields["speed"] = np.nan
        elif where in fields:
            fields[where] = fields[where] + nan3
        state = HandState(**fields)
        if where == "obstacle":
            packed = att.pack_obstacles(obs)
            packed[-1, rng.integers(0, 7)] = np.nan
            # the reference takes shapes: a NaN sphere centre, or NaN radius, by hand
            old_obs = [*obs[:-1], _NanShape(packed[-1])]
            try:
                with np.errstate(all="ignore"):
                    old, _ = ref.hand_step(state, target, tR, old_obs, cfg, dt)
            except ZeroDivisionError:
                with pytest.raises(ZeroDivisionError):
                    att.hand_step(state, target, tR, packed, cfg, dt)
                continue
            new, _ = att.hand_step(state, target, tR, packed, cfg, dt)
            for f in ("position", "rotation", "heading", "velocity"):
                close(getattr(new, f), getattr(old, f), f)
            continue
        out = same_step(state, target, tR, obs, cfg, dt)
        if out is None:
            continue
        new = out[0]
        if where == "target_rotation":
            assert np.isnan(new.rotation).all()
        if where == "target":
            assert np.isfinite(new.position).all()  # as in the numpy version


class _NanShape(Capsule):
    """A capsule row with a NaN, for the reference (the shapes refuse NaN)."""

    def __init__(self, row: np.ndarray) -> None:
        object.__setattr__(self, "a", row[:3])
        object.__setattr__(self, "b", row[3:6])
        object.__setattr__(self, "radius", row[6])


def test_pack_obstacles() -> None:
    packed = att.pack_obstacles([Sphere([1, 2, 3], 0.5), Capsule([0, 0, 0], [0, 0, 1], 0.1)])
    assert packed.shape == (2, 7) and packed.dtype == np.float64
    assert packed[0].tolist() == [1, 2, 3, 1, 2, 3, 0.5]
    assert packed[1].tolist() == [0, 0, 0, 0, 0, 1, 0.1]
    assert att.pack_obstacles(packed) is packed
    assert att.pack_obstacles([]).shape == (0, 7)
    assert att.pack_obstacles(()).shape == (0, 7)
    with pytest.raises(ValueError, match=r"\(k, 7\)"):
        att.pack_obstacles(np.zeros((2, 6)))
    with pytest.raises(TypeError, match="neither a Sphere nor a Capsule"):
        att.pack_obstacles([np.zeros(3)])
    # a wrongly packed array never reaches the kernels unchecked
    state = att.initial_hand_state(np.zeros(3), np.eye(3), np.ones(3))
    with pytest.raises(ValueError, match=r"\(k, 7\)"):
        att.hand_step(state, np.ones(3), np.eye(3), np.zeros((1, 6)), CFG, 1e-3)
    with pytest.raises(ValueError, match=r"\(k, 7\)"):
        att.barrier(np.zeros(3), np.zeros(3), np.zeros((1, 3)), 0.01, 0.5, 1e-3)
    with pytest.raises(ValueError, match=r"\(3,\)"):
        att.heading_rate(np.zeros(2), np.ones(3), np.ones(3), [], CFG)


def test_inputs_of_any_layout_and_dtype() -> None:
    """Slices of a pose, integer arrays and lists work as they did (copied where needed)."""
    T = np.eye(4)
    T[:3, 3] = [0.2, 0.1, 0.0]
    state = att.initial_hand_state(np.zeros(3), np.eye(3), T[:3, 3])
    obs = [Sphere([0.1, 0.05, 0.0], 0.01)]
    new, _ = att.hand_step(state, T[:3, 3], T[:3, :3], obs, CFG, 1e-3)
    old, _ = ref.hand_step(state, T[:3, 3], T[:3, :3], obs, CFG, 1e-3)
    close(new.position, old.position, "position")
    close(new.rotation, old.rotation, "rotation")
    new_v = att.barrier([0, 0, 0], np.array([1, 0, 0]), obs, 0.01, 0.5, 1e-3)
    close(new_v, ref.barrier(np.zeros(3), np.array([1.0, 0, 0]), obs, 0.01, 0.5, 1e-3), "v")


def test_warm_up_compiles_the_kernels() -> None:
    attractor_kernels.warm_up()
    for kernel in (
        attractor_kernels.hand_step_into,
        attractor_kernels.heading_rate_into,
        attractor_kernels.barrier_into,
        attractor_kernels.closest_point_into,
    ):
        assert kernel.signatures, kernel


def test_kernel_params_come_from_the_config() -> None:
    """The kernels' named settings are the config's fields (two of them derived)."""
    cfg = CFGS[3]
    p = att.attractor_params(cfg)
    assert isinstance(p, attractor_kernels.AttractorParams)
    assert p.margin == cfg.obstacle_margin + cfg.tracking_allowance
    assert p.tan_half == math.tan(cfg.delta_theta / 2.0)
    for name in set(p._fields) - {"margin", "tan_half"}:
        assert getattr(p, name) == getattr(cfg, name), name
    assert att.attractor_params(cfg) is p  # built once per config
    assert att.attractor_params(CFG) is not p


@pytest.mark.parametrize(
    ("delta_theta", "hand_radius", "obstacle_radius", "gap"),
    [(0.3, 0.05, 0.04, 0.1), (0.0, 0.12, 0.0, 0.03), (1.0, 0.01, 0.2, 0.4), (0.3, 0.3, 0.1, 0.0)],
)
def test_repellor_range_is_the_cited_sigma(
    delta_theta: float, hand_radius: float, obstacle_radius: float, gap: float
) -> None:
    """σ measured from the dynamics, not read from the code: with the target straight
    ahead only the repellor turns the heading, |ḣ(β)| = λ β exp(−β²/2σ²), so two headings
    at angles β₁, β₂ from the obstacle give σ² = (β₂² − β₁²) / (2 ln(|ḣ₁| β₂ / (|ḣ₂| β₁))).
    It must be Bicho/Iossifidis & Schöner's atan(tan(Δθ/2) + R/(R + d)), R the robot's
    (hand's) size, d the distance to the obstacle's surface — whatever the obstacle's
    radius — and λ = β₁ exp(−d/β₂)."""
    cfg = dataclasses.replace(CFG, delta_theta=delta_theta, hand_radius=hand_radius)
    x = np.array([0.1, -0.2, 0.3])
    u = random_unit(np.random.default_rng(1))
    centre = x + (obstacle_radius + gap) * u
    side = np.cross(u, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    rates = []
    betas = (0.2, 0.6)
    for b in betas:
        h = math.cos(b) * u + math.sin(b) * side
        rate = att.heading_rate(x, h, x + h, [Sphere(centre, obstacle_radius)], cfg)
        assert float(rate @ h) == pytest.approx(0.0, abs=1e-12)  # tangent to S²
        assert float(rate @ side) > 0.0  # turned away from the obstacle
        rates.append(float(np.linalg.norm(rate)))
    (b1, b2), (m1, m2) = betas, rates
    sigma = math.sqrt((b2 * b2 - b1 * b1) / (2.0 * math.log(m1 * b2 / (m2 * b1))))
    d = float(np.linalg.norm(centre - x)) - obstacle_radius
    expected = math.atan(math.tan(delta_theta / 2.0) + hand_radius / (hand_radius + d))
    assert sigma == pytest.approx(expected, rel=1e-9)
    lam = m1 / (b1 * math.exp(-(b1 * b1) / (2.0 * sigma * sigma)))
    assert lam == pytest.approx(cfg.beta1 * math.exp(-d / cfg.beta2), rel=1e-9)
