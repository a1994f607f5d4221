"""Feasible arm-angle intervals against dense sampling of the closed-form IK (issue 3)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import reference_arm_angles as ra
import reference_srs as rs
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import safetouch
from safetouch.errors import NoFeasibleArmAngleError, SingularPoseError, UnreachableError
from safetouch.model import arm_angles as aa
from safetouch.model.geometry import segment_distance

FIXTURE = Path(__file__).parent.parent / "fixtures" / "cora_rotated.toml"
N_POSES = 500
N_ALPHA = 3600
EDGE = 1e-6  # ignore sampled α this close to an interval boundary


def _circle_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| around the circle (rad, in [0, π]): d = (a − b) mod 2π, then min(d, 2π − d)."""
    d = np.mod(a - b, 2 * math.pi)
    return np.minimum(d, 2 * math.pi - d)


def _near_edge(iv: np.ndarray, alpha: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    edges = iv.ravel() if extra is None else np.concatenate([iv.ravel(), extra])
    if len(edges) == 0:
        return np.zeros(alpha.shape, dtype=bool)
    return _circle_dist(alpha[:, None], edges[None, :]).min(axis=1) < EDGE


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0, 1)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def _obstacles(rng: np.random.Generator, robot: safetouch.Robot, q: np.ndarray) -> list:
    """A sphere near the elbow and a capsule near the forearm of a random arm angle."""
    _, e, w = robot.arm_points(q + rng.normal(0, 0.4, q.shape))
    c = e + rng.normal(0, 0.08, 3)
    m = 0.5 * (e + w) + rng.normal(0, 0.08, 3)
    d = rng.normal(size=3)
    d *= 0.1 / np.linalg.norm(d)
    return [
        safetouch.Sphere(c, rng.uniform(0.01, 0.06)),
        safetouch.Capsule(m - d, m + d, rng.uniform(0.01, 0.04)),
    ]


@pytest.mark.parametrize("name", ["cora", "cora9", "iiwa14", "rotated"])
def test_intervals_agree_with_dense_sampling(name: str) -> None:
    robot = safetouch.load_robot(FIXTURE if name == "rotated" else name)
    rng = np.random.default_rng({"cora": 1, "cora9": 4, "iiwa14": 2, "rotated": 3}[name])
    # 250 poses (cora9 and the rotated base: cora's arm, 100): every branch drawn ~15
    # times, obstacles on 84 poses (checked below); that the kernel equals the numpy
    # reference to 1e-9 rad is test_compiled_intervals_equal_the_numpy_reference's, on 400
    n_poses = 250 if name not in ("rotated", "cora9") else 100
    branches: dict[int | None, int] = {}
    alpha = np.linspace(-math.pi, math.pi, N_ALPHA, endpoint=False) + 1e-4
    alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
    margin = 0.02
    p = robot.n_prefix
    checked = inside_total = 0
    for k, q in enumerate(robot.random_configuration(rng, n_poses)):
        T = robot.fk(q)
        branch = None if k % 2 == 0 else int(rng.integers(8))
        obstacles = _obstacles(rng, robot, q) if k % 3 == 0 else []
        iv = robot.feasible_arm_angles(
            T, prefix=q[:p], branch=branch, obstacles=obstacles, margin=margin
        )
        assert np.all(np.diff(iv.ravel()) >= 0.0), "sorted and disjoint"
        # The oracle: the closed-form IK at every sampled α, and the distance of the
        # sampled arm (shoulder–elbow, elbow–wrist) to each obstacle.
        sol = robot.ik_batch(np.broadcast_to(T, (N_ALPHA, 4, 4)), alpha, q[:p])
        ok = sol.within_limits if branch is None else sol.within_limits[:, [branch]]
        good = ok.any(axis=1)
        if obstacles:
            bq = sol.q[:, 0]
            pts = robot.arm_points(bq)
            s, e, w = pts[:, 0], pts[:, 1], pts[:, 2]
            sph, cap = obstacles
            d_s = np.minimum(_point_segment(sph.center, s, e), _point_segment(sph.center, e, w))
            good &= d_s - sph.radius >= margin
            a = np.broadcast_to(cap.a, s.shape)
            b = np.broadcast_to(cap.b, s.shape)
            d_c = np.minimum(segment_distance(s, e, a, b), segment_distance(e, w, a, b))
            good &= d_c - cap.radius >= margin
        inside = aa.contains(iv, alpha)
        skip = _near_edge(iv, alpha)
        bad = (inside != good) & ~skip
        assert not bad.any(), (
            f"pose {k}: {bad.sum()} sampled α disagree, first at {alpha[bad][0]:.6f}; "
            f"intervals {iv.tolist()}, branch {branch}"
        )
        checked += 1
        inside_total += int(inside.sum())
        branches[branch] = branches.get(branch, 0) + 1
    assert checked == n_poses
    assert set(branches) == {None, *range(8)}, branches  # every branch, and all of them
    # Not vacuous: some α feasible and some not, overall.
    assert 0 < inside_total < checked * N_ALPHA


