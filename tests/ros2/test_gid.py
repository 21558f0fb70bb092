"""The GID of an entity, as rmw_zenoh_cpp computes it (teleopnet.ros2.attachment.gid_of).

Where the expected values come from:

- ``EMPTY_GID``: xxHash's published XXH3-128 of the empty input, seed 0 (its test suite's
  sanity vector, ``0x99AA06D3014798D8_6001C324468D497F``: high64, low64), laid out as
  rmw_zenoh's ``Entity::Entity`` (``liveliness_utils.cpp``) stores it: ``memcpy(gid, &low64,
  8)`` then ``memcpy(gid + 8, &high64, 8)`` on a little-endian host, so low64's bytes
  little-endian, then high64's;
- for real tokens (17 to 240 bytes: every token the bridge declares), a port in this file of
  the two paths of rmw_zenoh's own ``simplified_xxhash3.cpp`` that those lengths take
  (``XXH3_len_17to128_128b``, ``XXH3_len_129to240_128b``), written from that C source and
  independent of the ``xxhash`` package the module uses;
- ``TALKER_GID``: the value of that port for the design.md talker's publisher token, pinned
  here so that a change of either side shows.
"""

from __future__ import annotations

import struct

import pytest

pytest.importorskip("xxhash")

from teleopnet.ros2 import names
from teleopnet.ros2.attachment import GID_BYTES, gid_of

M64 = (1 << 64) - 1
P32_1, P32_2 = 0x9E3779B1, 0x85EBCA77
P64_1, P64_2, P64_4 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F, 0x85EBCA77C2B2AE63
PRIME_MX1 = 0x165667919E3779F9
SECRET = bytes.fromhex(
    "b8fe6c3923a44bbe7c01812cf721ad1cded46de9839097db7240a4a4b7b3671f"
    "cb79e64eccc0e578825ad07dccff7221b8084674f743248ee03590e6813a264c"
    "3c2852bb91c300cb88d0658b1b532ea371644897a20df94e3819ef46a9deacd8"
    "a8fa763fe39c343ff9dcbbc7c70b4f1d8a51e04bcdb45931c89f7ec9d9787364"
    "eac5ac8334d3ebc3c581a0fffa1363eb170ddd51b7f0da49d316552629d4689e"
    "2b16be587d47a1fc8ff8b8d17ad031ce45cb3a8f95160428afd7fbcabb4b407e")


def _le64(b: bytes, i: int) -> int:
    return int(struct.unpack_from("<Q", b, i)[0])


def _avalanche(h: int) -> int:
    h ^= h >> 37
    h = (h * PRIME_MX1) & M64
    return h ^ (h >> 32)


def _mix16(data: bytes, i: int, s: int) -> int:
    lo = _le64(data, i) ^ _le64(SECRET, s)
    hi = _le64(data, i + 8) ^ _le64(SECRET, s + 8)
    prod = lo * hi  # XXH3_mul128_fold64: the 128-bit product's halves xor-ed
    return (prod & M64) ^ (prod >> 64)


def _mix32(acc: tuple[int, int], data: bytes, i1: int, i2: int, s: int) -> tuple[int, int]:
    lo, hi = acc
    lo = (lo + _mix16(data, i1, s)) & M64
    lo ^= (_le64(data, i2) + _le64(data, i2 + 8)) & M64
    hi = (hi + _mix16(data, i2, s + 16)) & M64
    hi ^= (_le64(data, i1) + _le64(data, i1 + 8)) & M64
    return lo, hi


def _finish(acc: tuple[int, int], n: int) -> tuple[int, int]:
    lo, hi = acc
    low = _avalanche((lo + hi) & M64)
    high = (-_avalanche((lo * P64_1 + hi * P64_4 + n * P64_2) & M64)) & M64
    return low, high


