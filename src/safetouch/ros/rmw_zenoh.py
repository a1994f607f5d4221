"""rmw_zenoh's wire format on ``eclipse-zenoh``: what a ROS 2 Jazzy system with
``RMW_IMPLEMENTATION=rmw_zenoh_cpp`` lists, echoes and records.

Read from ros2/rmw_zenoh ``docs/design.md`` at commit
``2feea92b2e423b74ae2a4c0171c56ac851db45af`` (sections "Topic and Service name mapping to
Zenoh key expressions", "Graph Cache", "Publishers") and ``rmw_zenoh_cpp/src/detail/
liveliness_utils.cpp`` (``qos_to_keyexpr``, ``mangle_name``):

* **data key** of a topic: ``<domain>/<fully qualified name without the leading
  "/">/<dds type name>/<type hash>``, e.g.
  ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c74…``;
* **payload**: the message in CDR with its 4-byte encapsulation header;
* **attachment** of every sample, 33 bytes: sequence number (int64 LE, from 1 per
  publisher), source timestamp (int64 LE, ns since the UNIX epoch), the GID's length as
  one byte (a LEB128 length, always 16) and the 16-byte publisher GID;
* **liveliness tokens** (``@ros2_lv`` is a hermetic prefix: ``**`` never matches it):
  a node ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>``, a
  publisher (``MP``) or subscription (``MS``)
  ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/MP/<enclave>/<namespace>/<node>/<topic>/<dds
  type>/<type hash>/<qos>`` — names *mangled* (every ``/`` → ``%``, so an empty
  namespace is ``%``), the QoS compact (``::,10:,:,:,,`` is reliable, volatile, keep
  last 10).

rmw_zenoh_cpp derives an entity's GID as XXH3-128 of its token; here it is BLAKE2b-128
of the token (no xxhash in the environment). ROS 2 tools treat the GID as an opaque id,
so only a tool comparing GIDs to tokens would notice.

The sessions: :func:`open_session` (``client`` mode by default: all traffic through the
router, so taking the router down cuts every link — the fault the nodes must survive;
``peer``, rmw_zenoh's own mode: the router introduces the sessions, which then talk
directly, one hop less a sample)
and :func:`start_router` (a router session in this process, where ``rmw_zenohd`` would
listen: ``tcp/127.0.0.1:7447``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import socket
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import zenoh

from safetouch.errors import RosLinkError
from safetouch.ros.messages import dds_type_name

#: Where ``rmw_zenohd`` (and so a ROS 2 system on rmw_zenoh) has its router.
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
#: The admin space of the liveliness tokens.
ADMIN_SPACE = "@ros2_lv"
#: Size of an rmw GID in Jazzy (``RMW_GID_STORAGE_SIZE``).
GID_SIZE = 16
#: The attachment: int64 sequence, int64 timestamp, length byte, 16-byte GID.
_ATTACHMENT = struct.Struct("<qqB16s")
ATTACHMENT_SIZE = _ATTACHMENT.size  # 33
#: Batches in a link's queue of data samples (Zenoh's default: 2). The publishers are
#: express (one sample a batch) and drop a sample for which the queue has no room after
#: 1 ms (rmw_zenoh's congestion control for keep-last QoS): with 2, a sending thread
#: that the OS schedules 1 ms late loses samples on a busy machine; 16 is Zenoh's maximum.
TX_QUEUE_BATCHES = 16
#: Run subscription callbacks on Zenoh's receiving thread (zenoh-python's
#: ``Callback(indirect=False)``) instead of handing each sample on to a Python thread of
#: zenoh-python's (its default): one thread hand-off less a message. The callbacks must
#: be short (the nodes' only decode and queue: their loops do the work).
DIRECT_CALLBACKS = True
#: The session modes of :func:`open_session`.
SESSION_MODES = ("client", "peer")
#: Entity kinds of a liveliness token.
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"


# --- names and keys -----------------------------------------------------------------


def mangle(name: str) -> str:
    """A name as a token chunk: every ``/`` replaced by ``%`` (``"/"`` → ``"%"``)."""
    return name.replace("/", "%")


def fully_qualified(topic: str, namespace: str = "/") -> str:
    """The fully qualified topic name (``"chatter"`` in ``/robot1`` → ``/robot1/chatter``).

    Raises:
        RosLinkError: an empty name or one with characters ROS names do not allow.
    """
    if not topic or not all(c.isalnum() or c in "/_~" for c in topic) or "//" in topic:
        raise RosLinkError(f"topic name {topic!r}: not a ROS 2 topic name")
    if topic.startswith("/"):
        return topic.rstrip("/") or "/"
    ns = "/" + namespace.strip("/")
    return (ns.rstrip("/") + "/" + topic).rstrip("/")


def topic_key(domain: int, topic: str, ros_type: str, type_hash: str, namespace: str = "/") -> str:
    """The Zenoh key of a topic's data, e.g.
    ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66…``."""
    name = fully_qualified(topic, namespace).strip("/")
    return f"{int(domain)}/{name}/{dds_type_name(ros_type)}/{type_hash}"


@dataclass(frozen=True)
class Qos:
    """The QoS rmw_zenoh encodes in a token (the rest stays at the defaults).

    Attributes:
        reliable: RELIABLE (else BEST_EFFORT).
        transient_local: TRANSIENT_LOCAL durability (else VOLATILE).
        depth: KEEP_LAST depth.
    """

    reliable: bool = True
    transient_local: bool = False
    depth: int = 10

    def keyexpr(self) -> str:
        """``qos_to_keyexpr``: ``reliability:durability:history,depth:deadline:lifespan:
        liveliness`` with each default left empty (RELIABLE = 1, BEST_EFFORT = 2;
        TRANSIENT_LOCAL = 1, VOLATILE = 2) — ``::,10:,:,:,,`` for the default profile."""
        rel = "" if self.reliable else "2"
        dur = "1" if self.transient_local else ""
        return f"{rel}:{dur}:,{int(self.depth)}:,:,:,,"


def node_token(
    domain: int, zid: str, node_id: int, name: str, namespace: str = "/", enclave: str = "/"
) -> str:
    """The liveliness token of a node, e.g. ``@ros2_lv/0/<zid>/0/0/NN/%/%/listener``."""
    ns = mangle("/" + namespace.strip("/"))
    return (
        f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{node_id}/{NODE}/"
        f"{mangle(enclave)}/{ns}/{name}"
    )


def entity_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: str,
    node: str,
    topic: str,
    ros_type: str,
    type_hash: str,
    qos: Qos = Qos(),
    namespace: str = "/",
    enclave: str = "/",
) -> str:
    """The liveliness token of a publisher (``MP``) or subscription (``MS``).

    Raises:
        RosLinkError: another kind.
    """
    if kind not in (PUBLISHER, SUBSCRIPTION):
        raise RosLinkError(f"entity kind {kind!r}: expected {PUBLISHER!r} or {SUBSCRIPTION!r}")
    ns = mangle("/" + namespace.strip("/"))
    return (
        f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{entity_id}/{kind}/{mangle(enclave)}/"
        f"{ns}/{node}/{mangle(fully_qualified(topic, namespace))}/{dds_type_name(ros_type)}/"
        f"{type_hash}/{qos.keyexpr()}"
    )


def gid_of(token: str) -> bytes:
    """The 16-byte GID of the entity with liveliness token ``token`` (BLAKE2b-128)."""
    return hashlib.blake2b(token.encode(), digest_size=GID_SIZE).digest()


@dataclass(frozen=True)
class Attachment:
    """The 33-byte attachment of every sample.

    Attributes:
        sequence: the publisher's sequence number (from 1).
        timestamp_ns: source time, ns since the UNIX epoch.
        gid: the publisher's 16-byte GID.
    """

    sequence: int
    timestamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        """The wire bytes (raises RosLinkError for a GID that is not 16 bytes)."""
        if len(self.gid) != GID_SIZE:
            raise RosLinkError(f"attachment gid: {len(self.gid)} bytes, expected {GID_SIZE}")
        return _ATTACHMENT.pack(self.sequence, self.timestamp_ns, GID_SIZE, self.gid)

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        """Parse the wire bytes.

        Raises:
            RosLinkError: not 33 bytes, or a GID length other than 16.
        """
        if len(data) != ATTACHMENT_SIZE:
            raise RosLinkError(f"attachment: {len(data)} bytes, expected {ATTACHMENT_SIZE}")
        seq, stamp, n, gid = _ATTACHMENT.unpack(data)
        if n != GID_SIZE:
            raise RosLinkError(f"attachment gid length byte: {n}, expected {GID_SIZE}")
        return cls(seq, stamp, gid)


# --- sessions and the router ----------------------------------------------------------


def _host_port(endpoint: str) -> tuple[str, int]:
    """``tcp/HOST:PORT`` → (HOST, PORT); raises RosLinkError for anything else."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or not host or not port.isdigit():
        raise RosLinkError(f"endpoint {endpoint!r}: expected tcp/HOST:PORT")
    return host.strip("[]"), int(port)