def test_segment_distance_against_brute_force() -> None:
    rng = np.random.default_rng(4)
    P = rng.normal(size=(300, 4, 3))
    P[::7, 1] = P[::7, 0]  # degenerate segments too
    P[::11, 3] = P[::11, 2] + 1e-3 * (P[::11, 1] - P[::11, 0])  # near-parallel
    d = segment_distance(P[:, 0], P[:, 1], P[:, 2], P[:, 3])
    t = np.linspace(0.0, 1.0, 401)
    a = P[:, 0, None] + t[None, :, None] * (P[:, 1] - P[:, 0])[:, None]
    brute = np.array([_point_segment(a[i], P[i, 2], P[i, 3]).min() for i in range(len(P))])
    assert np.all(d <= brute + 1e-12)
    assert np.all(brute - d < 1e-4)


_COORD = st.floats(-1.0, 1.0, allow_nan=False, width=64)


@given(arrays(np.float64, (4, 3), elements=_COORD), st.sampled_from(["p", "q", "both", "none"]))
@example(np.array([[0.0, 1, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1]]), "q")  # once gave 1.0, not 0
def test_segment_distance_matches_dense_sampling(P: np.ndarray, point: str) -> None:
    """Either segment may be a point: the distance, numpy and kernel twin alike, is the
    minimum over a dense sampling of p0–p1 of the exact point-to-segment distance to
    q0–q1 (a point q0 = q1 once gave 0.1449 m for a true 0.1415 m)."""
    from safetouch.model.arc_kernels import _seg_dist

    if point in ("p", "both"):
        P[1] = P[0]
    if point in ("q", "both"):
        P[3] = P[2]
    d = float(segment_distance(P[0], P[1], P[2], P[3]))
    t = np.linspace(0.0, 1.0, 2001)
    brute = float(_point_segment(P[0] + t[:, None] * (P[1] - P[0]), P[2], P[3]).min())
    step = float(np.linalg.norm(P[1] - P[0])) / 2000
    assert d <= brute + 1e-12
    assert brute - d <= step + 1e-12
    assert _seg_dist(*P.ravel()) == pytest.approx(d, abs=1e-12)


@given(
    arrays(
        np.float64,
        st.integers(0, 80),
        elements=st.one_of(
            st.floats(allow_nan=True, allow_infinity=True),
            st.sampled_from([0.0, -0.0, math.pi, -math.pi, math.nan]),
        ),
    ),
    st.integers(0, 5),
)
def test_candidate_sort_orders_as_np_sort(x: np.ndarray, cut: int) -> None:
    """The arc kernel's hand-written sort of its candidate angles equals ``np.sort`` of
    the first n values, NaNs last, duplicates and ±inf included (compared bit-blind
    only for ±0.0, which compare equal and which ``np.sort`` leaves in no set order)."""
    from safetouch.model.arc_kernels import _sorted

    n = max(0, len(x) - cut)
    got, want = _sorted(x, n), np.sort(x[:n])
    assert got.shape == (n,)
    np.testing.assert_array_equal(got, want)  # NaN equals NaN here, and at the same places


@pytest.mark.parametrize("name", ["cora", "cora9", "iiwa14"])
def test_wrist_rule_sector_is_the_wrist_joint_interval(name: str) -> None:
    """Eqs. (6)–(13): the forbidden sector κ ± δ equals the arm angles where the wrist
    pitch joint leaves its limits. The paper's planar form is exact at the paper's
    limit π/2 (CORA); for iiwa14's ±120° only the exact cone form agrees."""
    robot = safetouch.load_robot(name)
    arm = robot.srs
    rng = np.random.default_rng(9)
    p = robot.n_prefix
    paper_err = 0.0
    for q in robot.random_configuration(rng, N_POSES):
        T = robot.fk(q)
        pre = q[None, :p]
        circ = rs.circle(arm, T[None], pre)
        K, th4 = rs.coefficients(arm, circ)
        joint = ra.feasible(arm, circ, K, th4, q[:p], joints=[5], wrist_rule=False)
        kap, dl = ra.wrist_rule_sector(arm, circ, 0)
        rule = aa.complement(aa.sector(kap, dl))
        a = np.linspace(-math.pi, math.pi, N_ALPHA, endpoint=False)
        skip = _near_edge(joint, a, aa.sector(kap, dl).ravel())
        assert np.array_equal(aa.contains(joint, a)[~skip], aa.contains(rule, a)[~skip])
        if len(joint) and len(rule):
            assert np.allclose(joint, rule, atol=1e-9) or aa.measure(joint) == pytest.approx(
                aa.measure(rule), abs=1e-9
            )
        kp, dp = ra.wrist_rule_sector_paper(arm, circ, 0)
        if dl > 0 or dp > 0:
            paper_err = max(paper_err, abs(dp - dl) + (abs(kp - kap) if dl > 0 else 0.0))
    if name in ("cora", "cora9"):
        assert paper_err < 1e-9
    else:
        assert paper_err > 1e-3  # the planar construction is not exact off π/2


