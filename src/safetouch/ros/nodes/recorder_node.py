"""The recorder node: a live session into a rosbag2 folder (MCAP storage, CDR).

It subscribes to the session's topics, keeps each sample's CDR bytes as they arrive
(receive time, ns since the epoch, as ``ros2 bag record`` stamps them) and, when it
stops, writes ``OUT/NAME/bag/`` with :class:`~safetouch.ros.bag.BagRecorder` — the
writer of the run bags. The wire topics are stored as they came over the wire (the bag
holds exactly what the other nodes sent); the run bags' other topics are derived from
them by the functions :func:`~safetouch.ros.bag.write_run_bag` uses
(:func:`live_bag_messages`):

* ``/robot_description``: the robot's URDF, once (latched), at the first message;
* ``/tf``: the URDF tree at the recorded ``/joint_states`` (forward kinematics), at
  :data:`~safetouch.ros.bag.TF_RATE_HZ` (the joint states' rate at most), stamped with
  the state's sim time and logged when the state arrived;
* ``/skin/<cuff>/wrench`` and ``/skin/contacts``: one per ``/safetouch/skin_contacts``
  message (its contacts carry cuff, point, normal and force in the cuff's link frame:
  the force vector is ``force · normal``), stamped with the frame's board time.

* ``/sim/contact_force/<body>`` and ``/sim/human/hand``: the sim node's ground truth, as
  it sent it (the run bags' ``/sim/*`` topics).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from safetouch.errors import BagError
from safetouch.model.robot import Robot, load_robot
from safetouch.ros import bag
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import LiveNode, NodeOptions
from safetouch.sim.scenario import load_scenario
from safetouch.sim.world import build_world

#: (topic, type, receive time ns, CDR bytes)
Record = tuple[str, str, int, bytes]


def topics(options: NodeOptions) -> list[tuple[str, str]]:
    """The (topic, type) pairs a live session with these options publishes."""
    out = [
        (wire.JOINT_STATES_TOPIC, wire.JOINT_STATE),
        (wire.CONTACTS_TOPIC, wire.FLOAT64_ARRAY),
        (wire.STATUS_TOPIC, wire.DIAGNOSTICS),
        (wire.RESUME_TOPIC, wire.EMPTY),
    ]
    if options.robot == "ros2_control":
        out.append((options.velocity_topic, wire.FLOAT64_ARRAY))
    else:
        out.append((wire.COMMAND_TOPIC, wire.JOINT_STATE))
    return out


def _skin_rows(robot: Robot, cdrs: Sequence[bytes]) -> tuple[list[float], list[list[float]]]:
    """Board stamps (s) and the run bags' skin rows ``[sample, cuff, p, force·normal,
    pad]`` of ``/safetouch/skin_contacts`` messages."""
    cuffs = robot.description.cuffs
    index = {c.name: i for i, c in enumerate(cuffs)}
    stamps, rows = [], []
    for k, cdr in enumerate(cdrs):
        skin = wire.skin_input_of(cdr, cuffs)
        stamps.append(skin.stamp)
        for c in skin.contacts:
            f = c.force_vector.tolist()
            rows.append([k, index[c.cuff], *c.point.tolist(), *f, c.pad])
    return stamps, rows


def live_bag_messages(robot: Robot, records: Sequence[Record]) -> bag.TopicMessages:
    """A live session's bag, ``{topic: (type, log times ns, CDR bytes)}``: the records
    (any order) as they came, plus ``/robot_description``, ``/tf`` and the skin's
    wrenches and markers derived from them (module docstring)."""
    out = bag.TopicMessages()
    by_topic: dict[str, list[Record]] = {}
    for r in sorted(records, key=lambda r: r[2]):
        by_topic.setdefault(r[0], []).append(r)
    if not by_topic:
        return out
    first = min(rs[0][2] for rs in by_topic.values())
    bag.add_robot_description(out, robot.urdf(), first * 1e-9, log_ns=first)
    for topic, rs in by_topic.items():
        out.add(topic, rs[0][1], [], [r[3] for r in rs], [r[2] for r in rs])
    states = by_topic.get(wire.JOINT_STATES_TOPIC, [])
    if states:
        js = [wire.joint_state_of(r[3]) for r in states]
        t = np.array([s.t for s in js])
        q = np.stack([s.q for s in js])
        bag.add_tf(out, robot, t, q, log_ns=[r[2] for r in states])
    skin = by_topic.get(wire.CONTACTS_TOPIC, [])
    if skin:
        stamps, rows = _skin_rows(robot, [r[3] for r in skin])
        cuffs = [c.name for c in robot.description.cuffs]
        bag.add_skin(out, robot, cuffs, stamps, rows, log_ns=[r[2] for r in skin])
    return out


def write_live_bag(folder: str | Path, robot: Robot, records: Sequence[Record]) -> Path:
    """Write the live session ``records`` of ``robot`` as the rosbag2 folder ``folder``
    (MCAP; :func:`live_bag_messages`); returns it.

    Raises:
        BagError: ``folder`` exists, or the bag cannot be written.
    """
    path = Path(folder)
    if path.exists():
        raise BagError(f"{path}: exists already; a live session writes a new bag")
    path.parent.mkdir(parents=True, exist_ok=True)
    with bag.BagRecorder(path) as writer:
        writer.write_all(live_bag_messages(robot, records).topics)
    return path


def run(options: NodeOptions) -> int:
    """Record until stopped, then write the bag; returns the exit code."""
    if options.out is None:
        return 0
    scenario = load_scenario(options.scenario)
    robot = load_robot(scenario.robot)
    folder = Path(options.out) / scenario.name / "bag"
    node = LiveNode("safetouch_recorder", options)
    node.install_signals()
    records: list[Record] = []
    lock = threading.Lock()

    def keep(topic: str, msgtype: str) -> None:
        def on(cdr: bytes, _att: object) -> None:
            with lock:
                records.append((topic, msgtype, time.time_ns(), cdr))

        node.subscription(topic, msgtype, on)

    world = build_world(robot, scenario)  # its partner bodies name the /sim topics
    for topic, msgtype in [
        *topics(options),
        *wire.sim_topics(world.partners, scenario.human is not None),
    ]:
        keep(topic, msgtype)
    node.log(f"recording into {folder}")
    try:
        node.stop.wait()
    finally:
        node.close()
    with lock:
        done = list(records)
    write_live_bag(folder, robot, done)
    node.log(f"wrote {len(done)} wire messages (and /tf, /robot_description, skin) to {folder}")
    return 0