def router_listening(endpoint: str, timeout: float = 0.2) -> bool:
    """Whether something accepts TCP connections at ``endpoint`` (``tcp/HOST:PORT``)."""
    host, port = _host_port(endpoint)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def _config(mode: str, connect: Sequence[str] = (), listen: Sequence[str] = ()) -> zenoh.Config:
    for e in (*connect, *listen):
        _host_port(e)
    conf: dict[str, object] = {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}},
        "connect": {"endpoints": list(connect)},
        "listen": {"endpoints": list(listen)},
    }
    if mode == "client":
        conf["listen"] = {"endpoints": []}
    conf["transport"] = {"link": {"tx": {"queue": {"size": {"data": TX_QUEUE_BATCHES}}}}}
    return zenoh.Config.from_json5(json.dumps(conf))


def start_router(listen: str = DEFAULT_ROUTER) -> zenoh.Session:
    """A Zenoh router session in this process, listening at ``listen``.

    Raises:
        RosLinkError: a malformed endpoint, or the port is taken / cannot be bound.
    """
    try:
        return zenoh.open(_config("router", listen=[listen]))
    except zenoh.ZError as err:
        raise RosLinkError(f"router at {listen}: cannot listen ({err})") from err


def open_session(connect: Sequence[str] = (DEFAULT_ROUTER,), mode: str = "client") -> zenoh.Session:
    """A session joined to the router(s) at ``connect``: a ``client`` (all its traffic
    through them) or a ``peer`` (rmw_zenoh's mode: it listens on a free port — of the
    loopback if every router is local — and, introduced by the router's gossip, links
    to the other peers directly).

    Raises:
        RosLinkError: a malformed endpoint or mode, or no router answers there.
    """
    if mode not in SESSION_MODES:
        raise RosLinkError(f"session mode {mode!r}: expected one of {', '.join(SESSION_MODES)}")
    listen: list[str] = []
    if mode == "peer":
        local = all(_host_port(e)[0] in ("127.0.0.1", "localhost", "::1") for e in connect)
        listen = ["tcp/127.0.0.1:0" if local else "tcp/0.0.0.0:0"]
    try:
        return zenoh.open(_config(mode, connect=connect, listen=listen))
    except zenoh.ZError as err:
        raise RosLinkError(f"router at {', '.join(connect)}: cannot connect ({err})") from err


