"""The run report: plots, storyboard, animation, table and metrics.json.

The recording is made here without the MuJoCo loop: the haptic controller drives an ideal
(kinematic) CORA to a target past a known sphere while a scripted touch pushes the upper
arm and, at the end, a hard impact triggers a protective stop.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from rich.console import Console

import safetouch
from safetouch.control import HapticController, KinematicRobot
from safetouch.errors import RenderError, SafetouchError
from safetouch.report import files, gl, plots, storyboard, style, table
from safetouch.sim.metrics import RunMetrics, distance_to_path, evaluate_checks, metric_unit
from safetouch.sim.recording import ObstacleInfo, Recording
from safetouch.skin.cuff import SkinContact

Q0 = np.array([0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0])
SECONDS = 1.5
PARK = np.array([0.4, -0.6, 0.0])  # where the human hand waits when it is not in the scene


def _push(t: float) -> float:
    """Scripted touch force (N): a 35 N push on the upper arm, then a 70 N impact."""
    if 0.3 < t < 0.9:
        return 35.0 * math.sin(math.pi * (t - 0.3) / 0.6)
    if t >= 1.2:
        return min(70.0, 3500.0 * (t - 1.2))
    return 0.0


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def _clearance(robot: safetouch.Robot, q: np.ndarray, centre: np.ndarray, r: float) -> np.ndarray:
    """(T,) the gap (m) between the sphere (``centre``, ``r``) and the nearest capsule of
    the arm at each of the (T, n) configurations ``q``: the distance from the centre to
    the capsule's segment a–b, less both radii."""
    frames = np.array([robot.joint_frames(qk) for qk in q])  # (T, links, 4, 4)
    best = np.full(len(q), math.inf)
    for i, link in enumerate(robot.description.links):
        R, o = frames[:, i, :3, :3], frames[:, i, :3, 3]
        for c in link.capsules:
            a, b = R @ c.a + o, R @ c.b + o  # (T, 3) the segment's ends in the base frame
            ab = b - a
            s = np.sum((centre - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18)
            s = np.clip(s, 0.0, 1.0)
            d = np.linalg.norm(centre - (a + s[:, None] * ab), axis=1) - c.radius - r
            best = np.minimum(best, d)
    return best


def _world(robot: safetouch.Robot, centre: np.ndarray, radius: float) -> str:
    extra = (
        f'    <geom name="box_obstacle" type="sphere" size="{radius}" '
        f'pos="{centre[0]} {centre[1]} {centre[2]}" contype="0" conaffinity="0"/>\n'
        f'    <body name="human_hand" mocap="true" pos="{PARK[0]} {PARK[1]} {PARK[2]}">\n'
        '      <geom type="capsule" size="0.035 0.06" rgba="0.9 0.7 0.55 1" '
        'contype="0" conaffinity="0"/>\n'
        "    </body>\n"
    )
    xml = robot.mjcf()
    return xml.replace("  </worldbody>", extra + "  </worldbody>", 1)


def make_recording() -> Recording:
    """About 1.5 s at 1 kHz of the controller on an ideal CORA (see the module docstring)."""
    robot = safetouch.load_robot("cora")
    p0 = robot.fk(Q0)[:3, 3]
    elbow = robot.arm_points(Q0)[1]
    centre, radius = elbow + np.array([0.02, 0.1, 0.16]), 0.06
    kin = KinematicRobot(robot, Q0)
    ctl = HapticController(robot, obstacles=[safetouch.Sphere(centre, radius)])
    target = p0 + np.array([0.12, -0.08, 0.05])
    ctl.set_target(target)
    ctl.reset(kin.read_state())
    cuff = next(c for c in robot.description.cuffs if c.name == "upper_arm_cuff")
    link = robot.link_names.index(cuff.link)
    n_cuffs = len(robot.description.cuffs)
    cols: dict[str, list] = {
        k: [] for k in ("t", "q", "qc", "hand", "alpha", "skin", "contact", "human", "mode")
    }
    steps = round(SECONDS / ctl.dt)
    for k in range(steps):
        t = k * ctl.dt
        s = kin.read_state()
        f = _push(t)
        F = robot.joint_frames(s.q)[link]
        d = F[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        d -= (d @ cuff.axis) * cuff.axis
        inward = d / np.linalg.norm(d)
        point = cuff.origin + 0.5 * cuff.length * cuff.axis - cuff.radius * inward
        contacts = [SkinContact(cuff.name, cuff.link, point, inward, f, 0, t)] if f > 0 else []
        cmd = ctl.step(s, contacts, t)
        kin.send(cmd)
        touch_base = F[:3, :3] @ (point + 0.04 * -inward) + F[:3, 3]
        approach = np.clip((t - 0.1) / 0.2, 0.0, 1.0)
        human = touch_base + (1.0 - approach) * np.array([0.0, 0.0, -0.2])
        skin = np.zeros(n_cuffs)
        skin[0] = f
        cols["t"].append(t)
        cols["q"].append(s.q)
        cols["qc"].append(cmd.q)
        cols["hand"].append(robot.fk(s.q)[:3, 3])
        cols["alpha"].append(ctl.arm_angle)
        cols["skin"].append(skin)
        cols["contact"].append(f)
        cols["human"].append(human if t >= 0.1 else np.full(3, np.nan))
        cols["mode"].append(ctl.status().mode)
    q = np.array(cols["q"])
    human = np.array(cols["human"])
    mocap = np.where(np.isfinite(human), human, PARK)[:, None, :]
    return Recording(
        scenario="test-reach",
        dt=ctl.dt,
        t=np.array(cols["t"]),
        q=q,
        q_cmd=np.array(cols["qc"]),
        hand=np.array(cols["hand"]),
        arm_angle=np.array(cols["alpha"]),
        skin_force=np.array(cols["skin"]),
        contact_force=np.array(cols["contact"]),
        clearance=_clearance(robot, q, centre, radius)[:, None],
        human=human,
        mode=np.array(cols["mode"]),
        lower=robot.lower.copy(),
        upper=robot.upper.copy(),
        joint_names=tuple(robot.joint_names),
        cuff_names=tuple(c.name for c in robot.description.cuffs),
        obstacles=(
            ObstacleInfo("box_obstacle", "sphere", tuple(centre), tuple(centre), radius, True),
        ),
        target=target,
        events=tuple({"t": e.t, "kind": e.kind, "reason": e.reason} for e in ctl.events),
        wall_time_s=0.4,
        snapshots=(0, 450, 900, steps - 1),
        mjcf=_world(robot, centre, radius),
        qpos=q.copy(),
        mocap=mocap,
    )


def make_metrics(rec: Recording) -> RunMetrics:
    """Metrics as the simulation would compute them (issue 6, item 5) plus the extras."""
    err = float(np.linalg.norm(rec.hand[-1] - rec.target))
    return RunMetrics(
        scenario=rec.scenario,
        duration_s=rec.duration_s,
        target_reached=bool(err < 0.01),
        final_position_error_m=float(np.float64(err)),
        ee_deviation_max_m=0.0012,
        arm_angle_range_rad=float(np.ptp(rec.arm_angle)),
        min_obstacle_clearance_m=float(rec.clearance.min()),
        peak_contact_force_n=float(np.float32(rec.contact_force.max())),
        peak_skin_force_n=float(rec.skin_force.max()),
        safety_events=tuple(rec.events),
        realtime_factor=rec.duration_s / rec.wall_time_s,
        tracking_error_max_rad=float(np.abs(rec.q - rec.q_cmd).max()),
        obstacle_clearance_m={"box_obstacle": float(rec.clearance.min())},
        min_unknown_obstacle_clearance_m=None,
        hand_displacement_m=None,
        push_direction_error_deg=None,
        safety_stop=True,
        collision_or_stop=True,
        stop_force_n=50.0,
        checks={
            "target_reached": False,
            "min_obstacle_clearance_m": True,
            "safety stop recorded": bool(rec.events),
        },
    )


@pytest.fixture(scope="module")
def rec() -> Recording:
    bare = make_recording()
    # The reference run's hand path, as `safetouch run` stores it with the recording.
    return dataclasses.replace(bare, reference_hand=bare.hand[::10] + np.array([0, 0, 0.001]))


@pytest.fixture(scope="module")
def metrics(rec: Recording) -> RunMetrics:
    return make_metrics(rec)


def _colours(im: Image.Image) -> int:
    small = np.asarray(im.convert("RGB").resize((200, 150))).reshape(-1, 3)
    return len(np.unique(small, axis=0))


def _skip_without_gl(err: RenderError) -> None:
    pytest.skip(f"no offscreen OpenGL on this machine: {err}")


# --- the recording used here is realistic ---------------------------------------------


def test_recording_has_elbow_motion_a_stop_and_a_moving_hand(rec: Recording) -> None:
    assert np.ptp(rec.arm_angle) > 0.05
    assert any(e["kind"] == "stop" for e in rec.events)
    assert np.linalg.norm(rec.hand[-1] - rec.hand[0]) > 0.03
    assert "stopped" in set(rec.mode) or "stopping" in set(rec.mode)


def test_recording_save_load_round_trip(rec: Recording, tmp_path: Path) -> None:
    rec = dataclasses.replace(rec, wall_split_s={"physics": 0.25, "controller": 0.5})
    back = Recording.load(rec.save(tmp_path / "run"))
    for name in Recording._ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    assert back.target is not None and rec.target is not None
    np.testing.assert_array_equal(back.target, rec.target)
    assert back.reference_hand is not None and rec.reference_hand is not None
    np.testing.assert_array_equal(back.reference_hand, rec.reference_hand)
    assert back.obstacles == rec.obstacles
    assert back.events == rec.events and back.snapshots == rec.snapshots
    assert back.wall_split_s == rec.wall_split_s
    assert back.mjcf == rec.mjcf and back.joint_names == rec.joint_names


# --- plots -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def report_files(
    rec: Recording, metrics: RunMetrics, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    """One whole report of ``rec`` (rendering stubbed: its own tests render), shared by the
    tests that check the plots and the report's files (the plots cost seconds each)."""
    out = tmp_path_factory.mktemp("report") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(storyboard, "write_storyboard", lambda r, p, **kw: _stub(p))
        mp.setattr(storyboard, "write_animation", lambda r, p, **kw: _stub(p))
        return files.write_report(rec, metrics, out)


def test_plots_exist_are_images_and_not_blank(report_files: dict[str, Path]) -> None:
    paths = [p for k, p in report_files.items() if k not in ("metrics", "storyboard", "animation")]
    names = {p.name for p in paths}
    assert {
        "hand_path.png",
        "arm_angle.png",
        "skin_force.png",
        "joints.png",
        "clearance.png",
        "summary.png",
        "contact_force.png",
    } <= names
    for p in paths:
        with Image.open(p) as im:
            im.verify()
        with Image.open(p) as im:
            assert im.format == "PNG"
            assert im.width >= 900 and im.height >= 450, (p.name, im.size)
            assert _colours(im) > 50, p.name


def test_plots_cope_with_no_obstacles_no_target_no_human(rec: Recording, tmp_path: Path) -> None:
    bare = Recording(
        scenario="bare",
        dt=rec.dt,
        t=rec.t,
        q=rec.q,
        q_cmd=rec.q_cmd,
        hand=rec.hand,
        arm_angle=rec.arm_angle,
        skin_force=rec.skin_force,
        contact_force=rec.contact_force,
        clearance=np.zeros((len(rec.t), 0)),
        human=np.full_like(rec.hand, np.nan),
        mode=np.array(["task"] * len(rec.t)),
        lower=rec.lower,
        upper=rec.upper,
        joint_names=rec.joint_names,
        cuff_names=rec.cuff_names,
        obstacles=(),
        target=None,
    )
    paths = plots.write_plots(bare, {"scenario": "bare"}, tmp_path)
    assert bare.reference_hand is None
    assert len(paths) == 7
    for p in paths:
        with Image.open(p) as im:
            # The clearance plot only says "no obstacles", the contact plot "no contact";
            # the others still draw data.
            sparse = p.name in ("clearance.png", "contact_force.png")
            assert _colours(im) > (2 if sparse else 50), p.name


def test_path_deviation_is_distance_to_the_polyline() -> None:
    ref = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])
    hand = np.array([[0.5, 0.2, 0.0], [1.3, 0.5, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, -0.1]])
    np.testing.assert_allclose(
        distance_to_path(hand, ref), [0.2, 0.3, math.sqrt(2.0), 0.1], atol=1e-12
    )


