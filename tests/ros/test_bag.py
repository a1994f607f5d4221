"""A run written as a rosbag2 bag, read back with an independent reader (mcap + its
ROS 2 decoder) and compared with the run's recording."""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from safetouch.cli import main
from safetouch.errors import BagError
from safetouch.model.robot import Robot, load_robot
from safetouch.ros.bag import TF_RATE_HZ, bag_info, topic_name, urdf_tree, write_run_bag
from safetouch.sim.recording import Recording
from safetouch.sim.runner import run_scenario
from safetouch.sim.scenario import load_scenario


def _run(folder: Path) -> tuple[Recording, Robot, Path]:
    """fig7's forearm push, short, with a stop force below the push: contacts after the
    skin's 0.5 s of zero-level learning, a mode change and a protective stop in 1.4 s."""
    base = load_scenario("fig7")
    assert base.human is not None
    human = dataclasses.replace(
        base.human, force=6.0, approach=0.4, press_start=0.6, ramp=0.1, hold=0.4
    )
    sc = dataclasses.replace(
        base, duration=1.4, human=human, config={"safety": {"stop_force": 3.0}}
    )
    robot = load_robot(sc.robot)
    rec = run_scenario(sc, robot=robot)
    return rec, robot, write_run_bag(rec, robot, folder)


def _read(folder: Path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str], list[int]]:
    """Every message by topic as (log time ns, decoded), the topics' types, all log times."""
    (mcap_file,) = folder.glob("*.mcap")
    by_topic: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    types: dict[str, str] = {}
    order = []
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            by_topic[channel.topic].append((message.log_time, decoded))
            types[channel.topic] = schema.name
            order.append(message.log_time)
    return by_topic, types, order


def _ns(t: float) -> int:
    return round(t * 1e9)


