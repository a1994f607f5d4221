"""The skin node: the board's bytes in, the controller's contacts out.

Each ``/skin/board`` message goes through the host chain that runs against a real board
(docs/skin.md): :class:`~safetouch.skin.FrameDecoder` → :class:`~safetouch.skin.TouchDecoder`
(the board's factory calibration) → :meth:`~safetouch.skin.SkinLayout.contacts`; the
newest frame's contacts and pad faults go out on ``/safetouch/skin_contacts``, stamped
with the frame's board time. A message without a complete frame publishes nothing: the
controller's watchdog sees the skin go quiet.

The ``/skin/board`` samples wait in a Zenoh FIFO channel
(:class:`~safetouch.ros.rmw_zenoh.QueuedSubscription`); the node's decode thread blocks
for one, takes *every* sample that came meanwhile and decodes their bytes as one chunk
through the board host (:meth:`~safetouch.skin.BoardHost.read_frame`: the frame
decoder's scan and one compiled call for the unpacking, the touch decoder and the newest
frame's contact points, as the in-process skin bridge decodes; no
:class:`~safetouch.skin.protocol.Frame` object a frame), then publishes the newest
frame's contacts. Idle, that is one message a cycle; a node that the OS scheduled
late catches up in one cycle instead of working through a backlog (decoding message by
message in Zenoh's callback fell 0.2–1 s behind under load); at stop it logs how many
messages came, how many their publisher's sequence numbers miss (lost in transport) and
how many were superseded (decoded in a chunk with later ones, without contacts of their
own). Zenoh's receiving thread never takes the GIL for these samples. Before it
declares anything the node decodes a few simulated frames with a throwaway host
(:func:`warm_up`), so that its subscription appears only once a message costs what
every later one does.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from safetouch.errors import MessageError
from safetouch.model.robot import load_robot
from safetouch.ros.nodes import wire
from safetouch.ros.nodes.base import LiveNode, NodeOptions, Trace
from safetouch.sim.scenario import load_scenario
from safetouch.sim.skin_bridge import board_calibration
from safetouch.skin import (
    BoardHost,
    FrameDecoder,
    SimulatedSkin,
    SkinLayout,
    TouchDecoder,
    encode_frame,
)

#: Board frames a throwaway host decodes before the node declares itself.
WARM_UP_FRAMES = 40


#: How often the main thread looks at its stop event (s): the decoding has its thread.
POLL = 0.5


#: The events of the node's :class:`~safetouch.ros.nodes.base.Trace` (``SAFETOUCH_TRACE``).
TRACE_EVENTS = ("received", "decoded", "sent")


class SkinHost:
    """The host side of one skin board: bytes → (stamp, contacts, fault pads), through
    :class:`~safetouch.skin.BoardHost` (the simulation's host chain: the frame decoder,
    then the touch decoder and the contact points in one compiled call).

    Args:
        layout: the robot's skin layout.
        seed: the board's seed (its factory calibration).
    """

    def __init__(self, layout: SkinLayout, seed: int) -> None:
        self.layout = layout
        p = layout.pad_count
        self.board = BoardHost(layout, FrameDecoder(p), TouchDecoder(board_calibration(p, seed)))

    def feed(self, raw: bytes) -> wire.SkinFrame | None:
        """Decode ``raw``; the newest frame's skin, or None without a complete frame."""
        frame = self.board.read_frame(raw)
        if frame is None:
            return None
        fault = frame.fault
        faults = [(k, int(fault[k])) for k in np.flatnonzero(fault).tolist()]
        return wire.SkinFrame(frame.stamp, tuple(frame.contacts), tuple(faults))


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


def board_chunk(messages: list[bytes]) -> tuple[bytes, int]:
    """The board bytes of ``/skin/board`` messages, in order, as one chunk, and how many
    messages were malformed (not a ``UInt8MultiArray``'s CDR): those are skipped, the
    others decoded — a stray or truncated message never ends the node."""
    parts, bad = [], 0
    for m in messages:
        try:
            parts.append(wire.board_bytes_of(m))
        except MessageError:
            bad += 1
    return b"".join(parts), bad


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

    trace = Trace("skin", TRACE_EVENTS)
    board = node.queued_subscription(wire.BOARD_TOPIC, wire.UINT8_ARRAY)

    failed: list[BaseException] = []
    malformed = [0]  # /skin/board messages skipped
    superseded = [0]  # decoded in a chunk with later ones: no contacts of their own

    def decode() -> None:
        try:
            while (first := board.receive()) is not None:
                received = time.perf_counter()
                messages = [first, *board.waiting()]  # a backlog: one chunk
                superseded[0] += len(messages) - 1
                chunk, bad = board_chunk(messages)
                if bad:
                    malformed[0] += bad
                    if malformed[0] == bad:  # the first: say so once (the count at stop)
                        node.log(f"skipping malformed {wire.BOARD_TOPIC} messages")
                frame = host.feed(chunk)
                if frame is None:
                    continue
                decoded = time.perf_counter()
                pub.put(wire.contacts_cdr(frame, index))
                if trace.on:
                    trace.mark("received", frame.stamp, received)
                    trace.mark("decoded", frame.stamp, decoded)
                    trace.mark("sent", frame.stamp)
        except BaseException as e:  # the node ends with it, as if its main loop had raised
            failed.append(e)
            node.stop.set()

    worker = threading.Thread(target=decode, name="skin decode", daemon=True)
    worker.start()  # after set_realtime (LiveNode): it inherits the priority
    node.log("ready")
    try:
        while not node.stop.wait(POLL):
            pass
    finally:
        node.close()  # the subscription closes: the decode thread leaves
        worker.join(1.0)
        trace.save()
    if failed:
        raise failed[0]
    if malformed[0]:
        node.log(f"skipped {malformed[0]} malformed {wire.BOARD_TOPIC} messages")
    node.log_inputs({wire.BOARD_TOPIC: superseded[0]})
    node.log(f"stopped: {node.load()}")
    return 0