def test_capsule_mesh_lies_on_the_surface() -> None:
    a, b, r = np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.1, 0.5]), 0.07
    X, Y, Z = style.capsule_mesh(a, b, r)
    pts = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    d = [_segment_distance(p, a, b) for p in pts]
    np.testing.assert_allclose(d, r, atol=1e-12)


# --- metrics.json and the table --------------------------------------------------------


def test_metrics_json_round_trips_every_key(metrics: RunMetrics, tmp_path: Path) -> None:
    path = files.write_metrics(metrics, tmp_path / "metrics.json")
    back = json.loads(path.read_text())
    flat = metrics.as_dict()
    assert list(back) == list(flat)
    for key in table.METRIC_KEYS:
        assert key in back
    # Metrics only: the reference path lives in the recording, optional metrics that do
    # not apply are left out, obstacles get one clearance each.
    assert "reference_hand" not in back and "hand_displacement_m" not in back
    assert back["clearance_box_obstacle_m"] == pytest.approx(metrics.min_obstacle_clearance_m)
    assert back["final_position_error_m"] == pytest.approx(metrics.final_position_error_m)
    assert back["peak_contact_force_n"] == pytest.approx(metrics.peak_contact_force_n)
    assert back["safety_events"] == list(metrics.safety_events)
    assert back["checks"] == metrics.checks
    assert evaluate_checks(back, {"peak_contact_force_n": {"max": 1e3}}) == {
        "peak_contact_force_n": True
    }
    # A plain mapping is written too; NaN becomes null; the file is small and readable.
    path = files.write_metrics(flat | {"nan_metric": float("nan")}, tmp_path / "m2.json")
    assert json.loads(path.read_text())["nan_metric"] is None
    assert path.read_text().count("\n") < 60


