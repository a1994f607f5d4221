"""The Record button's work, without a browser: a live run's report and bag on disk."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from safetouch.live.loop import LiveLoop
from safetouch.ros.bag import bag_info
from safetouch.sim.recording import Recording


def wait(ok: object, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not ok():  # type: ignore[operator]
        assert time.monotonic() < end, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.02)


def test_record_writes_the_report_and_a_bag_that_reads_back(tmp_path: Path) -> None:
    loop = LiveLoop("fig7", out=tmp_path)
    loop.start()
    try:
        loop.set_target(loop.frame.hand + np.array([0.0, 0.05, 0.0]))  # a goal to record
        loop.record()
        wait(lambda: (loop.frame.recording or 0.0) >= 0.1, 120, "0.1 s recorded")
        loop.record()
        wait(lambda: loop.written, 120, "the files")
    finally:
        loop.close()
    # the frames' elbow is the elbow point, not the upper-arm link's origin by the shoulder
    q = loop.sim.data.qpos[loop.sim.world.robot_qpos]
    assert np.linalg.norm(loop.frame.elbow - loop.robot.elbow(q)) < 0.01
    files = loop.written[0]
    folder = files["recording"]
    assert folder.parent == tmp_path and folder.name == "fig7-001"
    for name in ("metrics", "hand_path", "arm_angle", "bag"):
        assert files[name].exists(), name
    assert "wrote" in loop.record_note and "metrics.json" in loop.record_note
    rec = Recording.load(folder)
    assert rec.t.size >= 50 and rec.t[0] > 0.0  # from the moment Record was pressed
    np.testing.assert_allclose(np.diff(rec.t), loop.sim.cfg.cycle.dt, rtol=1e-6)
    assert rec.target is not None
    metrics = json.loads(files["metrics"].read_text())
    assert metrics["duration_s"] == rec.duration_s
    info = bag_info(folder)
    assert info.message_count > 0
    topics = {t.name: t for t in info.topics}
    assert "/joint_states" in topics and "/tf" in topics
    assert topics["/joint_states"].count == rec.t.size
    assert abs(info.start_s - rec.t[0]) < 1e-3
    assert abs(info.duration_s - (rec.t[-1] - rec.t[0])) < 0.05
    # and a message reads back: the last joint state is the recording's last row
    from rosbags.rosbag2 import Reader

    from safetouch.ros.messages import deserialize

    with Reader(files["bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        *_, (conn, _, raw) = reader.messages(connections=conns)
        msg = deserialize(raw, conn.msgtype)
    np.testing.assert_allclose(msg.position, rec.q[-1], atol=1e-9)
