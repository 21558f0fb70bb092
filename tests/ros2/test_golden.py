"""Golden vectors of the rmw_zenoh conventions (teleopnet.ros2): the examples of rmw_zenoh's
docs/design.md (keys, tokens, QoS fields), the RIHS01 type hashes of the types used, the 33-byte
attachment, and the CDR bytes of each message (rosbags' and, for the hot types, the hand path's
of teleopnet.ros2.cdr), against an encoder written here from the CDR rules (XCDR1
little-endian, alignment counted from the end of the 4-byte encapsulation header)."""

from __future__ import annotations

import struct

import pytest

pytest.importorskip("rosbags")

from teleopnet.errors import ConfigError
from teleopnet.ros2 import cdr, messages, names
from teleopnet.ros2.attachment import (
    ATTACHMENT_BYTES,
    AttachmentError,
    decode_attachment,
    encode_attachment,
)

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
#: JointState's as the ROS 2 Kilted wheels print it (issue 24); the other three are rosbags'
#: Kilted/Jazzy values, which zenoh-ros2-sdk computes the same from .msg files
#: (test_sdk_conformance.py)
HASHES = {
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/WrenchStamped":
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
    "std_msgs/msg/Float64MultiArray":
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
}


# -- design.md ------------------------------------------------------------------------------

def test_type_hashes() -> None:
    from rosbags.typesys import Stores, get_typestore

    assert messages.type_hash("std_msgs/msg/String") == STRING_HASH  # design.md's examples
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    for t, h in HASHES.items():
        assert messages.type_hash(t) == h, t
        assert jazzy.hash_rihs01(t) == h, t  # the same on Jazzy


def test_design_md_topic_keys() -> None:
    t = "std_msgs/msg/String"
    assert names.topic_key(0, names.qualify("/", "chatter"), t, STRING_HASH) == \
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert names.topic_key(0, names.qualify("/robot1", "chatter"), t, STRING_HASH) == \
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert names.dds_type("sensor_msgs/msg/JointState") == \
        "sensor_msgs::msg::dds_::JointState_"
    assert names.ros_type("geometry_msgs::msg::dds_::WrenchStamped_") == \
        "geometry_msgs/msg/WrenchStamped"