def test_units_come_from_the_metadata() -> None:
    units = {f.name: f.metadata["unit"] for f in dataclasses.fields(RunMetrics)}
    assert units["final_position_error_m"] == "m" and units["peak_contact_force_n"] == "N"
    assert units["realtime_factor"] == "×" and units["push_direction_error_deg"] == "°"
    assert metric_unit("clearance_box_obstacle_m") == "m" and metric_unit("n_cycles") == ""
    # Shown as the metadata says, whatever the key's suffix.
    assert table.format_metric("push_direction_error_deg", 7.5) == "7.5 °"
    assert table.format_metric("n_cycles_m", 3) == "3"


def test_summary_table_shows_units_and_verdicts(metrics: RunMetrics) -> None:
    console = Console(width=140, record=True, color_system="truecolor")
    table.print_summary(metrics, console)
    out = console.export_text(clear=False)
    for key in table.METRIC_KEYS:
        assert key in out
    assert "24.22" in out or "mm" in out
    rows = {line.split("│")[1].strip(): line for line in out.splitlines() if line.count("│") > 3}
    assert "mm" in rows["final_position_error_m"] and "N" in rows["peak_contact_force_n"]
    assert "rad" in rows["arm_angle_range_rad"] and "s" in rows["duration_s"]
    assert "FAIL" in out and "PASS" in out and "safety stop recorded" in out
    assert "checks: 2/3 passed" in out
    assert "stop_force_n" in out and "clearance_box_obstacle_m" in out
    html = console.export_html()
    assert "#800000" in html or "#ff0000" in html  # red for the failed check


