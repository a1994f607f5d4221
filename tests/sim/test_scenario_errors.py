"""Every mistake in a scenario file is one ScenarioError naming the file, the field and the
problem — from the loader and from ``safetouch run`` (one stderr line, no traceback).

Loading only: nothing here simulates.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safetouch.cli import main
from safetouch.errors import ScenarioError
from safetouch.model.robot import load_robot
from safetouch.sim import scenario as scenario_module
from safetouch.sim.metrics import CHECK_METRICS, compute_metrics
from safetouch.sim.recording import Recording
from safetouch.sim.scenario import load_scenario, parse_scenario

START = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]

#: A valid scenario using every section (fig8's set-up).
BASE: dict[str, Any] = {
    "name": "mine",
    "robot": "cora",
    "duration": 3.0,
    "start": START,
    "target": [-0.25, 0.494, 0.164],
    "target_time": 1.0,
    "obstacles": [{"name": "box", "kind": "sphere", "a": [0.066, 0.487, 0.383], "radius": 0.045}],
    "human": {
        "cuff": "upper_arm_cuff",
        "direction": [-0.6, 0.4, 0.65],
        "force": 12.0,
        "approach": 0.4,
        "press_start": 0.5,
        "hold": 1.0,
    },
    "checks": {"target_reached": True, "ee_deviation_max_m": {"max": 0.005}},
    "config": {"attractor": {"accel_max": 0.5}},
}


def toml_value(v: Any) -> str:
    """TOML text of a value (tables inline, strings and keys JSON-quoted)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    assert isinstance(v, dict)
    return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + " }"


def to_toml(d: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in d.items())