# --- nodes, publishers, subscriptions ------------------------------------------------

#: A subscription's callback: the CDR payload and the sample's attachment (None if the
#: sample had none or a malformed one).
Callback = Callable[[bytes, Attachment | None], None]


class Publisher:
    """A ROS 2 publisher on rmw_zenoh: a Zenoh publisher plus its ``MP`` token.

    Each :meth:`put` sends the CDR bytes with the attachment (sequence from 1, the wall
    clock in ns, this publisher's GID).
    """

    def __init__(self, node: Node, topic: str, ros_type: str, type_hash: str, qos: Qos) -> None:
        self.topic, self.key, self.token = node.entity(PUBLISHER, topic, ros_type, type_hash, qos)
        self.gid = gid_of(self.token)
        self._seq = 0
        self._lock = threading.Lock()
        self._pub = node.session.declare_publisher(
            self.key,
            congestion_control=zenoh.CongestionControl.DROP,
            express=True,
        )
        self._live = node.session.liveliness().declare_token(self.token)

    @property
    def matched(self) -> bool:
        """Whether a subscriber of this key is known to the network (Zenoh's matching
        status): samples put now reach someone."""
        status: object = self._pub.matching_status  # a MatchingStatus (the stubs say bool)
        return bool(getattr(status, "matching", status))

    def put(self, cdr: bytes) -> Attachment:
        """Publish one serialised message; returns the attachment it carried."""
        with self._lock:
            self._seq += 1
            seq, stamp = self._seq, time.time_ns()
            # packed here, not by Attachment.encode: ~15 µs less a put (cold, on the chain)
            self._pub.put(cdr, attachment=_ATTACHMENT.pack(seq, stamp, GID_SIZE, self.gid))
        return Attachment(seq, stamp, self.gid)

    def close(self) -> None:
        """Undeclare the publisher and its token."""
        self._live.undeclare()
        self._pub.undeclare()