def _in_plane_wrist_angle(circ: rs.Circle, qh: np.ndarray, alpha: float) -> float:
    """Hand–forearm pitch (rad) with the elbow at arm angle α, by plain vector geometry:
    elbow e = centre + r(cos α n0 + sin α b0), forearm (w − e), hand direction qh."""
    e = circ.centre[0] + circ.r[0] * (math.cos(alpha) * circ.n0[0] + math.sin(alpha) * circ.b0[0])
    f = circ.w[0] - e
    return math.acos(max(-1.0, min(1.0, float(f @ qh) / float(np.linalg.norm(f)))))


@pytest.mark.parametrize("mu", [0.7, 1.2, 2.0, 2.5])
def test_paper_wrist_rule_off_right_angle(mu: float) -> None:
    """Eqs. (9)–(13) at μ ≠ π/2, where μ and θ_lim = π − μ (eq. 6) differ. With the elbow
    in the plane of the hand vector (α = κ) the paper's planar construction is exact: α = κ
    is forbidden (δ > 0) iff the hand–forearm pitch there exceeds π − μ. A rule that used μ
    where eq. (6) has π − μ fails here (checked below); at μ = π/2 it would not."""
    robot = safetouch.load_robot("cora")
    arm = robot.srs
    lim = math.pi - mu
    rng = np.random.default_rng(16)
    p = robot.n_prefix
    n_checked = n_swapped_wrong = 0
    for q in robot.random_configuration(rng, 400):
        circ = rs.circle(arm, robot.fk(q)[None], q[None, :p])
        qh = ra.hand_direction(arm, circ, 0)
        phi = math.acos(max(-1.0, min(1.0, float(qh @ circ.u[0]))))
        c = float(circ.d[0] - circ.h[0])
        # the construction's domain (fig. 5): wrist beyond the circle's plane, |ψ| < π/2
        # (eq. 12), and hand and forearm inclinations summing to less than π
        if c <= 1e-3 or circ.r[0] < 1e-3 or abs(lim - phi) > math.pi / 2 - 0.05:
            continue
        if phi + math.atan2(float(circ.r[0]), c) > math.pi - 0.05:
            continue
        kap, dl = ra.wrist_rule_sector_paper(arm, circ, 0, mu_min=mu)
        pitch = _in_plane_wrist_angle(circ, qh, kap)
        if abs(pitch - lim) < 1e-6:
            continue
        n_checked += 1
        assert (dl > 0.0) == (pitch > lim), (pitch, lim, dl)
        _, dl_swapped = ra.wrist_rule_sector_paper(arm, circ, 0, mu_min=lim)
        n_swapped_wrong += (dl_swapped > 0.0) != (pitch > lim)
    assert n_checked > 100
    assert n_swapped_wrong > 10


def test_interval_helpers_wrap_around() -> None:
    s = aa.sector(math.pi - 0.1, 0.3)  # crosses ±π
    assert s.shape == (2, 2)
    assert aa.measure(s) == pytest.approx(0.6)
    assert aa.contains(s, [math.pi, -math.pi, math.pi - 0.45, -math.pi + 0.19]).tolist() == [
        True,
        True,
        False,
        True,
    ]
    c = aa.complement(s)
    assert aa.measure(c) == pytest.approx(2 * math.pi - 0.6)
    assert aa.measure(aa.intersect(s, c)) == pytest.approx(0.0, abs=1e-12)
    assert aa.normalize(np.array([[0.0, 1.0], [0.5, 2.0], [-1.0, -0.5]])).tolist() == [
        [-1.0, -0.5],
        [0.0, 2.0],
    ]
    assert aa.measure(aa.sector(0.0, 4.0)) == pytest.approx(2 * math.pi)
    assert len(aa.sector(1.0, 0.0)) == 0


