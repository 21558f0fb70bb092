"""A ROS 2 node made of plain Zenoh entities, as rmw_zenoh makes one (``docs/design.md`` of
ros2/rmw_zenoh, "Nodes", "Publishers", "Subscriptions", "Graph Cache").

:class:`Node` declares its ``NN`` liveliness token; :meth:`Node.publisher` a Zenoh publisher on
the topic's key with its ``MP`` token, and every :meth:`Publisher.put` carries the 33-byte
attachment; :meth:`Node.subscription` a Zenoh subscriber with its ``MS`` token. The keys and
tokens are :mod:`teleopnet.ros2.names`'.

QoS on Zenoh (issue #314 of rmw_zenoh: small messages at a high rate suffer from batching): every
publisher here is ``express`` (no batching), ``CongestionControl.DROP`` and best effort, and its
token says best effort, volatile, keep-last depth 1 (:data:`~teleopnet.ros2.names.TELEOP_QOS`).

A subscription listens on ``<domain>/<topic>/*/*``, every type, so that a publisher of the wrong
type or type hash on the topic is seen and counted (``type``, ``type_hash``) instead of passing
unnoticed; samples go to a ring (the oldest dropped first) drained by :meth:`Subscription.drain`
from the caller's thread, never worked on in a Zenoh callback. With ``wake`` (an event) the ring
is a bounded deque filled by a callback that only appends and sets the event, so that a loop
can block until a sample arrives (the plant bridge ticks on the robot's joint states).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Iterator
from typing import Any

import zenoh

from teleopnet.errors import ConfigError
from teleopnet.ros2 import names
from teleopnet.ros2.attachment import ATTACHMENT, GID_BYTES, decode_attachment, gid_of
from teleopnet.ros2.messages import MAX_CDR_BYTES, Ros2InputError, type_hash
from teleopnet.transport import TransportError, close_quietly

__all__ = ["ROS2_QOS", "Node", "Publisher", "Subscription"]

#: the Zenoh side of TELEOP_QOS
ROS2_QOS: dict[str, Any] = {
    "express": True,
    "congestion_control": zenoh.CongestionControl.DROP,
    "reliability": zenoh.Reliability.BEST_EFFORT,
}


class Publisher:
    """One ROS 2 publisher: a Zenoh publisher and its ``MP`` token; :meth:`put` CDR bytes."""

    def __init__(self, zs: zenoh.Session, key: str, token: str) -> None:
        self.key = key
        self.token_key = token
        self.gid = gid_of(token)  # GID_BYTES long
        self.seq = 1  # rmw_zenoh's first sequence number (attachment.py)
        self.pub = zs.declare_publisher(key, **ROS2_QOS)
        self.token = zs.liveliness().declare_token(token)
        # what each put calls, bound once (the attachment is encode_attachment's bytes)
        self._put = self.pub.put
        self._attach = ATTACHMENT.pack

    def put(self, cdr: bytes) -> None:
        """Publish one message, with the attachment (sequence number, now, GID)."""
        seq = self.seq
        self.seq = seq + 1
        self._put(cdr, attachment=self._attach(seq, time.time_ns(), GID_BYTES, self.gid))

    def close(self) -> None:
        close_quietly(self.token, self.pub)


class Subscription:
    """One ROS 2 subscription of ``ros_type`` on ``fq_topic``; :meth:`drain` what arrived."""

    def __init__(self, zs: zenoh.Session, domain: int, fq_topic: str, ros_type: str,
                 token: str, ring: int, wake: threading.Event | None = None) -> None:
        self.ros_type = ros_type
        self.dds_type = names.dds_type(ros_type)
        self.type_hash = type_hash(ros_type)
        self.key = names.topic_key(domain, fq_topic, ros_type, self.type_hash)
        self.listen_key = f"{domain}/{fq_topic.strip('/')}/*/*"
        self.token_key = token
        self.wake = wake
        self._ring: deque[Any] = deque(maxlen=ring)
        self.sub: Any
        if wake is None:
            self.sub = zs.declare_subscriber(self.listen_key, zenoh.handlers.RingChannel(ring))
        else:
            self.sub = zs.declare_subscriber(self.listen_key, self._on_sample)
        self.token = zs.liveliness().declare_token(token)

    def _on_sample(self, sample: Any) -> None:
        """(Zenoh thread) keep the sample, wake the loop; nothing else runs here."""
        self._ring.append(sample)
        if self.wake is not None:
            self.wake.set()

    def check(self, sample: Any) -> bytes:
        """The CDR payload of ``sample`` if it is one of this topic's messages from an rmw_zenoh
        publisher; :class:`~teleopnet.errors.WireError` (``type``, ``type_hash``,
        ``no_attachment``, ``bad_attachment``, ``too_large``) otherwise."""
        parts = str(sample.key_expr).rsplit("/", 2)
        dds, got_hash = (parts[1], parts[2]) if len(parts) == 3 else ("", "")
        if dds != self.dds_type:
            raise Ros2InputError("type", f"a {names.ros_type(dds) or dds} on a topic of "
                                         f"{self.ros_type}")
        if got_hash != self.type_hash:
            raise Ros2InputError("type_hash", f"type hash {got_hash[:20]}... of {self.ros_type}"
                                              f", expected {self.type_hash[:20]}... (another "
                                              "definition of the type)")
        att = sample.attachment
        decode_attachment(None if att is None else att.to_bytes())
        payload = bytes(sample.payload.to_bytes())
        if len(payload) > MAX_CDR_BYTES:
            raise Ros2InputError("too_large", f"{self.ros_type} of {len(payload)} bytes, more "
                                              f"than {MAX_CDR_BYTES}")
        return payload

    def drain(self) -> Iterator[Any]:
        """The samples received since the last call (never blocks)."""
        if self.wake is not None:
            ring = self._ring
            while ring:
                yield ring.popleft()
            return
        s = self.sub.try_recv()
        while s is not None:
            yield s
            s = self.sub.try_recv()

    def close(self) -> None:
        close_quietly(self.token, self.sub)


class Node:
    """A ROS 2 node ``name`` in namespace ``ns`` on domain ``domain``, on Zenoh session ``zs``."""

    def __init__(self, zs: zenoh.Session, name: str, ns: str, domain: int) -> None:
        if "/" in name:
            raise ConfigError(f"node name {name!r}: one ROS name token, no '/'")
        names.qualify("/", name)  # letters, digits, '_'
        self.zs = zs
        self.name = name
        self.ns = names.namespace(ns)
        self.domain = domain
        self.zid = str(zs.info.zid())
        self.node_id = 0
        self._next = 1
        self.entities: list[Publisher | Subscription] = []
        self.token_key = names.node_token(domain, self.zid, self.node_id, self.ns, name)
        self.token: Any = None
        try:
            self.token = zs.liveliness().declare_token(self.token_key)
        except zenoh.ZError as e:
            raise TransportError(f"cannot declare the node's token: {e}") from None

    def _entity_token(self, kind: str, fq_topic: str, ros_type: str) -> str:
        eid, self._next = self._next, self._next + 1
        return names.entity_token(self.domain, self.zid, self.node_id, eid, kind, self.ns,
                                  self.name, fq_topic, ros_type, type_hash(ros_type),
                                  names.TELEOP_QOS)

    def publisher(self, topic: str, ros_type: str) -> Publisher:
        """A publisher of ``ros_type`` on ``topic`` (relative to the node's namespace)."""
        fq = names.qualify(self.ns, topic)
        key = names.topic_key(self.domain, fq, ros_type, type_hash(ros_type))
        try:
            p = Publisher(self.zs, key, self._entity_token(names.PUBLISHER, fq, ros_type))
        except zenoh.ZError as e:
            raise TransportError(f"cannot declare a publisher on {key}: {e}") from None
        self.entities.append(p)
        return p

    def subscription(self, topic: str, ros_type: str, ring: int = 8,
                     wake: threading.Event | None = None) -> Subscription:
        """A subscription of ``ros_type`` on ``topic`` (relative to the node's namespace);
        ``wake``: set at each sample (module doc)."""
        fq = names.qualify(self.ns, topic)
        try:
            s = Subscription(self.zs, self.domain, fq, ros_type,
                             self._entity_token(names.SUBSCRIPTION, fq, ros_type), ring, wake)
        except zenoh.ZError as e:
            raise TransportError(f"cannot declare a subscription on {fq}: {e}") from None
        self.entities.append(s)
        return s

    def graph(self, timeout_s: float = 1.0) -> list[names.Entity]:
        """The entities of this domain's graph, from their liveliness tokens (ours too)."""
        out = []
        for reply in self.zs.liveliness().get(f"{names.ADMIN_SPACE}/{self.domain}/**",
                                              timeout=timeout_s):
            if reply.ok is not None:
                e = names.parse_token(str(reply.ok.key_expr))
                if e is not None:
                    out.append(e)
        return out

    def close(self) -> None:
        for e in reversed(self.entities):
            e.close()
        self.entities.clear()
        close_quietly(self.token)
        self.token = None
