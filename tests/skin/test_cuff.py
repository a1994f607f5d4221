"""Cuff geometry: pad (u, v) ↔ point and inward normal, layouts, base-frame contacts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import SkinError
from safetouch.skin.cuff import SkinLayout, contacts_at_configuration, pad_surface, surface_to_pad
from safetouch.skin.touch import PadArrays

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