def test_sinusoid_roots_match_shimizus_tan_half_angle_quadratic() -> None:
    rng = np.random.default_rng(6)
    P, Q, R = rng.normal(size=(3, 2000))
    roots = ra.sinusoid_roots(P, Q, R)
    n = 0
    for p_, q_, r_ in zip(P, Q, R, strict=True):
        # x = tan(α/2): (R − Q) x² + 2P x + (R + Q) = 0
        xs = np.roots([r_ - q_, 2 * p_, r_ + q_])
        xs = xs[np.isreal(xs)].real
        n += len(xs)
        for x in xs:
            a = 2 * math.atan(x)
            assert p_ * math.sin(a) + q_ * math.cos(a) + r_ == pytest.approx(0.0, abs=1e-9)
            assert _circle_dist(roots, np.array(a)).min() < 1e-7
    assert len(roots) == n


def test_sphere_sector_closed_form_matches_sampling() -> None:
    robot = safetouch.load_robot("iiwa14")
    rng = np.random.default_rng(8)
    alpha = np.linspace(-math.pi, math.pi, 7200, endpoint=False)
    for q in robot.random_configuration(rng, 200):
        T = robot.fk(q)
        circ = robot.redundancy_circle(T)
        c = robot.arm_points(q)[1] + rng.normal(0, 0.15, 3)
        rad = rng.uniform(0.0, 0.15)
        kap, dl = ra.sphere_sector(circ, 0, c, rad, robot.srs.l_u, robot.srs.l_f)
        e = circ.elbow(alpha[None])[0]
        s, w = circ.s[0], circ.w[0]
        d = np.minimum(_point_segment(c, s, e), _point_segment(c, e, w))
        blocked = d < rad
        iv = aa.sector(kap, dl)
        skip = _near_edge(iv, alpha)
        assert np.array_equal(aa.contains(iv, alpha)[~skip], blocked[~skip])


def test_no_feasible_arm_angle_raises_when_required() -> None:
    robot = safetouch.load_robot("cora")
    q = np.array([0.2, 0.3, 0.6, -0.4, 1.2, 0.3, 0.5, 0.1])
    T = robot.fk(q)
    shoulder = robot.arm_points(q)[0]
    blocker = [safetouch.Sphere(shoulder, 0.05)]  # engulfs the shoulder: nothing is clear
    assert len(robot.feasible_arm_angles(T, prefix=q[:1], obstacles=blocker)) == 0
    with pytest.raises(NoFeasibleArmAngleError):
        robot.feasible_arm_angles(T, prefix=q[:1], obstacles=blocker, require=True)
    with pytest.raises(ValueError, match="margin"):
        robot.feasible_arm_angles(T, prefix=q[:1], margin=-1.0)
    with pytest.raises(ValueError, match="branch"):
        robot.feasible_arm_angles(T, prefix=q[:1], branch=9)
    # Without constraints: the whole circle.
    free = robot.feasible_arm_angles(T, prefix=q[:1], joint_limits=False, wrist_rule=False)
    assert aa.measure(free) == pytest.approx(2 * math.pi)


@pytest.mark.parametrize("name", ["cora", "cora9", "iiwa14", "rotated"])
def test_compiled_intervals_equal_the_numpy_reference(name: str) -> None:
    """Robot.feasible_arm_angles (numba kernel) against arm_angles.feasible (numpy), on
    random poses, branches, spheres and capsules: the same intervals to 1e-9 rad."""
    robot = safetouch.load_robot(FIXTURE if name == "rotated" else name)
    rng = np.random.default_rng(31)
    p = robot.n_prefix
    for k, q in enumerate(robot.random_configuration(rng, 400)):
        T = robot.fk(q)
        branch = None if k % 2 == 0 else int(rng.integers(8))
        obstacles = _obstacles(rng, robot, q) if k % 2 == 1 else []
        if k % 4 == 3:
            obstacles = obstacles[:1]
        kw = dict(branch=branch, obstacles=obstacles, margin=0.02 if k % 3 else 0.0)
        kw["joint_limits"] = k % 7 != 0
        kw["wrist_rule"] = k % 5 != 0
        pre = q[:p] if k % 6 else None
        try:
            ref = ra.feasible_reference(robot, T, pre, **kw)  # type: ignore[arg-type]
        except (UnreachableError, SingularPoseError) as e:  # the trunk rule's prefix
            with pytest.raises(type(e)):
                robot.feasible_arm_angles(T, prefix=pre, **kw)  # type: ignore[arg-type]
            continue
        fast = robot.feasible_arm_angles(T, prefix=pre, **kw)  # type: ignore[arg-type]
        assert fast.shape == ref.shape, (k, fast.tolist(), ref.tolist())
        assert np.abs(fast - ref).max(initial=0.0) < 1e-9