def test_format_metric_units() -> None:
    assert table.format_metric("final_position_error_m", 0.00123) == "1.23 mm"
    assert table.format_metric("peak_contact_force_n", np.float32(12.5)) == "12.5 N"
    assert table.format_metric("target_reached", np.bool_(True)) == "yes"
    assert table.format_metric("realtime_factor", 7.456) == "7.46×"
    assert table.format_metric("safety_events", []) == "none"
    assert "0.500 s stop: impact" in table.format_metric(
        "safety_events", [{"t": 0.5, "kind": "stop", "reason": "impact"}]
    )


# --- rendering ---------------------------------------------------------------------------


def test_ensure_gl_backend_keeps_a_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", "OSMesa")
    assert gl.ensure_gl_backend() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    assert gl.ensure_gl_backend() in ("egl", "osmesa")


def test_render_error_is_a_safetouch_error(rec: Recording, tmp_path: Path) -> None:
    assert issubclass(RenderError, SafetouchError)
    broken = Recording(**{**rec.__dict__, "mjcf": "<mujoco><worldbody><geom/>"})
    with pytest.raises(RenderError, match="MJCF"):
        storyboard.write_storyboard(broken, tmp_path / "x.png")


def test_storyboard_panels_show_the_arm_moving(rec: Recording, tmp_path: Path) -> None:
    size = (240, 180)
    try:
        path = storyboard.write_storyboard(rec, tmp_path / "storyboard.png", size=size)
    except RenderError as err:
        _skip_without_gl(err)
    (W, H), boxes = storyboard.storyboard_layout(len(rec.snapshots), size)
    with Image.open(path) as im:
        assert im.size == (W, H)
        panels = [np.asarray(im.convert("RGB").crop(b), dtype=float) for b in boxes]
    assert all(p.shape == (size[1], size[0], 3) for p in panels)
    for p in panels:
        assert len(np.unique(p.reshape(-1, 3), axis=0)) > 200  # shaded scene, not blank
    for a, b in itertools.pairwise(panels):
        assert np.abs(a - b).mean() > 0.5  # consecutive frames differ: the arm moved


