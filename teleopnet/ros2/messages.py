"""The ROS 2 messages the bridge speaks: type hashes and CDR, both from ``rosbags``.

``rosbags`` (pure Python) carries the message definitions of each ROS 2 distribution and computes
their REP-2016 type hashes (``RIHS01_<sha256 hex>``) and their CDR (XCDR1, little-endian, with the
4-byte encapsulation header rmw_zenoh's payloads carry: ``docs/design.md`` of ros2/rmw_zenoh,
"Serialization/Deserialization"). The store is Kilted's; Jazzy's definitions of these types, and so
their hashes, are the same (tests/ros2/test_golden.py holds both).

Nothing here is hand-written CDR: :func:`encode` and :func:`decode` are rosbags'. A received
payload is capped at :data:`MAX_CDR_BYTES` before rosbags reads it; anything rosbags refuses is a
:class:`Ros2InputError` of reason ``cdr``. These are the reference: the hot paths (JointState both
ways, Float64MultiArray, WrenchStamped) use ``teleopnet.ros2.cdr``, whose bytes and refusals
tests/ros2/test_cdr.py checks against these.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError, WireError

__all__ = [
    "DIAGNOSTIC_ARRAY",
    "FLOAT64_MULTI_ARRAY",
    "JOINT_STATE",
    "MAX_CDR_BYTES",
    "POSE_STAMPED",
    "TYPES",
    "WRENCH_STAMPED",
    "Ros2InputError",
    "decode",
    "diagnostic_array",
    "encode",
    "float64_multi_array",
    "joint_state",
    "msg_files",
    "pose_stamped",
    "type_hash",
    "wrench_stamped",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
TYPES = (JOINT_STATE, POSE_STAMPED, WRENCH_STAMPED, FLOAT64_MULTI_ARRAY, DIAGNOSTIC_ARRAY)
#: a received payload larger than this is refused unread (a 64-joint JointState is ~3.6 kB)
MAX_CDR_BYTES = 65536


class Ros2InputError(WireError):
    """A sample from ROS 2 cannot be used; ``reason`` names why (the bridge counts them)."""


@cache
def store() -> Any:
    """rosbags' typestore of ROS 2 Kilted (one-line error when the ``ros2`` extra is missing)."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError("the ROS 2 bridge needs rosbags: pip install 'teleopnet[ros2]'"
                          ) from None
    return get_typestore(Stores.ROS2_KILTED)


@cache
def type_hash(ros_type: str) -> str:
    """REP-2016's ``RIHS01_<hex>`` of ``ros_type``."""
    return str(store().hash_rihs01(ros_type))


def encode(msg: Any, ros_type: str) -> bytes:
    """The CDR bytes (encapsulation header included) of a rosbags message object."""
    return bytes(store().serialize_cdr(msg, ros_type))


def decode(data: bytes, ros_type: str) -> Any:
    """The rosbags message object of CDR ``data``; :class:`Ros2InputError` if it is not one."""
    if len(data) > MAX_CDR_BYTES:
        raise Ros2InputError("too_large", f"{ros_type} of {len(data)} bytes, more than "
                                          f"{MAX_CDR_BYTES}")
    try:
        return store().deserialize_cdr(data, ros_type)
    except Exception as e:  # rosbags' SerdeError, struct.error, IndexError, UnicodeError ...
        text = " ".join(str(e).split())[:80]
        raise Ros2InputError("cdr", f"not the CDR of a {ros_type} ({type(e).__name__}: "
                                    f"{text})") from None


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = store().types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec,
                                                                            nanosec=nsec),
                                    frame_id=frame_id)


def _f64(v: Iterable[float]) -> np.ndarray:
    return np.asarray(list(v), dtype=np.float64)


def joint_state(stamp_ns: int, names: Sequence[str], position: Iterable[float],
                velocity: Iterable[float] = (), effort: Iterable[float] = (),
                frame_id: str = "") -> bytes:
    """``sensor_msgs/JointState``: rad, rad/s, N·m per named joint."""
    msg = store().types[JOINT_STATE](header=_header(stamp_ns, frame_id), name=list(names),
                                     position=_f64(position), velocity=_f64(velocity),
                                     effort=_f64(effort))
    return encode(msg, JOINT_STATE)


