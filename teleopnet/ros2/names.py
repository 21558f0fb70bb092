"""rmw_zenoh's names on Zenoh: the domain id, ROS names, topic key expressions, liveliness tokens
and their QoS field.

Specification: ``docs/design.md`` of ros2/rmw_zenoh (Jazzy ≥ 0.2 and Kilted, zenoh 1.x):

- "Topic and Service name mapping to Zenoh key expressions": a topic's key is
  ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>``, the name without its leading
  ``/`` (namespaces stay ``/`` levels), the type as DDS declares it
  (``std_msgs::msg::dds_::String_``), the hash REP-2016's ``RIHS01_<hex>``. Its example
  ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c74…1a18`` is a test vector.
- "Graph Cache": a node's liveliness token is
  ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<mangled_enclave>/<mangled_namespace>/<node_name>``
  and a publisher's or subscription's
  ``@ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/MP|MS/<mangled_enclave>/<mangled_namespace>/<node_name>/<mangled_qualified_name>/<type_name>/<type_hash>/<qos>``;
  a mangled name has every ``/`` replaced by ``%`` (an unset enclave or the root namespace is
  ``%``). ``<session_id>`` is the Zenoh session id as a string.
- The ``<qos>`` field is ``qos_to_keyexpr`` (design.md names it; rmw_zenoh_cpp's
  ``liveliness_utils.cpp``): ``reliability:durability:history,depth:deadline_s,deadline_ns:
  lifespan_s,lifespan_ns:liveliness,lease_s,lease_ns``, every value left empty where it equals
  rmw_zenoh's default (reliable, volatile, keep-last, depth 42, infinite durations, automatic
  liveliness), the numbers those of ``rmw_qos_profile_t``'s enums. design.md's examples
  (``::,10:,:,:,,`` for a depth-10 subscription) are test vectors.

``ROS_DOMAIN_ID`` (environment) is the domain unless a flag gives one (:func:`domain_id`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from teleopnet.errors import ConfigError

__all__ = [
    "ADMIN_SPACE",
    "BEST_EFFORT",
    "KEEP_LAST",
    "PUBLISHER",
    "SUBSCRIPTION",
    "TELEOP_QOS",
    "VOLATILE",
    "Entity",
    "Qos",
    "dds_type",
    "domain_id",
    "entity_token",
    "mangle",
    "namespace",
    "node_token",
    "parse_token",
    "qualify",
    "ros_type",
    "topic_key",
]

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, "SS", "SC")

# rmw_qos_profile_t's enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1
#: RMW_DURATION_INFINITE as (sec, nsec)
INFINITE = (9223372036, 854775807)

_TOKEN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)$")
_DDS_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)::msg::dds_::([A-Z][A-Za-z0-9]*)_$")
MAX_DOMAIN_ID = 232  # the largest id DDS maps to ports; rmw_zenoh accepts it too


def domain_id(value: str | int | None = None) -> int:
    """The ROS domain: ``value`` if given, else ``ROS_DOMAIN_ID``, else 0 (one-line error on a
    bad one)."""
    src = "--domain-id"
    if value is None:
        value = os.environ.get("ROS_DOMAIN_ID", "").strip() or "0"
        src = "ROS_DOMAIN_ID"
    text = str(value)
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise ConfigError(f"{src} {text!r}: a ROS domain id is an integer in [0, {MAX_DOMAIN_ID}]")
    return int(text)


def _check_tokens(name: str, what: str) -> list[str]:
    parts = name.strip("/").split("/") if name.strip("/") else []
    if "//" in name or any(not _TOKEN_RE.match(p) for p in parts):
        raise ConfigError(f"{what} {name!r}: a ROS name is '/'-separated tokens of letters, "
                          "digits and '_', none starting with a digit")
    return parts


def namespace(ns: str) -> str:
    """``ns`` as a ROS namespace: absolute, no trailing ``/`` (``/`` is the root)."""
    return "/" + "/".join(_check_tokens(ns, "namespace"))


def qualify(ns: str, name: str) -> str:
    """The fully qualified name of the relative topic ``name`` in namespace ``ns``."""
    parts = _check_tokens(namespace(ns), "namespace") + _check_tokens(name, "topic")
    if not parts:
        raise ConfigError(f"topic {name!r}: empty")
    return "/" + "/".join(parts)


def dds_type(ros_type_name: str) -> str:
    """``sensor_msgs/msg/JointState`` → ``sensor_msgs::msg::dds_::JointState_``."""
    m = _TYPE_RE.match(ros_type_name)
    if m is None:
        raise ConfigError(f"message type {ros_type_name!r}: expected <package>/msg/<Type>")
    return f"{m[1]}::msg::dds_::{m[2]}_"


def ros_type(dds_type_name: str) -> str | None:
    """The inverse of :func:`dds_type`, or None for a name that is not a message type."""
    m = _DDS_RE.match(dds_type_name)
    return None if m is None else f"{m[1]}/msg/{m[2]}"


def topic_key(domain: int, fq_topic: str, ros_type_name: str, type_hash: str) -> str:
    """``<domain_id>/<fully_qualified_name without its leading />/<type_name>/<type_hash>``."""
    return f"{domain}/{fq_topic.strip('/')}/{dds_type(ros_type_name)}/{type_hash}"


def mangle(name: str) -> str:
    """Every ``/`` of ``name`` replaced by ``%``; an empty name is ``%``."""
    return name.replace("/", "%") or "%"


@dataclass(frozen=True)
class Qos:
    """The QoS of an endpoint, as much of ``rmw_qos_profile_t`` as the token carries; durations
    are (sec, nsec), :data:`INFINITE` by default."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = INFINITE

    def encode(self) -> str:
        """``qos_to_keyexpr``: each value empty where it equals rmw_zenoh's default."""
        d = _DEFAULT

        def f(v: int, dv: int) -> str:
            return "" if v == dv else str(v)

        return ":".join((
            f(self.reliability, d.reliability), f(self.durability, d.durability),
            f"{f(self.history, d.history)},{f(self.depth, d.depth)}",
            f"{f(self.deadline[0], d.deadline[0])},{f(self.deadline[1], d.deadline[1])}",
            f"{f(self.lifespan[0], d.lifespan[0])},{f(self.lifespan[1], d.lifespan[1])}",
            f"{f(self.liveliness, d.liveliness)},{f(self.lease[0], d.lease[0])},"
            f"{f(self.lease[1], d.lease[1])}"))

    @classmethod
    def decode(cls, text: str) -> Qos | None:
        """``keyexpr_to_qos``: None when ``text`` is not a QoS field."""
        parts = text.split(":")
        if len(parts) != 6:
            return None
        sub = [p.split(",") for p in parts[2:]]
        if [len(s) for s in sub] != [2, 2, 2, 3]:
            return None
        vals = [parts[0], parts[1], *sub[0], *sub[1], *sub[2], *sub[3]]
        if any(v and not v.isdigit() for v in vals):
            return None
        d = _DEFAULT
        dflt = [d.reliability, d.durability, d.history, d.depth, *d.deadline, *d.lifespan,
                d.liveliness, *d.lease]
        n = [int(v) if v else dv for v, dv in zip(vals, dflt, strict=True)]
        return cls(n[0], n[1], n[2], n[3], (n[4], n[5]), (n[6], n[7]), n[8], (n[9], n[10]))


