"""The hand CDR path (teleopnet.ros2.cdr) against rosbags, the reference: for random messages its
bytes are rosbags' bytes, its JointState decode of rosbags' bytes gives rosbags' values, and a
malformed payload (truncated, a byte changed, a huge length or count, bytes added) is refused
exactly when rosbags refuses it, with the same reason, never with another exception."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest

pytest.importorskip("rosbags")

from hypothesis import example, given, settings
from hypothesis import strategies as st

from teleopnet.ros2 import cdr, messages
from teleopnet.ros2.messages import JOINT_STATE, MAX_CDR_BYTES, Ros2InputError

# names and frames of every length (the padding after a string depends on it), any UTF-8
# text (no lone surrogates: they have no UTF-8 form), NUL included
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=11)
FLOATS = st.floats(allow_nan=True, allow_infinity=True)  # NaN payloads and signs too
ARRAYS = st.lists(FLOATS, max_size=9)
#: every stamp a ROS Time holds (int32 seconds), the ends included
STAMPS = st.integers(-(2**31) * 10**9, (2**31) * 10**9 - 1)
SETTINGS = settings(max_examples=300, deadline=None)


def bits(v: Any) -> tuple[bytes, ...]:
    """Values compared bit for bit (NaN equals itself, -0.0 is not 0.0)."""
    return tuple(struct.pack("<d", float(x)) for x in v)


def values_of(m: Any) -> tuple[Any, ...]:
    """A rosbags JointState as :class:`cdr.JointStateValues`' fields."""
    st_ = m.header.stamp
    return (int(st_.sec) * 10**9 + int(st_.nanosec), m.header.frame_id, tuple(m.name),
            bits(m.position), bits(m.velocity), bits(m.effort))


def hand_values(v: cdr.JointStateValues) -> tuple[Any, ...]:
    return (v.stamp_ns, v.frame_id, v.name, bits(v.position), bits(v.velocity),
            bits(v.effort))


@SETTINGS
@given(stamp=STAMPS, frame=TEXT, names=st.lists(TEXT, max_size=8), p=ARRAYS, v=ARRAYS,
       e=ARRAYS)
@example(stamp=0, frame="", names=[], p=[], v=[], e=[])
@example(stamp=1, frame="abc", names=["a", "", "joint_7"], p=[math.nan], v=[], e=[-math.inf])
def test_joint_state_bytes_and_values_are_rosbags(stamp: int, frame: str, names: list[str],
                                                  p: list[float], v: list[float],
                                                  e: list[float]) -> None:
    ref = messages.joint_state(stamp, names, p, v, e, frame_id=frame)
    assert cdr.joint_state(stamp, names, p, v, e, frame_id=frame) == ref
    want = values_of(messages.decode(ref, JOINT_STATE))
    assert hand_values(cdr.decode_joint_state(ref)) == want
    assert want == (stamp, frame, tuple(names), bits(p), bits(v), bits(e))


def test_joint_state_takes_numpy_and_tuples() -> None:
    np = pytest.importorskip("numpy")
    ref = messages.joint_state(5, ("a", "b"), [1.0, 2.0], [3.0, 4.0], [5, 6])
    assert cdr.joint_state(5, ("a", "b"), np.array([1.0, 2.0]), (3.0, 4.0),
                           np.array([5, 6])) == ref


def test_stamps_outside_int32_seconds_are_refused_by_both() -> None:
    for stamp in (2**31 * 10**9, -(2**31) * 10**9 - 1):
        with pytest.raises(ValueError, match="int32"):
            cdr.joint_state(stamp, [], [])
        with pytest.raises(struct.error):
            messages.joint_state(stamp, [], [])


@SETTINGS
@given(data=st.lists(FLOATS, max_size=16))
@example(data=[])
def test_float64_multi_array_bytes_are_rosbags(data: list[float]) -> None:
    assert cdr.float64_multi_array(data) == messages.float64_multi_array(data)


@SETTINGS
@given(stamp=STAMPS, frame=TEXT, force=st.tuples(FLOATS, FLOATS, FLOATS),
       torque=st.tuples(FLOATS, FLOATS, FLOATS))
def test_wrench_stamped_bytes_are_rosbags(stamp: int, frame: str,
                                          force: tuple[float, float, float],
                                          torque: tuple[float, float, float]) -> None:
    assert cdr.wrench_stamped(stamp, frame, force, torque) == \
        messages.wrench_stamped(stamp, frame, force, torque)


# -- malformed payloads --------------------------------------------------------------------------

def outcome(fn: Any, data: bytes) -> tuple[Any, ...]:
    """("ok", values) or ("refused", reason); any other exception fails the test."""
    try:
        return ("ok", fn(data))
    except Ros2InputError as e:
        return ("refused", e.reason)


def reference(data: bytes) -> tuple[Any, ...]:
    return outcome(lambda d: values_of(messages.decode(d, JOINT_STATE)), data)


def hand(data: bytes) -> tuple[Any, ...]:
    return outcome(lambda d: hand_values(cdr.decode_joint_state(d)), data)


GOOD = [messages.joint_state(1_700_000_000_123, ["joint1", "j2", "elbow"], [0.1, 0.2, 0.3],
                             [0.0, 1.0, -1.0], [], frame_id="base"),
        messages.joint_state(0, [], [], [], []),
        messages.joint_state(7, ["a"], [1.0], [], [2.0], frame_id="xyz")]


