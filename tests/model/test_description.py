"""Robot files: the shipped ones match their sources, bad ones fail with clear errors."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import RobotDescriptionError, UnknownRobotError
from safetouch.model.description import load_description, parse_description


def _raw(name: str) -> dict[str, Any]:
    text = (resources.files("safetouch") / "robots" / f"{name}.toml").read_text()
    return tomllib.loads(text)


def test_cora_chain_is_the_papers() -> None:
    """§2.3.1: ω odd = z, ω even = y; q_i from l_k and l0; g_st(0) = (0, Σ l1..9, l0)."""
    d = safetouch.load_robot("cora").description
    lk = d.lengths
    z, y = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    assert d.prefix == ("trunk",)
    assert len(d.joints) == 8
    for i, j in enumerate(d.joints, start=1):
        along = sum(lk[f"l{k}"] for k in range(1, i))
        if i % 2:
            np.testing.assert_array_equal(j.axis, z)
            np.testing.assert_allclose(j.point, [0.0, along, 0.0], atol=1e-12)
        else:
            np.testing.assert_array_equal(j.axis, y)
            np.testing.assert_allclose(j.point, [0.0, along, lk["l0"]], atol=1e-12)
    tool = [0.0, sum(lk[f"l{k}"] for k in range(1, 10)), lk["l0"]]
    np.testing.assert_allclose(d.T_base_tool_ref[:3, 3], tool, atol=1e-12)
    np.testing.assert_array_equal(d.T_base_tool_ref[:3, :3], np.eye(3))
    # Paper eq. (6): the wrist pitch is limited to ±π/2.
    assert d.joints[6].upper == pytest.approx(np.pi / 2)


def test_cora9_is_cora_with_the_shoulder_elevation_as_second_prefix_joint() -> None:
    """§2.3.1: trunk, shoulder elevation γ, then cora's 7-DoF arm unchanged; γ > 0
    lifts the shoulder centre."""
    cora, cora9 = safetouch.load_robot("cora"), safetouch.load_robot("cora9")
    d8, d9 = cora.description, cora9.description
    assert d9.prefix == ("trunk", "shoulder_elevation")
    assert cora9.dof == 9 and [j.name for j in d9.joints[2:]] == list(d8.arm)
    for j8, j9 in zip(d8.joints[1:], d9.joints[2:], strict=True):
        np.testing.assert_array_equal(j8.axis, j9.axis)
        np.testing.assert_array_equal(j8.point, j9.point)
    np.testing.assert_array_equal(d9.joints[1].axis, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(d9.T_base_tool_ref, d8.T_base_tool_ref)
    q = np.zeros(9)
    np.testing.assert_allclose(cora9.fk(q), cora.fk(np.zeros(8)), atol=1e-12)
    q[1] = 0.3
    s0 = cora9.shoulder_centre(np.zeros(9))
    s1 = cora9.shoulder_centre(q)
    lever = s0[1] - d9.joints[1].point[1]
    assert s1[2] - s0[2] == pytest.approx(lever * np.sin(0.3), abs=1e-12)


def test_iiwa14_matches_the_data_sheet() -> None:
    d = safetouch.load_robot("iiwa14").description
    assert d.prefix == ()
    assert d.shoulder_ref[2] == pytest.approx(0.360)
    assert d.upper_arm_length == pytest.approx(0.420)
    assert d.forearm_length == pytest.approx(0.400)
    assert d.hand_length == pytest.approx(0.126)
    limits = np.degrees([j.upper for j in d.joints])
    np.testing.assert_allclose(limits, [170, 120, 170, 120, 170, 120, 175], atol=0.01)


def test_cuffs_lie_on_their_links(robot: safetouch.Robot) -> None:
    d = robot.description
    assert {c.link for c in d.cuffs} <= set(robot.link_names)
    for c in d.cuffs:
        assert abs(float(c.axis @ c.zero)) < 1e-12
        assert c.pad_count == c.pads_around * c.pads_along > 0


def test_load_by_path_and_unknown_name(tmp_path: Path) -> None:
    src = resources.files("safetouch") / "robots" / "cora.toml"
    p = tmp_path / "my_arm.toml"
    p.write_text(src.read_text())
    assert safetouch.load_robot(p).dof == 8
    assert safetouch.load_robot(str(p)).name == "cora"
    with pytest.raises(UnknownRobotError, match=r"unknown robot 'kuka'.*cora"):
        safetouch.load_robot("kuka")
    with pytest.raises(ValueError):  # also a ValueError
        safetouch.load_robot(tmp_path / "missing.toml")


def test_syntax_error_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text('name = "x"\n[[joints]\n')
    with pytest.raises(RobotDescriptionError, match=r"broken\.toml: invalid TOML"):
        load_description(p)


def _mutate(data: dict[str, Any], path: list[Any], value: Any) -> dict[str, Any]:
    import copy

    d = copy.deepcopy(data)
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


_DELETE = object()

BAD_CASES = [
    # (robot, path, value, expected field, expected problem)
    ("cora", ["joints", 2, "axis"], [0.0, 0.0, 1.2], r"joints\[2\]\.axis", "not a unit vector"),
    ("cora", ["joints", 0, "axis"], [0.0, 0.0], r"joints\[0\]\.axis", "expected 3 numbers"),
    ("cora", ["joints", 1, "lower"], "low", r"joints\[1\]\.lower", "expected a number"),
    ("cora", ["joints", 1, "upper"], -3.0, r"joints\[1\]\.upper", "must exceed lower"),
    ("cora", ["joints", 1, "velocity"], 0.0, r"joints\[1\]\.velocity", "must be positive"),
    ("cora", ["joints", 1, "velocity"], _DELETE, r"joints\[1\]\.velocity", "missing"),
    ("cora", ["joints", 3, "link", "mass"], -1.0, r"joints\[3\]\.link\.mass", "must be positive"),
    ("cora", ["joints", 3, "name"], "trunk", r"joints\[3\]\.name", "duplicate"),
    # Shoulder pitch moved off the arm line: the shoulder axes no longer intersect.
    (
        "cora",
        ["joints", 2, "point"],
        [0.05, 0.22, 0.0],
        "shoulder_roll, shoulder_pitch",
        "do not intersect",
    ),
    # Wrist pitch moved: the wrist is no longer spherical.
    ("cora", ["joints", 6, "point"], [0.02, 0.82, 0.0], "wrist_pitch", "wrist axes do not"),
    ("iiwa14", ["joints", 5, "axis"], [0.0, 0.0, 1.0], "A5, A6", "parallel"),
    ("cora", ["joints", 4, "point"], [0.03, 0.54, 0.0], "elbow", "misses the shoulder"),
    ("cora", ["arm", "srs"], ["shoulder_roll"], r"arm\.srs", "7 joints"),
    ("iiwa14", ["arm", "srs"], ["A1", "A2", "A3", "A4", "A5", "A7", "A6"], "arm", "chain order"),
    ("cora", ["arm", "prefix"], ["hip"], "arm", "unknown joint 'hip'"),
    (
        "cora",
        ["tool", "rotation"],
        [[1, 0, 0], [0, 2, 0], [0, 0, 1]],
        r"tool\.rotation",
        "not a rotation",
    ),
    ("cora", ["cuffs", 0, "link"], "tail", r"cuffs\[0\]\.link", "no link named 'tail'"),
    ("cora", ["cuffs", 0, "length"], 1.0, r"cuffs\[0\]\.length", "exceeds"),
    ("cora", ["cuffs", 1, "radius"], 0.01, r"cuffs\[1\]\.radius", "inside the link"),
    ("cora", ["cuffs", 1, "pads_around"], 0, r"cuffs\[1\]\.pads_around", ">= 1"),
    ("cora", ["cuffs", 1, "zero_direction"], [0.0, 1.0, 0.0], "zero_direction", "perpendicular"),
    ("cora", ["joints", 0, "point"], [0.0, float("nan"), 0.0], r"joints\[0\]\.point", "finite"),
    ("cora", ["surprise"], 1, "surprise", "unknown top-level field"),
    ("cora", ["cuffs", 0, "role"], "knee", r"cuffs\[0\]\.role", "expected one of"),
    ("iiwa14", ["cuffs", 1, "role"], 3, r"cuffs\[1\]\.role", "got 3"),
]


@pytest.mark.parametrize(("name", "path", "value", "field", "problem"), BAD_CASES)
def test_bad_descriptions_name_field_and_problem(
    name: str, path: list[Any], value: Any, field: str, problem: str
) -> None:
    data = _mutate(_raw(name), path, value)
    with pytest.raises(RobotDescriptionError, match=f"{name}.toml: .*{field}.*{problem}"):
        parse_description(data, f"{name}.toml")


def test_two_prefix_joints_are_supported() -> None:
    """The paper also mentions a shoulder elevation joint: a second prefix joint."""
    data = _raw("cora")
    elev = {
        "name": "shoulder_elevation",
        "axis": [1.0, 0.0, 0.0],
        "point": [0.0, 0.0, 0.55],
        "lower": -0.5,
        "upper": 0.5,
        "velocity": 1.0,
        "acceleration": 3.0,
        "link": {"name": "clavicle", "mass": 0.5, "capsules": []},
    }
    data["joints"].insert(1, elev)
    data["arm"]["prefix"] = ["trunk", "shoulder_elevation"]
    d = parse_description(data, "cora9.toml")
    assert d.n_prefix == 2 and d.dof == 9
    r = safetouch.Robot(d)
    q = np.zeros(9)
    q[1] = 0.3
    # Elevation about x through the shoulder line lifts the hand around (0, 0, 0.55).
    p = r.fk(q)[:3, 3]
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(p, [0.0, 1.02 * c, 0.55 + 1.02 * s], atol=1e-12)


@given(
    st.dictionaries(
        st.sampled_from(["name", "joints", "arm", "tool", "base"]),
        st.one_of(
            st.integers(),
            st.text(max_size=5),
            st.lists(st.integers()),
            st.dictionaries(st.text(max_size=3), st.integers()),
        ),
    )
)
def test_arbitrary_garbage_raises_only_description_errors(data: dict[str, Any]) -> None:
    with pytest.raises(RobotDescriptionError):
        parse_description(data, "fuzz.toml")


def test_shipped_cuffs_declare_their_roles() -> None:
    for name in ("cora", "cora9", "iiwa14"):
        roles = {c.name: c.role for c in safetouch.load_robot(name).description.cuffs}
        assert roles == {"upper_arm_cuff": "elbow", "forearm_cuff": "hand"}


def test_a_cuff_without_a_role_names_the_field() -> None:
    data = _raw("cora")
    del data["cuffs"][1]["role"]
    with pytest.raises(RobotDescriptionError, match=r"cora\.toml: cuffs\[1\]\.role: missing"):
        parse_description(data, "cora.toml")


def test_an_elbow_cuff_must_move_with_the_arm_angle() -> None:
    data = _raw("cora")
    hand_cuff = {
        "name": "hand_cuff",
        "role": "elbow",
        "link": "hand",
        "offset": 0.0,
        "length": 0.1,
        "radius": 0.05,
        "pads_around": 4,
        "pads_along": 1,
    }
    data["cuffs"].append(hand_cuff)
    with pytest.raises(RobotDescriptionError, match=r"cuffs\[2\]\.role: an elbow cuff sits on"):
        parse_description(data, "cora.toml")
    hand_cuff["role"] = "hand"  # a third cuff that guides the hand is fine
    d = parse_description(data, "cora.toml")
    assert [c.role for c in d.cuffs] == ["elbow", "hand", "hand"]