def test_storyboard_without_snapshots_uses_frames(rec: Recording, tmp_path: Path) -> None:
    no_snaps = Recording(
        **{**rec.__dict__, "snapshots": (), "qpos": np.zeros((0, 0)), "mocap": np.zeros((0, 0, 3))}
    )
    try:
        path = storyboard.write_storyboard(no_snaps, tmp_path / "s.png", frames=3, size=(160, 120))
    except RenderError as err:
        _skip_without_gl(err)
    with Image.open(path) as im:
        assert im.size == storyboard.storyboard_layout(3, (160, 120))[0]


def test_animation_frame_count_and_motion(rec: Recording, tmp_path: Path) -> None:
    size = (160, 120)
    try:
        path = storyboard.write_animation(rec, tmp_path / "run.gif", fps=20, size=size)
    except RenderError as err:
        _skip_without_gl(err)
    assert len(storyboard.animation_indices(rec, 20, 200)) == 30  # 1.5 s at 20 fps, real time
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == size
        assert im.n_frames == 30
        assert im.info["duration"] == 50
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    assert np.abs(frames[0] - frames[-1]).mean() > 1.0
    assert np.abs(frames[0] - frames[1]).max() > 0  # at least the time stamp changes


def test_animation_is_thinned_to_max_frames(rec: Recording, tmp_path: Path) -> None:
    idx = storyboard.animation_indices(rec, 20, 7)
    assert len(idx) == 7 and idx[0] == 0 and idx[-1] == len(rec.t) - 1
    try:
        path = storyboard.write_animation(rec, tmp_path / "short.gif", size=(96, 72), max_frames=7)
    except RenderError as err:
        _skip_without_gl(err)
    with Image.open(path) as im:
        assert im.n_frames == 7


# --- the whole report ------------------------------------------------------------------


def test_write_report_writes_everything(rec: Recording, report_files: dict[str, Path]) -> None:
    written = report_files
    assert set(written) == {
        "metrics",
        "hand_path",
        "arm_angle",
        "skin_force",
        "joints",
        "clearance",
        "summary",
        "contact_force",
        "storyboard",
        "animation",
    }
    out = written["metrics"].parent
    assert out.name == "out" and all(p.exists() and p.parent == out for p in written.values())
    assert json.loads(written["metrics"].read_text())["scenario"] == rec.scenario


def _stub(p: Path) -> Path:
    Path(p).write_bytes(b"x")
    return Path(p)


