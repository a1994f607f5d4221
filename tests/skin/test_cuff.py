"""Cuff geometry: pad (u, v) ↔ point and inward normal, layouts, base-frame contacts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import SkinError
from safetouch.skin.cuff import SkinLayout, contacts_at_configuration, pad_surface, surface_to_pad
from safetouch.skin.readings import PadArrays

ROBOTS = {name: safetouch.load_robot(name) for name in ("cora", "iiwa14")}
CUFFS = [(name, i) for name, r in ROBOTS.items() for i in range(len(r.description.cuffs))]


def cuff_of(key: tuple[str, int]):  # type: ignore[no-untyped-def]
    return ROBOTS[key[0]].description.cuffs[key[1]]


@given(
    key=st.sampled_from(CUFFS),
    pad=st.integers(0, 15),
    u=st.floats(0.01, 0.99),
    v=st.floats(0.01, 0.99),
)
def test_points_lie_on_the_cylinder_with_inward_unit_normals(key, pad, u, v) -> None:  # type: ignore[no-untyped-def]
    cuff = cuff_of(key)
    (p,), (n,) = pad_surface(cuff, [pad], [u], [v])
    rel = p - cuff.origin
    s = rel @ cuff.axis
    radial = rel - s * cuff.axis
    assert 0.0 <= s <= cuff.length + 1e-12
    assert np.linalg.norm(radial) == pytest.approx(cuff.radius, rel=1e-12)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    # inward: the normal points from the surface towards the axis
    np.testing.assert_allclose(n, -radial / cuff.radius, atol=1e-12)
    assert abs(n @ cuff.axis) < 1e-12


@given(
    key=st.sampled_from(CUFFS),
    pad=st.integers(0, 15),
    u=st.floats(0.001, 0.999),
    v=st.floats(0.001, 0.999),
)
def test_surface_to_pad_inverts_pad_surface(key, pad, u, v) -> None:  # type: ignore[no-untyped-def]
    cuff = cuff_of(key)
    p, _ = pad_surface(cuff, [pad], [u], [v])
    k, uu, vv = surface_to_pad(cuff, p * 1.0)
    assert int(k[0]) == pad
    assert uu[0] == pytest.approx(u, abs=1e-9)
    assert vv[0] == pytest.approx(v, abs=1e-9)


def test_pad_zero_starts_at_the_zero_direction() -> None:
    cuff = ROBOTS["cora"].description.cuffs[0]
    (p,), (n,) = pad_surface(cuff, [0], [0.0], [0.0])
    np.testing.assert_allclose(p, cuff.origin + cuff.radius * cuff.zero)
    np.testing.assert_allclose(n, -cuff.zero)
    # the second ring starts half-way along the cuff (2 rings)
    (p2,), _ = pad_surface(cuff, [cuff.pads_around], [0.0], [0.0])
    np.testing.assert_allclose(p2 - p, cuff.axis * cuff.length / 2)


def test_bad_pad_index_is_named() -> None:
    cuff = ROBOTS["cora"].description.cuffs[0]
    with pytest.raises(SkinError, match=r"upper_arm_cuff.*pad index"):
        pad_surface(cuff, [16], [0.5], [0.5])


def test_layout_numbers_pads_cuff_after_cuff_and_builds_contacts() -> None:
    robot = ROBOTS["cora"]
    layout = SkinLayout.from_cuffs(robot.description.cuffs)
    assert layout.pad_count == 32
    assert layout.board_pad("forearm_cuff", 3) == 19
    with pytest.raises(SkinError, match="not in the layout"):
        layout.board_pad("elbow_cuff", 0)
    p = layout.pad_count
    touched = np.zeros(p, dtype=bool)
    touched[[2, 19, 20]] = True
    fault = np.zeros(p, dtype=np.int64)
    fault[20] = 1  # a faulty pad never becomes a contact
    force = np.where(touched, 7.0, 0.0)
    readings = PadArrays(touched, np.full(p, 0.5), np.full(p, 0.25), force, fault, True)
    contacts = layout.contacts(readings, stamp=1.5)
    assert [(c.cuff, c.link, c.pad) for c in contacts] == [
        ("upper_arm_cuff", "upper_arm", 2),
        ("forearm_cuff", "forearm", 19),
    ]
    c = contacts[1]
    np.testing.assert_allclose(c.force_vector, 7.0 * c.normal)
    assert c.stamp == 1.5


def test_contacts_in_the_base_frame_follow_the_link() -> None:
    robot = ROBOTS["cora"]
    layout = SkinLayout.from_cuffs(robot.description.cuffs)
    p = layout.pad_count
    touched = np.zeros(p, dtype=bool)
    touched[5] = True
    readings = PadArrays(
        touched, np.full(p, 0.3), np.full(p, 0.6), touched * 3.0, np.zeros(p, np.int64), True
    )
    (contact,) = layout.contacts(readings, 0.0)
    rng = np.random.default_rng(2)
    q = robot.random_configuration(rng)
    (bc,) = contacts_at_configuration([contact], robot, q)
    T = robot.joint_frames(q)[robot.link_names.index("upper_arm")]
    np.testing.assert_allclose(bc.point, T[:3, :3] @ contact.point + T[:3, 3])
    np.testing.assert_allclose(np.linalg.norm(bc.force_vector), 3.0)
    # the base-frame contact point is on the cuff cylinder carried by the link
    axis_b = T[:3, :3] @ layout.cuffs[0].axis
    origin_b = T[:3, :3] @ layout.cuffs[0].origin + T[:3, 3]
    rel = bc.point - origin_b
    assert np.linalg.norm(rel - (rel @ axis_b) * axis_b) == pytest.approx(layout.cuffs[0].radius)


# -- the compiled geometry against the numpy code it replaced (tests/skin/reference_cuff.py)
@given(
    key=st.sampled_from(CUFFS),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 20),
    scale=st.sampled_from([0.5, 1.0, 1.02, 3.0]),
)
def test_surface_to_pad_equals_the_numpy_version(key, seed, n, scale) -> None:  # type: ignore[no-untyped-def]
    import reference_cuff as ref

    cuff = cuff_of(key)
    rng = np.random.default_rng(seed)
    pad = rng.integers(0, cuff.pad_count, n)
    pts, _ = ref.pad_surface(cuff, pad, rng.uniform(-0.1, 1.1, n), rng.uniform(-0.1, 1.1, n))
    # off the surface, beyond the ends, exactly on pad borders
    pts = cuff.origin + scale * (pts - cuff.origin) + rng.normal(0, 0.01, (n, 3))
    for p in (pts, *(pts[i] for i in range(min(n, 2)))):
        got, want = surface_to_pad(cuff, p), ref.surface_to_pad(cuff, p)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[2], want[2], rtol=0, atol=1e-12)
        assert got[0].dtype == np.int64 and got[1].shape == want[1].shape


@given(key=st.sampled_from(CUFFS), seed=st.integers(0, 2**32 - 1), n=st.integers(0, 20))
def test_pad_surface_equals_the_numpy_version(key, seed, n) -> None:  # type: ignore[no-untyped-def]
    import reference_cuff as ref

    cuff = cuff_of(key)
    rng = np.random.default_rng(seed)
    pad = rng.integers(0, cuff.pad_count, n)
    u, v = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    for args in ((pad, u, v), (pad, 0.5, v), (int(pad[0]) if n else 0, 0.25, 0.75)):
        got, want = pad_surface(cuff, *args), ref.pad_surface(cuff, *args)
        for a, b in zip(got, want, strict=True):
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


def test_nan_points_behave_like_numpy() -> None:
    import reference_cuff as ref

    cuff = ROBOTS["cora"].description.cuffs[1]
    p = np.array([[np.nan, 0.0, 0.1], [0.01, 0.03, 0.1]])
    with pytest.warns(RuntimeWarning, match="invalid value encountered in cast"):
        got = surface_to_pad(cuff, p)
    with pytest.warns(RuntimeWarning, match="invalid value encountered in cast"):
        want = ref.surface_to_pad(cuff, p)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(SkinError, match=r"expected points of shape \(N, 3\)"):
        surface_to_pad(cuff, np.zeros((2, 2)))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_contacts_equal_the_numpy_version(name: str) -> None:
    import reference_cuff as ref

    layout = SkinLayout.from_cuffs(ROBOTS[name].description.cuffs)
    p = layout.pad_count
    rng = np.random.default_rng(4)
    for trial in range(300):
        touched = rng.random(p) < [0.0, 0.02, 0.2, 1.0][trial % 4]
        fault = np.where(rng.random(p) < 0.1, rng.integers(1, 19, p), 0)
        r = PadArrays(
            touched, rng.uniform(0, 1, p), rng.uniform(0, 1, p), touched * 4.0, fault, True
        )
        got, want = layout.contacts(r, 0.5 * trial), ref.contacts(layout, r, 0.5 * trial)
        assert [(c.cuff, c.link, c.pad, c.force, c.stamp) for c in got] == [
            (c.cuff, c.link, c.pad, c.force, c.stamp) for c in want
        ]
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a.point, b.point, rtol=0, atol=1e-15)
            np.testing.assert_allclose(a.normal, b.normal, rtol=0, atol=1e-15)
    with pytest.raises(SkinError, match="readings for 3 pads"):
        layout.contacts(PadArrays(*(np.zeros(3),) * 5, True), 0.0)  # type: ignore[arg-type]
    for b in range(p):  # board_pad (cached lookups) inverts the layout
        ci, k = int(layout.cuff_of_pad[b]), int(layout.local_pad[b])
        assert layout.board_pad(ci, k) == layout.board_pad(layout.cuffs[ci].name, k) == b
    with pytest.raises(SkinError, match="no pad 99"):
        layout.board_pad(0, 99)