class SequenceGaps:
    """What a subscription knows of the samples it never got: every publisher numbers
    its samples from 1 in their attachment (:class:`Attachment`), so a jump from ``n``
    to ``m > n + 1`` in one publisher's (GID's) numbers is ``m - n - 1`` samples lost on
    the way — dropped by the publisher's congested link queue or by the network —, not
    ones the subscriber passed over. Counted from each publisher's first sample seen
    (one that was publishing before this subscription matched it misses nothing).
    Thread-safe (Zenoh's receiving threads count).

    Attributes:
        received: samples counted.
        lost: samples missing from the publishers' sequences (transport loss).
    """

    def __init__(self) -> None:
        self.received = 0
        self.lost = 0
        self._last: dict[bytes, int] = {}
        self._lock = threading.Lock()

    def count(self, attachment: Attachment | None) -> None:
        """Count one sample by its attachment (None: none or a malformed one — counted
        as received, with no sequence to compare)."""
        with self._lock:
            self.received += 1
            if attachment is None:
                return
            seq, last = attachment.sequence, self._last.get(attachment.gid)
            if last is None:  # a publisher's first sample here: what came before it
                self._last[attachment.gid] = seq  # was not meant for this subscription
            elif seq > last:  # an older one (reordered, repeated) neither adds nor fills
                self.lost += seq - last - 1
                self._last[attachment.gid] = seq

    def __str__(self) -> str:
        return f"{self.received} received, {self.lost} lost in transport (sequence gaps)"


def _attachment_of(sample: zenoh.Sample) -> Attachment | None:
    """A sample's attachment; None if it has none or a malformed one."""
    if sample.attachment is None:
        return None
    try:
        return Attachment.decode(sample.attachment.to_bytes())
    except RosLinkError:
        return None


class Subscription:
    """A ROS 2 subscription on rmw_zenoh: a Zenoh subscriber plus its ``MS`` token; its
    :attr:`gaps` count the samples that came and those its publishers' sequences miss."""

    def __init__(
        self, node: Node, topic: str, ros_type: str, type_hash: str, callback: Callback, qos: Qos
    ) -> None:
        self.topic, self.key, self.token = node.entity(
            SUBSCRIPTION, topic, ros_type, type_hash, qos
        )

        self.gaps = SequenceGaps()

        def on_sample(sample: zenoh.Sample) -> None:
            att = _attachment_of(sample)
            self.gaps.count(att)
            callback(sample.payload.to_bytes(), att)

        handler = zenoh.handlers.Callback(on_sample, indirect=not DIRECT_CALLBACKS)
        self._sub = node.session.declare_subscriber(self.key, handler)
        self._live = node.session.liveliness().declare_token(self.token)

    def close(self) -> None:
        """Undeclare the subscriber and its token."""
        self._live.undeclare()
        self._sub.undeclare()


class QueuedSubscription:
    """A ROS 2 subscription whose samples wait in a Zenoh FIFO channel for the node's own
    thread: :meth:`receive` blocks for the next payload (None once the subscription is
    closed), :meth:`waiting` takes those that came meanwhile. A node that fell behind
    handles its backlog as one chunk, and Zenoh's receiving thread never takes the GIL
    (a callback's hand-off to a thread through a condition costs a GIL round on each
    side). A full channel (:data:`QUEUE_DEPTH` samples) holds Zenoh's receiving thread back
    rather than dropping one. :attr:`gaps` counts the samples taken (by the thread that
    takes them) and those missing from their publishers' sequences."""

    def __init__(
        self, node: Node, topic: str, ros_type: str, type_hash: str, qos: Qos, depth: int
    ) -> None:
        self.topic, self.key, self.token = node.entity(
            SUBSCRIPTION, topic, ros_type, type_hash, qos
        )
        self._sub = node.session.declare_subscriber(self.key, zenoh.handlers.FifoChannel(depth))
        self._rx = self._sub.handler  # its own object: recv() on it while close() undeclares
        self.gaps = SequenceGaps()
        self._live = node.session.liveliness().declare_token(self.token)

    def receive(self) -> bytes | None:
        """The next sample's CDR payload, waiting for it; None once closed."""
        try:
            sample = self._rx.recv()
        except zenoh.ZError:  # "channel is empty and closed"
            return None
        self.gaps.count(_attachment_of(sample))
        return sample.payload.to_bytes()

    def waiting(self) -> list[bytes]:
        """The payloads queued now (none: empty), without waiting."""
        out = []
        try:
            while (sample := self._rx.try_recv()) is not None:
                self.gaps.count(_attachment_of(sample))
                out.append(sample.payload.to_bytes())
        except zenoh.ZError:
            pass
        return out

    def close(self) -> None:
        """Undeclare the subscriber (a :meth:`receive` under way returns None) and its
        token."""
        self._live.undeclare()
        self._sub.undeclare()