@settings(max_examples=600, deadline=None)
@given(which=st.integers(0, len(GOOD) - 1), cut=st.integers(0, 200),
       at=st.integers(0, 200), byte=st.integers(0, 255), word=st.sampled_from(
           [0, 1, 2, 3, 5, 7, 8, 0x7FFFFFFF, 0xFFFFFFFF, 0x10000]),
       tail=st.binary(max_size=9), how=st.sampled_from(["cut", "byte", "word", "tail"]))
def test_malformed_is_refused_as_rosbags_refuses_it(which: int, cut: int, at: int, byte: int,
                                                    word: int, tail: bytes, how: str) -> None:
    good = GOOD[which]
    at %= len(good)
    if how == "cut":
        bad = good[:cut % (len(good) + 1)]
    elif how == "byte":
        bad = good[:at] + bytes([byte]) + good[at + 1:]
    elif how == "word":  # a length or count (any 4-aligned uint32 of the body) made wrong
        at = 4 + ((at - 4) & ~3) if at >= 4 else 4
        bad = good[:at] + struct.pack("<I", word) + good[at + 4:]
    else:
        bad = good + tail
    assert hand(good) == reference(good)  # the reader now knows good's layout
    assert hand(bad) == reference(bad)


def test_malformed_cases_by_name() -> None:
    good = GOOD[0]
    u32 = struct.Struct("<I")
    # byte offsets: header 4, stamp 8, "base\0" 4 + 5 and 3 of padding, 3 names
    frame_len_at, names_count_at, position_count_at = 12, 24, 60
    assert u32.unpack_from(good, frame_len_at)[0] == 5
    assert u32.unpack_from(good, names_count_at)[0] == 3
    assert u32.unpack_from(good, position_count_at)[0] == 3
    cases = {
        "empty": b"",
        "header only": cdr.HEADER_LE,
        "unknown encapsulation": b"\x00\x02" + good[2:],
        "truncated": good[:-1],
        "truncated in a name": good[:30],
        "frame length past the end": good[:frame_len_at] + u32.pack(10**6)
        + good[frame_len_at + 4:],
        "frame length 0": good[:frame_len_at] + u32.pack(0) + good[frame_len_at + 4:],
        "no NUL": good[:frame_len_at + 8] + b"x" + good[frame_len_at + 9:],
        "not UTF-8": good[:frame_len_at + 4] + b"\xff" + good[frame_len_at + 5:],
        "huge name count": good[:names_count_at] + u32.pack(0xFFFFFFFF)
        + good[names_count_at + 4:],
        "huge position count": good[:position_count_at] + u32.pack(0x7FFFFFFF)
        + good[position_count_at + 4:],
        "4 bytes too many": good + b"\0" * 4,
    }
    for what, bad in cases.items():
        assert hand(bad) == reference(bad) == ("refused", "cdr"), what
    # what rosbags accepts, so does the hand path: up to 3 bytes after the message
    assert hand(good + b"\0\0\0") == reference(good + b"\0\0\0") == reference(good)
    big = b"\x00\x01\x00\x00" + b"\0" * MAX_CDR_BYTES
    assert hand(big) == reference(big) == ("refused", "too_large")


def test_big_endian_payloads_are_read_as_rosbags_reads_them() -> None:
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    msg = messages.decode(GOOD[0], JOINT_STATE)
    be = bytes(ts.serialize_cdr(msg, JOINT_STATE, little_endian=False))
    assert be[:2] == b"\x00\x00"
    assert hand(be) == reference(be) == reference(GOOD[0])
    assert hand(be[:-3]) == reference(be[:-3]) == ("refused", "cdr")


ROBOT = ("shoulder", "elbow", "wrist")


@SETTINGS
@given(stamp=STAMPS, p=st.lists(FLOATS, min_size=3, max_size=3),
       v=st.lists(FLOATS, min_size=3, max_size=3), e=st.sampled_from([3, 0]),
       other=st.sampled_from(["same", "counts", "names", "frame"]))
def test_a_broadcasters_stream_is_read_as_rosbags_reads_it(stamp: int, p: list[float],
                                                           v: list[float], e: int,
                                                           other: str) -> None:
    """A robot sends the same frame, names and counts each time: the reader keeps that layout
    (its fast path) and must still read each message as itself, and notice when the counts,
    names or frame change while the size stays."""
    first = messages.joint_state(1, ROBOT, [0.0] * 3, [0.0] * 3, [0.0] * e, frame_id="base")
    assert hand(first) == reference(first)
    if other == "same":
        nxt = messages.joint_state(stamp, ROBOT, p, v, v[:e], frame_id="base")
    elif other == "counts":  # 3, 3, e → 2, 4, e: the same size
        nxt = messages.joint_state(stamp, ROBOT, p[:2], v + p[:1], v[:e], frame_id="base")
    elif other == "names":
        nxt = messages.joint_state(stamp, ("shoulder", "elbow", "wrisT"), p, v, v[:e],
                                   frame_id="base")
    else:
        nxt = messages.joint_state(stamp, ROBOT, p, v, v[:e], frame_id="bAse")
    assert len(nxt) == len(first)
    assert hand(nxt) == reference(nxt)
    assert hand(nxt[:-8]) == reference(nxt[:-8]) == ("refused", "cdr")