def simplified_xxh3_128(data: bytes) -> tuple[int, int]:
    """(low64, high64) of rmw_zenoh's ``simplified_XXH3_128bits`` for 17 to 240 bytes."""
    n = len(data)
    assert 17 <= n <= 240, n
    acc = ((n * P64_1) & M64, 0)
    if n <= 128:  # XXH3_len_17to128_128b
        if n > 32:
            if n > 64:
                if n > 96:
                    acc = _mix32(acc, data, 48, n - 64, 96)
                acc = _mix32(acc, data, 32, n - 48, 64)
            acc = _mix32(acc, data, 16, n - 32, 32)
        return _finish(_mix32(acc, data, 0, n - 16, 0), n)
    for i in range(32, 160, 32):  # XXH3_len_129to240_128b
        acc = _mix32(acc, data, i - 32, i - 16, i - 32)
    acc = (_avalanche(acc[0]), _avalanche(acc[1]))
    for i in range(160, n + 1, 32):
        acc = _mix32(acc, data, i - 32, i - 16, 3 + i - 160)
    acc = _mix32(acc, data, n - 16, n - 32, 136 - 17 - 16)
    return _finish(acc, n)


def rmw_zenoh_gid(token: str) -> bytes:
    """``Entity::Entity``'s two memcpy of the hash (module doc)."""
    low, high = simplified_xxh3_128(token.encode())
    return struct.pack("<QQ", low, high)


EMPTY_GID = bytes.fromhex("7f498d4624c30160" "d8984701d306aa99")
ZID = "6d5e4f3a2b1c0d9e8f7a6b5c4d3e2f1a"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
TALKER = names.entity_token(0, ZID, 0, 10, names.PUBLISHER, "/", "talker", "/chatter",
                            "std_msgs/msg/String", STRING_HASH, names.Qos(depth=7))
TALKER_GID = "442c35dd783b46aec97e3417d594cc2c"  # the port's value (module doc)


def test_empty_input_gives_xxhash_published_vector_in_rmw_zenoh_order() -> None:
    assert gid_of("") == EMPTY_GID


def test_gid_equals_a_port_of_rmw_zenoh_simplified_xxhash3() -> None:
    tokens = [TALKER,
              names.node_token(0, ZID, 0, "/", "talker"),
              names.entity_token(17, ZID, 0, 3, names.SUBSCRIPTION, "/teleop", "teleop_bridge",
                                 "/teleop/operator/joint_setpoint",
                                 "sensor_msgs/msg/JointState",
                                 "RIHS01_" + "a1" * 32, names.TELEOP_QOS),
              "0/x" * 10, "k" * 128, "k" * 129, "k" * 160, "k" * 240]
    lengths = sorted({len(t) for t in tokens})
    assert lengths[0] <= 32 and {128, 129, 240} <= set(lengths)  # every branch of the port
    for t in tokens:
        assert len(gid_of(t)) == GID_BYTES
        assert gid_of(t) == rmw_zenoh_gid(t), (len(t), t)


def test_talker_gid_pinned() -> None:
    assert TALKER.startswith(f"@ros2_lv/0/{ZID}/0/10/MP/%/%/talker/%chatter/")
    assert gid_of(TALKER).hex() == TALKER_GID


def test_published_attachment_carries_the_token_gid_and_seq_from_1() -> None:
    """Over real Zenoh (one session, its own publications delivered locally): each sample's
    attachment has the publisher's GID of its MP token and sequence numbers 1, 2, ..."""
    import threading

    from teleopnet import transport
    from teleopnet.ros2 import messages
    from teleopnet.ros2.attachment import decode_attachment
    from teleopnet.ros2.node import Node

    zs = transport.open_session(transport.zenoh_config(["tcp/127.0.0.1:0"]))
    got: list[tuple[int, int, bytes]] = []
    done = threading.Event()
    node = None
    sub = None
    try:
        def cb(sample: object) -> None:
            got.append(decode_attachment(sample.attachment.to_bytes()))  # type: ignore[attr-defined]
            if len(got) == 2:
                done.set()

        key = names.topic_key(0, "/t/x", messages.JOINT_STATE,
                              messages.type_hash(messages.JOINT_STATE))
        sub = zs.declare_subscriber(key, cb)  # before the publisher: it sees the first sample
        node = Node(zs, "gid_test", "/t", 0)
        pub = node.publisher("x", messages.JOINT_STATE)
        assert pub.key == key
        cdr = messages.joint_state(0, ["a"], [0.0])
        pub.put(cdr)
        pub.put(cdr)
        done.wait(2.0)
    finally:
        transport.close_quietly(sub)
        if node is not None:
            node.close()
        transport.close_quietly(zs)
    assert [s for s, _, _ in got] == [1, 2]
    assert all(g == gid_of(pub.token_key) for _, _, g in got)
    assert names.parse_token(pub.token_key) is not None