_DEFAULT = Qos()
#: the bridge's endpoints: a late sample is worth nothing (best effort, depth 1, volatile)
TELEOP_QOS = Qos(reliability=BEST_EFFORT, durability=VOLATILE, history=KEEP_LAST, depth=1)


def node_token(domain: int, zid: str, node_id: int, ns: str, node: str, enclave: str = ""
               ) -> str:
    """A node's liveliness token (``NN``)."""
    return (f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{node_id}/{NODE}/{mangle(enclave)}/"
            f"{mangle(namespace(ns))}/{node}")


def entity_token(domain: int, zid: str, node_id: int, entity_id: int, kind: str, ns: str,
                 node: str, fq_topic: str, ros_type_name: str, type_hash: str, qos: Qos,
                 enclave: str = "") -> str:
    """A publisher's (``MP``) or subscription's (``MS``) liveliness token."""
    return (f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{entity_id}/{kind}/{mangle(enclave)}/"
            f"{mangle(namespace(ns))}/{node}/{mangle(fq_topic)}/{dds_type(ros_type_name)}/"
            f"{type_hash}/{qos.encode()}")


@dataclass(frozen=True)
class Entity:
    """One parsed liveliness token of the ROS 2 graph (``topic`` etc. None for a node)."""

    domain: int
    zid: str
    node_id: str
    entity_id: str
    kind: str
    namespace: str
    node: str
    topic: str | None = None
    type: str | None = None
    type_hash: str | None = None
    qos: Qos | None = None


def _demangle(s: str) -> str:
    return s.replace("%", "/")


def parse_token(key: str) -> Entity | None:
    """The entity of a liveliness token key, or None when it is not one of rmw_zenoh's (graph
    discovery of other nodes)."""
    p = str(key).split("/")
    if len(p) < 9 or p[0] != ADMIN_SPACE or not p[1].isdigit() or p[5] not in _KINDS:
        return None
    if any(not x for x in p):
        return None
    ns = _demangle(p[7])
    if p[5] == NODE:
        return Entity(int(p[1]), p[2], p[3], p[4], p[5], ns, _demangle(p[8])) \
            if len(p) == 9 else None
    if len(p) != 13:
        return None
    qos = Qos.decode(p[12])
    if qos is None:
        return None
    return Entity(int(p[1]), p[2], p[3], p[4], p[5], ns, _demangle(p[8]), _demangle(p[9]),
                  ros_type(p[10]) or p[10], p[11], qos)