def wrench_stamped(stamp_ns: int, frame_id: str, force: Sequence[float],
                   torque: Sequence[float] = (0.0, 0.0, 0.0)) -> bytes:
    """``geometry_msgs/WrenchStamped``: force in N, torque in N·m, in ``frame_id``."""
    t = store().types
    v3 = t["geometry_msgs/msg/Vector3"]
    wrench = t["geometry_msgs/msg/Wrench"](force=v3(x=float(force[0]), y=float(force[1]),
                                                    z=float(force[2])),
                                           torque=v3(x=float(torque[0]), y=float(torque[1]),
                                                     z=float(torque[2])))
    return encode(t[WRENCH_STAMPED](header=_header(stamp_ns, frame_id), wrench=wrench),
                  WRENCH_STAMPED)


def pose_stamped(stamp_ns: int, frame_id: str, position: Sequence[float],
                 orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> bytes:
    """``geometry_msgs/PoseStamped``: position in m, orientation a quaternion x, y, z, w."""
    t = store().types
    p = t["geometry_msgs/msg/Point"](x=float(position[0]), y=float(position[1]),
                                     z=float(position[2]))
    q = t["geometry_msgs/msg/Quaternion"](x=float(orientation[0]), y=float(orientation[1]),
                                          z=float(orientation[2]), w=float(orientation[3]))
    pose = t["geometry_msgs/msg/Pose"](position=p, orientation=q)
    return encode(t[POSE_STAMPED](header=_header(stamp_ns, frame_id), pose=pose), POSE_STAMPED)


def float64_multi_array(data: Iterable[float]) -> bytes:
    """``std_msgs/Float64MultiArray`` with an empty layout (what an effort
    ``ForwardCommandController`` takes on ``/<controller>/commands``)."""
    t = store().types
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return encode(t[FLOAT64_MULTI_ARRAY](layout=layout, data=_f64(data)), FLOAT64_MULTI_ARRAY)


def diagnostic_array(stamp_ns: int,
                     statuses: Iterable[tuple[int, str, str, str, Sequence[tuple[str, str]]]]
                     ) -> bytes:
    """``diagnostic_msgs/DiagnosticArray``: one ``DiagnosticStatus`` per ``(level, name,
    message, hardware_id, [(key, value), ...])`` (``level`` 0 OK, 1 WARN, 2 ERROR, 3 STALE)."""
    t = store().types
    status_t, kv = t["diagnostic_msgs/msg/DiagnosticStatus"], t["diagnostic_msgs/msg/KeyValue"]
    status = [status_t(level=int(level), name=name, message=message, hardware_id=hw,
                       values=[kv(key=k, value=v) for k, v in values])
              for level, name, message, hw, values in statuses]
    return encode(t[DIAGNOSTIC_ARRAY](header=_header(stamp_ns, ""), status=status),
                  DIAGNOSTIC_ARRAY)


def msg_files(types: Iterable[str] = TYPES) -> dict[str, str]:
    """The ``.msg`` definitions of ``types`` and of every type they use, by relative path
    (``sensor_msgs/msg/JointState.msg``): what tools that read ``.msg`` files need offline."""
    out: dict[str, str] = {}
    for name in types:
        text, _ = store().generate_msgdef(name, ros_version=2)
        sections = text.split("=" * 80 + "\n")
        out[f"{name}.msg"] = sections[0]
        for sec in sections[1:]:
            head, _, body = sec.partition("\n")
            dep = head.removeprefix("MSG: ")
            pkg, _, typ = dep.partition("/")
            out[f"{pkg}/msg/{typ}.msg"] = body
    return out


def write_msg_files(folder: Path, types: Iterable[str] = TYPES) -> Path:
    """Write :func:`msg_files` under ``folder``; returns ``folder``."""
    for rel, text in msg_files(types).items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return folder