def _stamp_ns(h: Any) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def test_bag_matches_the_recording(tmp_path: Path) -> None:
    """The one end-to-end test: a short run (≈ 450 cycles), its bag read back."""
    rec, robot, folder = _run(tmp_path)
    assert (folder / "metadata.yaml").exists()
    msgs, types, order = _read(folder)
    T = len(rec.t)
    cuffs = {c.name: c.link for c in robot.description.cuffs}
    bodies = [f"/sim/contact_force/{topic_name(b)}" for b in rec.contact_bodies]
    assert types == {
        "/robot_description": "std_msgs/msg/String",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/joint_command": "sensor_msgs/msg/JointState",
        "/tf": "tf2_msgs/msg/TFMessage",
        **{f"/skin/{c}/wrench": "geometry_msgs/msg/WrenchStamped" for c in rec.cuff_names},
        "/skin/contacts": "visualization_msgs/msg/MarkerArray",
        "/safetouch/status": "diagnostic_msgs/msg/DiagnosticArray",
        **dict.fromkeys(bodies, "std_msgs/msg/Float64"),
        "/sim/human/hand": "geometry_msgs/msg/PointStamped",
    }
    assert order == sorted(order)  # written in log-time order

    # the URDF once, first; its links are the TF frames
    ((t0, desc),) = msgs["/robot_description"]
    assert desc.data == robot.urdf() and t0 == min(order)
    root, pairs = urdf_tree(desc.data)

    # joint states and commands: every control cycle, bit for bit
    for topic, fields in (
        ("/joint_states", {"position": rec.q, "velocity": rec.qd, "effort": rec.tau}),
        ("/joint_command", {"position": rec.q_cmd, "velocity": rec.qd_cmd}),
    ):
        got = msgs[topic]
        assert len(got) == T
        assert [t for t, _ in got] == [_ns(t) for t in rec.t]
        assert all(list(m.name) == list(rec.joint_names) for _, m in got)
        assert all(_stamp_ns(m.header) == t for t, m in got)
        for field, want in fields.items():
            np.testing.assert_array_equal(np.array([getattr(m, field) for _, m in got]), want)
    assert np.all(np.diff([t for t, _ in msgs["/joint_states"]]) == _ns(rec.dt))

    # TF: ≥ 50 Hz; composing parent → child gives the kinematics' link frames
    tf = msgs["/tf"]
    stride = round(1 / (TF_RATE_HZ * rec.dt))
    assert len(tf) == math.ceil(T / stride) and TF_RATE_HZ >= 50
    assert np.all(np.diff([t for t, _ in tf]) == _ns(stride * rec.dt))
    frames = robot.joint_frames(rec.q)
    for k in (0, len(tf) // 2, len(tf) - 1):
        _, m = tf[k]
        assert [(x.header.frame_id, x.child_frame_id) for x in m.transforms] == pairs
        pose = {root: np.eye(4)}
        for x in m.transforms:
            r, p = x.transform.rotation, x.transform.translation
            rel = np.eye(4)
            rel[:3, :3] = _matrix(r.x, r.y, r.z, r.w)
            rel[:3, 3] = [p.x, p.y, p.z]
            pose[x.child_frame_id] = pose[x.header.frame_id] @ rel
        for i, link in enumerate(robot.link_names):
            np.testing.assert_allclose(pose[link], frames[k * stride, i], atol=1e-9)
        np.testing.assert_allclose(
            pose[robot.description.tool_name], robot.fk(rec.q[k * stride]), atol=1e-9
        )

    # skin: the wrench is the sum of the cycle's contact forces in the cuff's link frame
    c = rec.skin_contacts
    assert len(c) > 0, "the run must touch the skin"
    for i, name in enumerate(rec.cuff_names):
        got = msgs[f"/skin/{name}/wrench"]
        assert len(got) == T and all(m.header.frame_id == cuffs[name] for _, m in got)
        f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in got])
        tq = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in got])
        want_f, want_t = np.zeros((T, 3)), np.zeros((T, 3))
        sel = c[:, 1] == i
        np.add.at(want_f, c[sel, 0].astype(int), c[sel, 5:8])
        np.add.at(want_t, c[sel, 0].astype(int), np.cross(c[sel, 2:5], c[sel, 5:8]))
        np.testing.assert_allclose(f, want_f, atol=1e-12)
        np.testing.assert_allclose(tq, want_t, atol=1e-12)
        assert np.all(np.linalg.norm(f, axis=1) <= rec.skin_force[:, i] + 1e-9)
    arrows = msgs["/skin/contacts"]
    assert len(arrows) == T
    per_cycle = np.bincount(c[:, 0].astype(int), minlength=T)
    assert [len(m.markers) - 1 for _, m in arrows] == per_cycle.tolist()
    row = 0
    for _, m in arrows:
        assert m.markers[0].action == 3  # DELETEALL first
        for a in m.markers[1:]:
            tip = [a.points[1].x, a.points[1].y, a.points[1].z]
            assert a.header.frame_id == cuffs[rec.cuff_names[int(c[row, 1])]]
            np.testing.assert_array_equal(tip, c[row, 2:5])
            row += 1

    # status: the mode at every report, every safety event with its reason
    status = msgs["/safetouch/status"]
    index = {_ns(t): k for k, t in enumerate(rec.t)}
    events = []
    for t, m in status:
        (s,) = m.status
        values = {kv.key: kv.value for kv in s.values}
        if s.name == "safetouch/controller":
            assert values["mode"] == s.message == rec.mode[index[t]]
            assert float(values["arm_angle_rad"]) == rec.arm_angle[index[t]]
            assert s.level == (1 if s.message in ("stopping", "stopped") else 0)
        else:
            events.append((t, values["kind"], s.message))
    assert events == [(_ns(e["t"]), e["kind"], e["reason"]) for e in rec.events]
    assert any(kind == "stop" for _, kind, _ in events), "the run must stop"
    changes = np.count_nonzero(rec.mode[1:] != rec.mode[:-1])
    assert changes >= 1
    assert len(status) - len(events) >= changes + math.floor(rec.duration_s * 10)

    # ground truth
    for b, topic in enumerate(bodies):
        got = msgs[topic]
        np.testing.assert_array_equal([m.data for _, m in got], rec.body_contact_force[:, b])
    hand = msgs["/sim/human/hand"]
    assert len(hand) == T and all(m.header.frame_id == root for _, m in hand)
    np.testing.assert_array_equal([[m.point.x, m.point.y, m.point.z] for _, m in hand], rec.human)

    # the summary rosbags reads from the same bag
    info = bag_info(folder.parent)  # a run's folder holding bag/ works too
    assert {t.name: t.count for t in info.topics} == {k: len(v) for k, v in msgs.items()}
    assert info.duration_s == pytest.approx((max(order) - min(order)) * 1e-9)
    assert info.topics[1].rate_hz == pytest.approx(1 / rec.dt)