def test_write_report_skips_rendering_with_a_message(
    rec: Recording, metrics: RunMetrics, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_gl(*args: object, **kw: object) -> Path:
        raise RenderError("no GL here")

    monkeypatch.setattr(storyboard, "write_storyboard", no_gl)
    monkeypatch.setattr(files, "write_plots", lambda *a, **kw: [])  # the plots' own tests
    console = Console(record=True, width=120)
    written = files.write_report(rec, metrics, tmp_path, console=console)
    assert "storyboard" not in written and "animation" not in written
    assert "rendering skipped: no GL here" in console.export_text()
    with pytest.warns(UserWarning, match="no GL here"):
        files.write_report(rec, metrics, tmp_path / "again")
    assert "storyboard" not in files.write_report(rec, metrics, tmp_path / "nr", render=False)


_LATE_IMPORT = """
import mujoco  # before MUJOCO_GL is set: mujoco picks GLFW, which needs a display
import numpy as np
import safetouch
from safetouch.errors import RenderError
from safetouch.report import files, gl, plots, storyboard, style, table
from safetouch.sim.metrics import RunMetrics, distance_to_path, evaluate_checks, metric_unit
from safetouch.sim.recording import Recording

robot = safetouch.load_robot("cora")
q = np.linspace(robot.lower * 0.1, robot.upper * 0.3, 3)
rec = Recording(
    scenario="late", dt=0.5, t=np.arange(3) * 0.5, q=q, q_cmd=q, hand=np.zeros((3, 3)),
    arm_angle=np.zeros(3), skin_force=np.zeros((3, 2)), contact_force=np.zeros(3),
    clearance=np.zeros((3, 0)), human=np.full((3, 3), np.nan), mode=np.array(["task"] * 3),
    lower=robot.lower, upper=robot.upper, joint_names=tuple(robot.joint_names),
    cuff_names=("a", "b"), obstacles=(), target=None, mjcf=robot.mjcf(),
)
try:
    storyboard.write_storyboard(rec, "{out}", frames=3, size=(96, 72))
    print("RENDERED")
except RenderError as err:
    print("RENDER-ERROR", err)
"""


def test_rendering_survives_mujoco_imported_before_the_backend(tmp_path: Path) -> None:
    """The CLI or other tests may import mujoco first; rendering must then switch to the
    offscreen backend or raise RenderError — never abort the process."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = tmp_path / "late.png"
    code = _LATE_IMPORT.replace("{out}", str(out))
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    if "RENDER-ERROR" in proc.stdout:
        pytest.skip(f"no offscreen OpenGL on this machine: {proc.stdout.strip()}")
    assert "RENDERED" in proc.stdout and out.exists()


def test_storyboard_frames_are_keyed_to_the_fig8_events(rec: Recording) -> None:
    """[A] reach under way, [B] touch begins, [C] elbow lifted most, [D] reached and
    grasped — and no keying when the touch comes before the reach (the old order)."""
    import dataclasses

    t = np.arange(1000) * 0.005  # 5 s
    target = np.array([0.5, 0.0, 0.2])
    s = np.clip((t - 0.5) / 3.0, 0.0, 1.0)  # the reach: 0.5 s … 3.5 s
    hand = s[:, None] * target
    force = np.where((t >= 1.2) & (t < 2.6), 10.0, 0.0)
    alpha = 1.0 + 0.5 * np.clip((t - 1.2) / 1.0, 0.0, 1.0)  # up by 2.2 s, then held
    alpha[t > 2.6] = 1.45
    cuffs = np.stack([force, np.zeros_like(t)], axis=1)
    story = dataclasses.replace(
        rec, t=t, hand=hand, skin_force=cuffs, arm_angle=alpha, target=target
    )
    a, b, c, d = storyboard.story_events(story)
    assert 0.5 < t[a] < 1.2 and t[b] == pytest.approx(1.2)
    assert t[c] == pytest.approx(2.2, abs=0.01) and d == len(t) - 1
    early = dataclasses.replace(story, skin_force=np.roll(cuffs, -180, axis=0))  # 0.3 s
    assert storyboard.story_events(early) is None
    assert storyboard.story_events(dataclasses.replace(story, target=None)) is None