#: Samples a :class:`QueuedSubscription` holds (2 s of a 500 Hz stream).
QUEUE_DEPTH = 1000


class Node:
    """A ROS 2 node on a Zenoh session: its ``NN`` token and its entities.

    Args:
        session: an open Zenoh session (the node does not own it).
        name: node name.
        domain: ROS domain id (``ROS_DOMAIN_ID``).
        namespace: ROS namespace (``/`` for none).
        node_id: the node's id within the session (its context).
    """

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        domain: int = 0,
        namespace: str = "/",
        node_id: int = 0,
    ) -> None:
        if not name or not all(c.isalnum() or c == "_" for c in name):
            raise RosLinkError(f"node name {name!r}: letters, digits and _ only")
        self.session = session
        self.name = name
        self.domain = int(domain)
        self.namespace = "/" + namespace.strip("/")
        self.node_id = int(node_id)
        self.zid = str(session.info.zid())
        self.token = node_token(self.domain, self.zid, self.node_id, name, self.namespace)
        self._ids = itertools.count(self.node_id + 1)
        self._entities: list[Publisher | Subscription | QueuedSubscription] = []
        self._live = session.liveliness().declare_token(self.token)

    def entity(
        self, kind: str, topic: str, ros_type: str, type_hash: str, qos: Qos
    ) -> tuple[str, str, str]:
        """A new entity of this node: its fully qualified topic, data key and token."""
        fq = fully_qualified(topic, self.namespace)
        key = topic_key(self.domain, topic, ros_type, type_hash, self.namespace)
        token = entity_token(
            self.domain,
            self.zid,
            self.node_id,
            next(self._ids),
            kind,
            self.name,
            topic,
            ros_type,
            type_hash,
            qos,
            self.namespace,
        )
        return fq, key, token

    def publisher(self, topic: str, ros_type: str, type_hash: str, qos: Qos = Qos()) -> Publisher:
        """Declare a publisher on ``topic`` of ``ros_type`` (hash ``RIHS01_…``)."""
        pub = Publisher(self, topic, ros_type, type_hash, qos)
        self._entities.append(pub)
        return pub

    def subscription(
        self, topic: str, ros_type: str, type_hash: str, callback: Callback, qos: Qos = Qos()
    ) -> Subscription:
        """Declare a subscription; ``callback(cdr, attachment)`` runs on Zenoh's thread."""
        sub = Subscription(self, topic, ros_type, type_hash, callback, qos)
        self._entities.append(sub)
        return sub

    def queued_subscription(
        self,
        topic: str,
        ros_type: str,
        type_hash: str,
        qos: Qos = Qos(),
        depth: int = QUEUE_DEPTH,
    ) -> QueuedSubscription:
        """Declare a subscription whose samples the node's own thread takes."""
        sub = QueuedSubscription(self, topic, ros_type, type_hash, qos, depth)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare every entity and the node's token (the session stays open)."""
        for e in reversed(self._entities):
            e.close()
        self._entities.clear()
        self._live.undeclare()


def graph(session: zenoh.Session, domain: int = 0, timeout: float = 0.5) -> list[str]:
    """Every liveliness token of ``domain`` the network knows now (the ROS graph)."""
    out = []
    for reply in session.liveliness().get(f"{ADMIN_SPACE}/{int(domain)}/**", timeout=timeout):
        if reply.ok is not None:
            out.append(str(reply.ok.key_expr))
    return out


def entities_on(tokens: Sequence[str], kind: str, topic: str) -> list[str]:
    """The tokens of kind ``kind`` (``MP``/``MS``) on the fully qualified ``topic``."""
    chunk = mangle(topic)
    out = []
    for tok in tokens:
        parts = tok.split("/")
        if len(parts) >= 13 and parts[5] == kind and parts[9] == chunk:
            out.append(tok)
    return out


__all__ = [
    "ADMIN_SPACE",
    "ATTACHMENT_SIZE",
    "DEFAULT_ROUTER",
    "SESSION_MODES",
    "Attachment",
    "Callback",
    "Node",
    "Publisher",
    "Qos",
    "QueuedSubscription",
    "SequenceGaps",
    "Subscription",
    "entities_on",
    "entity_token",
    "fully_qualified",
    "gid_of",
    "graph",
    "mangle",
    "node_token",
    "open_session",
    "router_listening",
    "start_router",
    "topic_key",
]