def _matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _small_bag(folder: Path) -> Path:
    """A bag of 5 joint states at 500 Hz and one string, written message by message."""
    from safetouch.ros import cdr
    from safetouch.ros import messages as M
    from safetouch.ros.bag import BagRecorder

    with BagRecorder(folder) as bag:
        for k in range(5):
            t = 0.002 * k
            data = cdr.joint_state(t, ["a", "b"], [t, -t], [1.0, 2.0])
            bag.write("/joint_states", "sensor_msgs/msg/JointState", round(t * 1e9), data)
        bag.write("/note", "std_msgs/msg/String", 9_000_000, M.serialize(M.string("x")))
        with pytest.raises(BagError, match="/joint_states is sensor_msgs/msg/JointState"):
            bag.write("/joint_states", "std_msgs/msg/String", 10_000_000, b"")
    return folder


def test_bag_recorder_streams_messages(tmp_path: Path) -> None:
    """A live recorder: messages one by one, a topic added on its first message."""
    folder = _small_bag(tmp_path / "bag")
    msgs, types, _ = _read(folder)
    assert types == {"/joint_states": "sensor_msgs/msg/JointState", "/note": "std_msgs/msg/String"}
    assert [m.position[1] for _, m in msgs["/joint_states"]] == [-0.002 * k for k in range(5)]
    info = bag_info(folder)
    assert info.message_count == 6 and info.duration_s == pytest.approx(0.009)
    assert [(t.name, t.count) for t in info.topics] == [("/joint_states", 5), ("/note", 1)]


def test_bag_info_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _small_bag(tmp_path / "bag")
    assert main(["bag", "info", str(tmp_path)]) == 0  # a run's folder holding bag/
    out = capsys.readouterr().out
    assert "mcap, 6 messages, 0.009 s from t = 0.000 s" in out
    row = next(line for line in out.splitlines() if "/joint_states" in line)
    assert "sensor_msgs/msg/JointState" in row and " 5 " in row and "444.4" in row


def test_bag_info_of_a_missing_or_broken_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bag", "info", str(tmp_path / "nope")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope: no such bag folder" in err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9")
    assert main(["bag", "info", str(broken)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a readable rosbag2 bag" in err
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        bag_info(broken)


def test_a_folder_that_is_not_a_bag_is_not_overwritten(tmp_path: Path) -> None:
    from safetouch.ros.bag import BagRecorder

    _small_bag(tmp_path / "bag")
    _small_bag(tmp_path / "bag")  # an earlier bag is replaced
    (tmp_path / "bag" / "notes.txt").write_text("mine")
    with pytest.raises(BagError, match="exists and is not a bag"):
        BagRecorder(tmp_path / "bag")
    assert (tmp_path / "bag" / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize(("flag", "want"), [([], True), (["--no-bag"], False)])
def test_run_writes_the_bag_unless_no_bag(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, flag: list[str], want: bool
) -> None:
    """``safetouch run`` asks run_and_report for the bag by default, not with --no-bag."""
    import safetouch.report.experiment as experiment

    seen: dict[str, Any] = {}

    def fake(name: str, out: Path, *args: Any, **kwargs: Any) -> Any:
        seen.update(kwargs)
        return type("M", (), {"checks": {}})()

    monkeypatch.setattr(experiment, "run_and_report", fake)
    assert main(["run", "fig7", "--out", str(tmp_path), *flag]) == 0
    assert seen["bag"] is want
