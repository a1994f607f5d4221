"""The skin node: the board's bytes in, the controller's contacts out.

Each ``/skin/board`` message goes through the host chain that runs against a real board
(docs/skin.md): :class:`~safetouch.skin.FrameDecoder` → :class:`~safetouch.skin.TouchDecoder`
(the board's factory calibration) → :meth:`~safetouch.skin.SkinLayout.contacts`; the
newest frame's contacts and pad faults go out on ``/safetouch/skin_contacts``, stamped
with the frame's board time. A message without a complete frame publishes nothing: the
controller's watchdog sees the skin go quiet.

Zenoh's receiving thread only queues the messages (:class:`BoardQueue`); the node's
loop takes *every* message waiting and decodes their bytes as one chunk (the frame
decoder and the touch decoder take any number of frames), then publishes the newest
frame's contacts. Idle, that is one message a cycle; a node that the OS scheduled late
catches up in one cycle instead of working through a backlog, publishing contacts that
grow older each period. Before it declares anything the node
decodes a few simulated frames with a throwaway host (:func:`warm_up`), so that its
subscription appears only once a message costs what every later one does.
"""

from __future__ import annotations

import time

import numpy as np

from safetouch.model.robot import load_robot
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import LiveNode, Mailbox, NodeOptions, Trace
from safetouch.sim.scenario import load_scenario
from safetouch.sim.skin_bridge import board_calibration
from safetouch.skin import FrameDecoder, SimulatedSkin, SkinLayout, TouchDecoder, encode_frame

#: Board frames a throwaway host decodes before the node declares itself.
WARM_UP_FRAMES = 40


#: How long the loop waits for a board message before it looks at its stop event (s).
POLL = 0.1


#: The events of the node's :class:`~safetouch.ros.nodes.base.Trace` (``SAFETOUCH_TRACE``).
TRACE_EVENTS = ("received", "taken", "decoded", "sent")


class BoardQueue(Mailbox):
    """The ``/skin/board`` messages received and not yet decoded, oldest first."""

    def __init__(self) -> None:
        super().__init__()
        self.messages: list[bytes] = []

    def add(self, cdr: bytes) -> None:
        """Queue one message (Zenoh's thread)."""
        with self.cond:
            self.messages.append(cdr)
            self.cond.notify_all()

    def take(self, timeout: float) -> list[bytes]:
        """Every queued message, after waiting up to ``timeout`` (s) for one."""
        with self.cond:
            self.cond.wait_for(lambda: bool(self.messages), timeout)
            out, self.messages = self.messages, []
            return out


class SkinHost:
    """The host side of one skin board: bytes → (stamp, contacts, fault pads).

    Args:
        layout: the robot's skin layout.
        seed: the board's seed (its factory calibration).
    """

    def __init__(self, layout: SkinLayout, seed: int) -> None:
        self.layout = layout
        self.decoder = FrameDecoder(layout.pad_count)
        self.touch = TouchDecoder(board_calibration(layout.pad_count, seed))

    def feed(self, raw: bytes) -> wire.SkinFrame | None:
        """Decode ``raw``; the newest frame's skin, or None without a complete frame."""
        frames = self.decoder.feed(raw)
        if not frames:
            return None
        batch = self.touch.update_frames(frames)
        row = batch.row(-1)
        stamp = frames[-1].stamp_us * 1e-6
        contacts = self.layout.contacts(row, stamp) if row.ready else []
        faults = [(k, int(row.fault[k])) for k in np.flatnonzero(row.fault).tolist()]
        return wire.SkinFrame(stamp, tuple(contacts), tuple(faults))


def warm_up(layout: SkinLayout, seed: int) -> None:
    """Decode :data:`WARM_UP_FRAMES` simulated frames (untouched, then a touch on pad 0)
    with a throwaway host, two a message, so that the node's first real message costs
    what every later one does."""
    host = SkinHost(layout, seed)
    board = SimulatedSkin(layout.pad_count, seed=seed)
    centre, force = np.full(layout.pad_count, 0.5), np.zeros(layout.pad_count)
    raw = bytearray()
    for k in range(WARM_UP_FRAMES):
        force[0] = 5.0 if k >= WARM_UP_FRAMES // 2 else 0.0
        raw += encode_frame(k, k * 1000, board.step(centre, centre, force))
        if k % 2:
            host.feed(bytes(raw))
            raw.clear()


def run(options: NodeOptions) -> int:
    """Run the skin node until stopped."""
    scenario = load_scenario(options.scenario)
    robot = load_robot(scenario.robot)
    cuffs = robot.description.cuffs
    layout = SkinLayout.from_cuffs(cuffs)
    warm_up(layout, options.seed)
    host = SkinHost(layout, options.seed)
    index = {c.name: i for i, c in enumerate(cuffs)}
    node = LiveNode("safetouch_skin", options)
    node.install_signals()
    pub = node.publisher(wire.CONTACTS_TOPIC, wire.FLOAT64_ARRAY)

    queue = BoardQueue()
    trace = Trace("skin", TRACE_EVENTS)
    arrived = [0.0]

    def on_board(cdr: bytes, _att: object) -> None:
        arrived[0] = time.perf_counter()
        queue.add(cdr)

    node.subscription(wire.BOARD_TOPIC, wire.UINT8_ARRAY, on_board)
    node.log("ready")
    try:
        while not node.stop.is_set():
            messages = queue.take(POLL)
            if not messages:
                continue
            taken, last = time.perf_counter(), arrived[0]
            frame = host.feed(b"".join(wire.board_bytes_of(m) for m in messages))
            if frame is not None:
                decoded = time.perf_counter()
                pub.put(wire.contacts_cdr(frame, index))
                if trace.on:
                    for event, at in zip(TRACE_EVENTS, (last, taken, decoded), strict=False):
                        trace.mark(event, frame.stamp, at)
                    trace.mark("sent", frame.stamp)
    finally:
        node.close()
        trace.save()
    node.log("stopped")
    return 0