def put(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A patch setting ``a.b.0.c`` (list indices as numbers) of the scenario to ``value``."""

    def patch(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = d
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return patch


def drop(path: str) -> Callable[[dict[str, Any]], None]:
    def patch(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = d
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node[p]
        del node[last]

    return patch


def _moving(d: dict[str, Any]) -> None:
    d["human"] = {"moving": True, "direction": [0.0, -1.0, 0.0], "start": [0.0, 0.8, 0.3]}


# (id, patch, regex the message must match after "FILE: ")
CASES: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    (
        "start-length",
        put("start", START[:7]),
        r"start: 7 values, the robot cora has 8 joints \(trunk, ",
    ),
    (
        "start-empty",
        put("start", []),
        r"start: expected at least one number \(joint angles in rad\), got 0",
    ),
    (
        "start-limits",
        put("start.1", 5.0),
        r"start\[1\]: joint shoulder_roll: 5 rad is outside its limits "
        r"\[-?\d[\d.]*, \d[\d.]*\] rad",
    ),
    (
        "start-string",
        put("start.2", "0.7"),
        r"start\[2\]: expected a number, got '0.7' \(a string\)",
    ),
    (
        "target-length",
        put("target", [0.1, 0.2]),
        r"target: expected 3 numbers \(x, y, z in m\), got 2",
    ),
    ("target-pose", put("target", [[1.0, 0, 0, 0]] * 4), r"target: expected 3 numbers .*got 4"),
    ("obstacle-centre", put("obstacles.0.a", [0.1, 0.2]), r"obstacles\[0\]\.a: expected 3 numbers"),
    (
        "capsule-no-b",
        put("obstacles.0.kind", "capsule"),
        r"obstacles\[0\]\.b: expected a list of 3 numbers",
    ),
    ("sphere-with-b", put("obstacles.0.b", [0.0, 0.0, 0.0]), r"obstacles\[0\]\.b: only a capsule"),
    (
        "obstacle-kind",
        put("obstacles.0.kind", "cube"),
        r"obstacles\[0\]\.kind: 'sphere' or 'capsule', got 'cube'",
    ),
    (
        "obstacle-radius",
        put("obstacles.0.radius", 0.0),
        r"obstacles\[0\]\.radius: 0\.0 is outside \[0\.001, 1\] m",
    ),
    (
        "obstacle-known",
        put("obstacles.0.known", "false"),
        r"obstacles\[0\]\.known: expected true or false, got 'false' \(a string\)",
    ),
    (
        "obstacle-key",
        put("obstacles.0.centre", [0, 0, 0]),
        r"obstacles\[0\]\.centre: unknown field \(allowed: name, kind, a, b, radius, known\)",
    ),
    (
        "obstacle-twice",
        lambda d: d["obstacles"].append({**d["obstacles"][0], "a": [0.5, 0.5, 0.5]}),
        r"obstacles\[1\]\.name: 'box' names another obstacle too",
    ),
    (
        "obstacles-table",
        put("obstacles", {"a": [0, 0, 0]}),
        r"obstacles: expected an array of tables \[\[obstacles\]\]",
    ),
    (
        "obstacle-overlap",
        put("obstacles.0", {"name": "post", "a": [0.0, 0.0, -0.07], "radius": 0.01}),
        r"obstacles\[0\]: 'post' overlaps the link base at the start by 0\.13 m",
    ),
    (
        "direction-length",
        put("human.direction", [1.0, 0.0]),
        r"human\.direction: expected 3 numbers",
    ),
    (
        "direction-zero",
        put("human.direction", [0.0, 0.0, 0.0]),
        r"human\.direction: \[0\.0, 0\.0, 0\.0\] is a zero vector",
    ),
    (
        "cuff-unknown",
        put("human.cuff", "elbow_cuff"),
        r"human\.cuff: no cuff named 'elbow_cuff' on cora.*\(cuffs: upper_arm_cuff, forearm_cuff\)",
    ),
    (
        "cuff-close",
        put("human.cuff", "forearm"),
        r"human\.cuff: no cuff named 'forearm' on cora, did you mean 'forearm_cuff'\?",
    ),
    ("cuff-missing", drop("human.cuff"), r"human\.cuff: missing: expected a non-empty string"),
    (
        "force-zero",
        put("human.force", 0.0),
        r"human\.force: 0\.0 is outside \(0, 300\] N: must be positive",
    ),
    ("ramp-negative", put("human.ramp", -0.1), r"human\.ramp: -0\.1 is outside \[0, 10\] s"),
    (
        "human-key",
        put("human.pressure", 3),
        r"human\.pressure: unknown field.* \(allowed: cuff, direction,",
    ),
    (
        "human-start",
        put("human.start", [0.0, 0.0, 0.0]),
        r"human\.start: only for a hand moving into the arm \(moving = true\)",
    ),
    ("human-follow", put("human.follow", 1), r"human\.follow: expected true or false, got 1"),
    (
        "human-table",
        put("human", "left"),
        r"human: expected a table \[human\], got 'left' \(a string\)",
    ),
    (
        "press-late",
        put("human.press_start", 3.0),
        r"human\.press_start: 3 s is not before the end of the run \(3 s\)",
    ),
    (
        "press-early",
        put("human.approach", 0.8),
        r"human\.press_start: 0\.5 s is before the hand is in place \(approach 0\.8 s\)",
    ),
    ("moving-speed", _moving, r"human\.speed: missing: expected a number \(m/s\)"),
    ("duration-zero", put("duration", 0.0), r"duration: 0\.0 is outside \[0\.01, 600\] s"),
    ("duration-missing", drop("duration"), r"duration: missing: expected a number \(s\)"),
    (
        "duration-string",
        put("duration", "3 s"),
        r"duration: expected a number \(s\), got '3 s' \(a string\)",
    ),
    ("duration-nan", put("duration", math.nan), r"duration: expected a finite number, got nan"),
    ("rate-zero", put("control_rate", 0.0), r"control_rate: 0\.0 is outside \[10, 10000\] Hz"),
    (
        "rate-odd",
        put("control_rate", 300.0),
        r"control_rate: 300 Hz: the control period 0\.00333333 s is not a whole number of "
        "physics steps",
    ),
    (
        "physics-dt",
        put("physics_dt", -0.001),
        r"physics_dt: -0\.001 is outside \[0\.0001, 0\.001\] s",
    ),
    (
        "target-time",
        put("target_time", 3.0),
        r"target_time: 3 s is not before the end of the run \(3 s\)",
    ),
    ("target-time-alone", drop("target"), r"target_time: given, but there is no target"),
    (
        "unknown-field",
        put("durration", 3.0),
        r"durration: unknown field, did you mean 'duration'\? \(allowed: name, description, robot,",
    ),
    ("name-missing", drop("name"), r"name: missing: expected a non-empty string"),
    ("name-path", put("name", "../x"), r"name: '\.\./x': a plain name"),
    (
        "robot-unknown",
        put("robot", "cora2"),
        r"robot: unknown robot 'cora2': not one of \[.*'cora9'.*'iiwa14'.*\]",
    ),
    ("robot-type", put("robot", 7), r"robot: expected a string, got 7 \(an integer\)"),
    (
        "checks-metric",
        put("checks.target_reach", True),
        r"checks\.target_reach: unknown metric, did you mean 'target_reached'\? \(checkable: ",
    ),
    (
        "checks-clearance",
        put("checks.clearance_bx_m", {"min": 0.0}),
        r"checks\.clearance_bx_m: unknown metric, did you mean 'clearance_box_m'\?",
    ),
    (
        "checks-bounds",
        put("checks.ee_deviation_max_m", {"min": 1.0, "max": 0.5}),
        r"checks\.ee_deviation_max_m: min 1 is above max 0\.5",
    ),
    (
        "checks-rule",
        put("checks.safety_stop", "yes"),
        r"checks\.safety_stop: expected true, false or \{ min = …, max = … \}, got 'yes'",
    ),
    (
        "checks-bound-key",
        put("checks.ee_deviation_max_m", {"maximum": 1.0}),
        r"checks\.ee_deviation_max_m\.maximum: unknown bound.* \(allowed: min, max\)",
    ),
    (
        "config-section",
        put("config.atractor", {"accel_max": 0.5}),
        r"config\.atractor: unknown section, did you mean 'attractor'\? "
        r"\(allowed: cycle, attractor, elbow, guiding, safety, collision, pfl, trunk, shoulder, "
        r"regions\)",
    ),
    (
        "config-key",
        put("config.attractor.acel_max", 0.5),
        r"config\.attractor\.acel_max: unknown field, did you mean 'accel_max'\?",
    ),
    (
        "config-range",
        put("config.attractor.accel_max", 50.0),
        r"config\.attractor\.accel_max: 50\.0 m/s² is outside \[0\.01, 20\.0\] m/s²",
    ),
    (
        "config-type",
        put("config.elbow.deadband", "1"),
        r"config\.elbow\.deadband: expected a finite number, got '1'",
    ),
    (
        "config-table",
        put("config.elbow", 3),
        r"config\.elbow: expected a table \[config\.elbow\], got 3",
    ),
    (
        "config-rate",
        put("config.cycle.rate_hz", 100.0),
        r"config\.cycle\.rate_hz: the scenario's control_rate sets it",
    ),
    (
        "config-region-cuff",
        put("config.regions.elbow_cuff", {"stop_force": 20.0}),
        r"config\.regions\.elbow_cuff: unknown cuff of cora.* "
        r"\(allowed: upper_arm_cuff, forearm_cuff\)",
    ),
    (
        "config-region-iso",
        put("config.regions.forearm_cuff", {"stop_force": 100.0}),
        r"config\.regions\.forearm_cuff\.stop_force: 100\.0 N is not well below the ISO/TS "
        "15066 limit",
    ),
    (
        "config-time-scale",
        put("config.attractor.lambda_target", 150.0),
        r"config\.attractor\.lambda_target: 150 1/s is too fast for the 500 Hz cycle",
    ),
    (
        "config-stop-time",
        put("config.safety.stop_time", 0.05),
        r"config\.safety\.stop_time: 0\.05 s is shorter than the [\d.]+ s cora needs to stop",
    ),
    (
        "target-far",
        put("target", [0.0, 0.0, 3.0]),
        r"target: \[0\.0, 0\.0, 3\.0\] is out of reach by [\d.]+ m \(the wrist centre must lie",
    ),
    (
        # found by test_garbage_fields_are_scenario_errors: the obstacle distance of such a
        # target overflowed (a RuntimeWarning, not a ScenarioError)
        "target-absurd",
        put("target.1", 1.3407807929942597e154),
        r"target\[1\]: 1\.34078e\+154 is outside ±1000 \(x, y, z in m\)",
    ),
    (
        "target-in-obstacle",
        put("target", [0.066, 0.487, 0.383]),
        r"target: \[0\.066, 0\.487, 0\.383\] lies inside the obstacle 'box' \(by 0\.045 m\)",
    ),
]


def scenario_with(patch: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    d = copy.deepcopy(BASE)
    patch(d)
    return d


def test_base_scenario_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(to_toml(BASE))
    sc = load_scenario(path)
    assert sc.source == str(path) and sc.obstacles[0].name == "box"
    assert sc.config == {"attractor": {"accel_max": 0.5}}


@pytest.mark.parametrize(("patch", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_mistake_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], patch: Callable[..., None], message: str
) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(to_toml(scenario_with(patch)), encoding="utf-8")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    text = str(err.value)
    assert text.startswith(f"{path}: "), text
    assert re.search(message, text.removeprefix(f"{path}: ")), text
    assert err.value.source == str(path) and text.removeprefix(f"{path}: ").startswith(
        err.value.field
    )
    # the same through the command line: non-zero, one line on stderr, no traceback
    assert main(["run", str(path), "--no-render", "--out", str(tmp_path / "out")]) != 0
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert lines == [f"safetouch: error: {text}"], out.err
    assert "Traceback" not in out.out + out.err
    assert not (tmp_path / "out").exists()


def test_the_shipped_scenarios_load() -> None:
    from safetouch.sim.scenario import available_scenarios

    for name in available_scenarios():
        sc = load_scenario(name)
        assert sc.source == f"{name}.toml" and len(sc.start) == load_robot(sc.robot).dof


def test_unreachable_target_says_by_how_much(tmp_path: Path) -> None:
    """Straight above the trunk axis, so the trunk's rotation does not change the
    shoulder's distance: the wrist is within the hand's length of the target."""
    robot = load_robot("cora")
    target = np.array([0.0, 0.0, 3.0])
    with pytest.raises(ScenarioError, match="out of reach by") as err:
        parse_scenario(scenario_with(put("target", target.tolist())), "far.toml")
    by = float(re.search(r"out of reach by ([\d.]+) m", str(err.value)).group(1))  # type: ignore[union-attr]
    d = robot.description
    gap = float(np.linalg.norm(target - robot.shoulder_centre(START))) - (
        d.upper_arm_length + d.forearm_length
    )
    assert gap - d.hand_length - 1e-3 <= by <= gap + d.hand_length + 1e-3
    # a target just inside the reach loads
    near = robot.fk(START)[:3, 3] + np.array([0.0, 0.0, 0.05])
    parse_scenario(scenario_with(put("target", near.tolist())), "near.toml")


def test_push_along_the_cuff_axis(tmp_path: Path) -> None:
    robot = load_robot("cora")
    cuff = next(c for c in robot.description.cuffs if c.name == "upper_arm_cuff")
    T = robot.joint_frames(START)[robot.link_names.index(cuff.link)]
    axis = (T[:3, :3] @ cuff.axis).tolist()
    with pytest.raises(
        ScenarioError, match=r"human\.direction: .* runs along the axis of upper_arm_cuff"
    ):
        parse_scenario(scenario_with(put("human.direction", axis)), "mine.toml")


def test_obstacle_touching_is_not_overlapping() -> None:
    """An obstacle just clear of the base capsule loads; just into it does not."""
    for z, ok in ((-0.12 - 0.12 - 0.0101, True), (-0.12 - 0.12 - 0.0099, False)):
        d = scenario_with(put("obstacles.0", {"name": "post", "a": [0.0, 0.0, z], "radius": 0.01}))
        if ok:
            parse_scenario(d, "mine.toml")
        else:
            with pytest.raises(
                ScenarioError, match=r"overlaps the link base at the start by 0\.0001 m"
            ):
                parse_scenario(d, "mine.toml")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (
            b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
            r"not UTF-8 text \(byte 0x89 on line 1\): not a scenario TOML",
        ),
        (b'name = "x"\nduration = 1.0\n\xff\xfe', r"not UTF-8 text \(byte 0xff on line 3\)"),
        (b'name = "x"\nstart = [0.0,\n', r"invalid TOML: .*\(at (line 3|end of document)"),
        (b'name = "x"\nduration = = 2\n', r"invalid TOML: .*\(at line 2, column 12\)"),
        (b"", r"name: missing"),
    ],
    ids=["binary", "latin1", "unclosed", "syntax", "empty"],
)
def test_unreadable_files(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ")


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario '.*nope\.toml': not one of fig6, "):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match=r": is a folder, not a scenario file"):
        load_scenario(tmp_path)


def test_a_utf8_bom_is_fine(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + to_toml(BASE).encode())
    assert load_scenario(path).name == "mine"


def test_check_metrics_are_the_metrics() -> None:
    """CHECK_METRICS is every number or bool compute_metrics writes (checked on a made-up
    recording of a hand-guiding scenario with an unseen obstacle, so all keys appear)."""
    sc = parse_scenario(
        scenario_with(
            lambda d: (
                d.pop("target"),
                d.pop("target_time"),
                d.pop("checks"),
                d["obstacles"][0].update(known=False),
            )
        ),
        "mine.toml",
    )
    T, n = 5, 8
    rec = Recording(
        scenario="mine",
        dt=0.002,
        t=np.linspace(0.0, 3.0, T),
        q=np.zeros((T, n)),
        q_cmd=np.zeros((T, n)),
        hand=np.linspace(0.0, 1.0, 3 * T).reshape(T, 3),
        arm_angle=np.zeros(T),
        skin_force=np.zeros((T, 2)),
        contact_force=np.zeros(T),
        clearance=np.ones((T, 1)),
        human=np.zeros((T, 3)),
        mode=np.array(["task"] * T),
        lower=np.zeros(n),
        upper=np.zeros(n),
        joint_names=tuple(f"j{i}" for i in range(n)),
        cuff_names=("a", "b"),
        obstacles=sc.obstacles,
        target=None,
    )
    m = compute_metrics(rec, sc, reference=rec)
    written = {k for k, v in m.as_dict().items() if v is None or isinstance(v, bool | int | float)}
    assert written - {"clearance_box_m"} == CHECK_METRICS
    assert scenario_module.CHECK_METRICS is CHECK_METRICS  # the old import still works


# --- fuzzing: nothing but ScenarioError, whatever the file holds -------------------------

_scalars = (
    st.booleans()
    | st.integers(-(2**40), 2**40)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(st.characters(exclude_categories=("Cs",)), max_size=8)
)
_values = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=9) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
_keys = st.sampled_from(
    [
        "name", "robot", "duration", "physics_dt", "control_rate", "table_height", "start",
        "target", "target_time", "obstacles", "obstacles.0", "obstacles.0.a", "obstacles.0.kind",
        "obstacles.0.radius", "obstacles.0.name", "human", "human.cuff", "human.direction",
        "human.moving", "human.force", "human.start", "human.speed", "checks",
        "checks.target_reached", "config", "config.attractor", "config.attractor.accel_max",
        "config.regions", "config.safety.stop_time", "start.0", "target.1", "description",
    ]
)  # fmt: skip


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(content=st.binary(max_size=200))
def test_garbage_bytes_are_scenario_errors(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "garbage.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError):
        load_scenario(path)


@settings(max_examples=150, deadline=None)
@given(changes=st.lists(st.tuples(_keys, _values), min_size=1, max_size=3))
def test_garbage_fields_are_scenario_errors(changes: list[tuple[str, Any]]) -> None:
    d = copy.deepcopy(BASE)
    for key, value in changes:
        try:
            put(key, value)(d)
        except (IndexError, TypeError, AttributeError, ValueError, KeyError):
            continue  # the path no longer exists in this mutated scenario
    try:
        parse_scenario(d, "fuzz.toml")
    except ScenarioError as e:
        assert str(e).startswith("fuzz.toml: ")


@settings(max_examples=60, deadline=None)
@given(data=st.dictionaries(st.text(max_size=8) | _keys, _values, max_size=6))
def test_garbage_tables_are_scenario_errors(data: dict[str, Any]) -> None:
    with pytest.raises(ScenarioError):
        parse_scenario(data, "fuzz.toml")


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(changes=st.lists(st.tuples(_keys, _values), min_size=1, max_size=3))
def test_garbage_toml_files_are_scenario_errors(
    tmp_path: Path, changes: list[tuple[str, Any]]
) -> None:
    d = copy.deepcopy(BASE)
    for key, value in changes:
        try:
            put(key, value)(d)
        except (IndexError, TypeError, AttributeError, ValueError, KeyError):
            continue
    path = tmp_path / "fuzz.toml"
    path.write_text(to_toml(d), encoding="utf-8")
    try:
        load_scenario(path)
    except ScenarioError as e:
        assert str(e).startswith(f"{path}: ")


_FIG8 = (Path(__file__).parents[2] / "src/safetouch/sim/scenarios/fig8.toml").read_text()


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    edits=st.lists(
        st.tuples(st.integers(0, len(_FIG8)), st.integers(0, 6), st.text(max_size=4)),
        min_size=1,
        max_size=4,
    )
)
def test_corrupted_shipped_scenario_is_a_scenario_error(
    tmp_path: Path, edits: list[tuple[int, int, str]]
) -> None:
    text = _FIG8
    for at, cut, insert in edits:
        text = text[:at] + insert + text[at + cut :]
    path = tmp_path / "fig8.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        load_scenario(path)
    except ScenarioError as e:
        assert str(e).startswith(f"{path}: ")