def test_design_md_tokens_and_qos() -> None:
    t = "std_msgs/msg/String"
    assert names.node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener") == \
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    sub = names.entity_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, names.SUBSCRIPTION,
                             "/", "listener", "/chatter", t, STRING_HASH, names.Qos(depth=10))
    assert sub == ("@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
                   f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,")
    pub = names.entity_token(2, "8b20917502ee955ac4476e0266340d5c", 0, 10, names.PUBLISHER,
                             "/", "talker", "/chatter", t, STRING_HASH, names.Qos(depth=7))
    assert pub.endswith("/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
                        f"{STRING_HASH}/::,7:,:,:,,")
    # the bridge's: best effort (2), volatile (the default), keep-last (default), depth 1
    assert names.TELEOP_QOS.encode() == "2::,1:,:,:,,"
    assert names.Qos(durability=names.TRANSIENT_LOCAL, depth=42).encode() == ":1:,:,:,:,,"
    for q in (names.TELEOP_QOS, names.Qos(depth=10), names.Qos(lifespan=(3, 5))):
        assert names.Qos.decode(q.encode()) == q
    e = names.parse_token(sub)
    assert e is not None and (e.kind, e.node, e.topic, e.type, e.qos) == \
        ("MS", "listener", "/chatter", t, names.Qos(depth=10))
    assert names.parse_token("@ros2_lv/2/x/0/0/NN/%/%/listener") is not None
    assert names.parse_token("teleop/s/local/alive/h/1/2/z") is None
    assert names.parse_token(sub.rsplit("/", 1)[0] + "/1:2") is None  # not a QoS field


def test_namespaces_and_domain(monkeypatch: pytest.MonkeyPatch) -> None:
    assert names.qualify("/teleop", "local/joint_states") == "/teleop/local/joint_states"
    assert names.mangle(names.qualify("/teleop/", "x")) == "%teleop%x"
    assert names.namespace("teleop") == "/teleop" and names.namespace("/") == "/"
    for bad in ("a b", "/1x", "a//b", "dash-ed"):
        with pytest.raises(ConfigError):
            names.namespace(bad)
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    assert names.domain_id() == 7 and names.domain_id("3") == 3
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        names.domain_id()
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert names.domain_id() == 0


def test_attachment() -> None:
    gid = bytes(range(16))
    a = encode_attachment(5, 1_700_000_000_123_456_789, gid)
    assert len(a) == ATTACHMENT_BYTES == 33
    assert a == (struct.pack("<q", 5) + struct.pack("<q", 1_700_000_000_123_456_789)
                 + b"\x10" + gid)
    assert decode_attachment(a) == (5, 1_700_000_000_123_456_789, gid)
    for bad, reason in ((None, "no_attachment"), (a[:-1], "bad_attachment"),
                        (a[:16] + b"\x08" + gid, "bad_attachment")):
        with pytest.raises(AttachmentError) as ei:
            decode_attachment(bad)
        assert ei.value.reason == reason


# -- CDR --------------------------------------------------------------------------------------

class Cdr:
    """XCDR1 little-endian, from the rules: primitives aligned to their size, counted from the
    end of the encapsulation header; strings are uint32 length (with the NUL), bytes, NUL."""

    def __init__(self) -> None:
        self.b = bytearray()

    def _put(self, fmt: str, v: float | int) -> Cdr:
        size = struct.calcsize(fmt)
        self.b += b"\0" * (-len(self.b) % size)
        self.b += struct.pack("<" + fmt, v)
        return self

    def u32(self, v: int) -> Cdr:
        return self._put("I", v)

    def i32(self, v: int) -> Cdr:
        return self._put("i", v)

    def f64(self, *vs: float) -> Cdr:
        for v in vs:
            self._put("d", v)
        return self

    def string(self, s: str) -> Cdr:
        self.u32(len(s) + 1)
        self.b += s.encode() + b"\0"
        return self

    def header(self, sec: int, nsec: int, frame: str) -> Cdr:
        return self.i32(sec).u32(nsec).string(frame)

    def bytes(self) -> bytes:
        return b"\x00\x01\x00\x00" + bytes(self.b)


def test_cdr_joint_state() -> None:
    got = messages.joint_state(1_700_000_001_250_000_000, ["joint1", "joint2"], [0.3, -0.4],
                               [], [1.5, 2.0], frame_id="w")
    want = (Cdr().header(1_700_000_001, 250_000_000, "w").u32(2).string("joint1")
            .string("joint2").u32(2).f64(0.3, -0.4).u32(0).u32(2).f64(1.5, 2.0).bytes())
    assert got == want
    assert cdr.joint_state(1_700_000_001_250_000_000, ["joint1", "joint2"], [0.3, -0.4], [],
                           [1.5, 2.0], frame_id="w") == want  # the hand path's too
    m = messages.decode(got, messages.JOINT_STATE)
    assert list(m.name) == ["joint1", "joint2"] and list(m.effort) == [1.5, 2.0]


def test_cdr_pose_wrench_array() -> None:
    assert messages.pose_stamped(2_000_000_003, "world", (0.5, -0.25, 1.0),
                                 (0.0, 0.0, 0.0, 1.0)) == \
        Cdr().header(2, 3, "world").f64(0.5, -0.25, 1.0, 0.0, 0.0, 0.0, 1.0).bytes()
    wrench = Cdr().header(0, 7, "world").f64(1.0, 2.0, 3.0, 0.0, 0.0, 0.0).bytes()
    assert messages.wrench_stamped(7, "world", (1.0, 2.0, 3.0)) == wrench
    assert cdr.wrench_stamped(7, "world", (1.0, 2.0, 3.0)) == wrench
    array = Cdr().u32(0).u32(0).u32(2).f64(1.0, -2.0).bytes()
    assert messages.float64_multi_array([1.0, -2.0]) == array
    assert cdr.float64_multi_array([1.0, -2.0]) == array


def test_malformed_cdr_is_refused() -> None:
    good = messages.joint_state(0, ["a"], [1.0])
    for bad in (good[:-6], b"", b"\x00\x01\x00\x00\xff\xff\xff\x7f"):
        with pytest.raises(messages.Ros2InputError) as ei:
            messages.decode(bad, messages.JOINT_STATE)
        assert ei.value.reason == "cdr"
    with pytest.raises(messages.Ros2InputError) as ei:
        messages.decode(b"\0" * (messages.MAX_CDR_BYTES + 1), messages.JOINT_STATE)
    assert ei.value.reason == "too_large"
