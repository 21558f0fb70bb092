"""Wire format: round trip, hostile packets rejected with the right reason, fuzzing never raises
anything but DecodeError."""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.errors import DecodeError
from teleopnet.packet import Packet
from teleopnet.wire import (
    MAX_DOF,
    MAX_PACKET_BYTES,
    REASONS,
    WIRE_VERSION,
    Decoder,
    WireError,
    decode,
    encode,
    peek_header,
)

FIELDS = ("s_plus", "q")
N = 2
KW: dict[str, Any] = {"session": "pair1", "expect_side": "local", "fields": FIELDS, "n": N}


def good_map(**changes: Any) -> dict[str, Any]:
    m: dict[str, Any] = {"v": WIRE_VERSION, "ses": "pair1", "side": "local", "ep": 1, "seq": 7,
                         "t": 1.5, "p": {"s_plus": [0.1, -0.2], "q": [0.3, 0.4]}}
    for k, v in changes.items():
        if v is DEL:
            del m[k]
        else:
            m[k] = v
    return m


DEL = object()


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def reason_of(data: Any, **kw: Any) -> str:
    with pytest.raises(WireError) as ei:
        decode(data, **{**KW, **kw})
    msg = str(ei.value)
    assert "\n" not in msg and msg
    return ei.value.reason


# -- round trip -----------------------------------------------------------------------------

def test_round_trip_exact_float64() -> None:
    vals = {"s_plus": np.array([math.pi, -1e-300]), "q": np.array([1 / 3, 2.0**60])}
    pkt = Packet(12345, 987.654321012345, vals)
    back = decode(encode(pkt, "pair1", "local"), **KW)
    assert back.seq == 12345
    assert back.t_send_s == 987.654321012345
    for k in FIELDS:
        assert back.payload[k].dtype == np.float64
        np.testing.assert_array_equal(back.payload[k], vals[k])


@given(
    seq=st.integers(0, 2**63 - 1),
    t=st.floats(-1e10, 1e10, allow_nan=False),
    n=st.integers(1, MAX_DOF),
    data=st.data(),
)
@settings(max_examples=200, deadline=None)
def test_round_trip_property(seq: int, t: float, n: int, data: st.DataObject) -> None:
    fin = st.floats(allow_nan=False, allow_infinity=False)
    payload = {k: np.array(data.draw(st.lists(fin, min_size=n, max_size=n))) for k in FIELDS}
    back = decode(encode(Packet(seq, t, payload), "pair1", "local"), **{**KW, "n": n})
    assert (back.seq, back.t_send_s) == (seq, t)
    for k in FIELDS:
        np.testing.assert_array_equal(back.payload[k], payload[k])


def test_peek_header() -> None:
    pkt = Packet(3, 0.25, {"s_plus": np.zeros(2), "q": np.ones(2)})
    assert peek_header(encode(pkt, "pair1", "remote")) == ("pair1", "remote", 3, 0.25)


# -- hostile packets, each with its reason ----------------------------------------------------

HOSTILE: list[tuple[str, Any, str]] = [
    ("str instead of bytes", "hello", "not_bytes"),
    ("None", None, "not_bytes"),
    ("oversized", b"\x00" * (MAX_PACKET_BYTES + 1), "too_large"),
    ("empty", b"", "not_msgpack"),
    ("truncated", pack(good_map())[:-3], "not_msgpack"),
    ("trailing bytes", pack(good_map()) + b"\x00", "not_msgpack"),
    ("reserved byte 0xc1", b"\xc1", "not_msgpack"),
    ("array header claiming 2**32-1 items", b"\xdd\xff\xff\xff\xff", "not_map"),
    ("map header claiming 2**32-1 items", b"\xdf\xff\xff\xff\xff", "not_msgpack"),
    ("str header claiming 2**32-1 bytes", b"\xdb\xff\xff\xff\xff", "not_msgpack"),
    ("long string value", pack(good_map(ses="x" * 1000)), "range"),
    ("binary blob", pack(good_map(ses=b"pair1")), "type"),
    ("ext type", pack(good_map(t=msgpack.ExtType(5, b"abcd"))), "type"),
    ("deep nesting", b"\x91" * 5000 + b"\xc0", "not_map"),
    ("vector over MAX_DOF", pack(good_map(p={"s_plus": [0.0] * (MAX_DOF + 1), "q": [0.0] * 2})),
     "dimension"),
    ("payload name over 64 characters", pack(good_map(p={"s" * 65: [0.0] * 2, "q": [0.0] * 2})),
     "keys"),
    ("int map key", pack({1: 2}), "keys"),
    ("array, not map", pack([1, 2, 3]), "not_map"),
    ("a bare int", pack(5), "not_map"),
    ("no version", pack(good_map(v=DEL)), "keys"),
    ("version as str", pack(good_map(v="1")), "type"),
    ("version as float", pack(good_map(v=1.0)), "type"),
    ("future version", pack(good_map(v=WIRE_VERSION + 1)), "version"),
    ("future version with other keys", pack({"v": 99, "x": 1}), "version"),
    ("missing seq", pack(good_map(seq=DEL)), "keys"),
    ("unknown key", pack({**good_map(), "extra": 1}), "keys"),
    ("session as int", pack(good_map(ses=3)), "type"),
    ("side as int", pack(good_map(side=0)), "type"),
    ("side unknown", pack(good_map(side="middle")), "side"),
    ("seq as float", pack(good_map(seq=7.0)), "type"),
    ("seq as bool", pack(good_map(seq=True)), "type"),
    ("seq negative", pack(good_map(seq=-1)), "range"),
    ("seq 2**64-1", pack(good_map(seq=2**64 - 1)), "range"),
    ("t as int", pack(good_map(t=2)), "type"),
    ("t as str", pack(good_map(t="1.5")), "type"),
    ("t NaN", pack(good_map(t=math.nan)), "non_finite"),
    ("t +Inf", pack(good_map(t=math.inf)), "non_finite"),
    ("t huge", pack(good_map(t=1e300)), "range"),
    ("wrong session", pack(good_map(ses="other")), "session"),
    ("wrong side", pack(good_map(side="remote")), "side"),
    ("payload not a map", pack(good_map(p=[0.1, 0.2])), "type"),
    ("payload missing a field", pack(good_map(p={"s_plus": [0.1, 0.2]})), "fields"),
    ("payload extra field", pack(good_map(p={"s_plus": [0.0, 0.0], "q": [0.0, 0.0],
                                             "dq": [0.0, 0.0]})), "fields"),
    ("payload renamed field", pack(good_map(p={"s_minus": [0.0, 0.0], "q": [0.0, 0.0]})),
     "fields"),
    ("vector not a list", pack(good_map(p={"s_plus": 0.5, "q": [0.0, 0.0]})), "type"),
    ("vector too short", pack(good_map(p={"s_plus": [0.0], "q": [0.0, 0.0]})), "dimension"),
    ("vector too long", pack(good_map(p={"s_plus": [0.0] * 3, "q": [0.0, 0.0]})), "dimension"),
    ("int in vector", pack(good_map(p={"s_plus": [0.0, 1], "q": [0.0, 0.0]})), "type"),
    ("bool in vector", pack(good_map(p={"s_plus": [0.0, True], "q": [0.0, 0.0]})), "type"),
    ("None in vector", pack(good_map(p={"s_plus": [0.0, None], "q": [0.0, 0.0]})), "type"),
    ("nested list in vector", pack(good_map(p={"s_plus": [0.0, [1.0]], "q": [0.0, 0.0]})),
     "type"),
    ("NaN in vector", pack(good_map(p={"s_plus": [0.0, math.nan], "q": [0.0, 0.0]})),
     "non_finite"),
    ("-Inf in vector", pack(good_map(p={"s_plus": [0.0, 0.0], "q": [-math.inf, 0.0]})),
     "non_finite"),
]


@pytest.mark.parametrize(("data", "reason"), [(d, r) for _, d, r in HOSTILE],
                         ids=[name for name, _, _ in HOSTILE])
def test_hostile_packet_rejected_with_reason(data: Any, reason: str) -> None:
    assert reason in REASONS
    assert reason_of(data) == reason


def test_float32_vector_is_accepted_as_float() -> None:
    # a peer packing with use_single_float still sends floats (msgpack float32)
    data = msgpack.packb(good_map(), use_single_float=True)
    pkt = decode(data, **KW)
    assert pkt.payload["q"].dtype == np.float64


def test_the_bytes_are_the_golden_ones() -> None:
    """The encoder's bytes, pinned: recordings, other peers and docs depend on them."""
    pkt = Packet(300, 1.25, {"s_plus": np.array([0.5, -1.0]), "q": np.array([3.0, 1e-300])})
    assert encode(pkt, "pair1", "local", 1_700_000_000_000_000_000).hex() == GOLDEN_PACKET


def test_more_golden_bytes_payload_order_unicode_float32_and_small_ints() -> None:
    """The payload in its own (unsorted) order, a non-ASCII session, −0.0, 3-vectors, a
    float32 vector (sent as float64), epoch and seq in their shortest and a 64-bit form."""
    pkt = Packet(0, -0.0, {"q": np.array([1.0, 2.5, -3.0]), "s_minus": np.array([7e300, -0.0, 0.1]),
                           "dq": np.array([0.0, 0.0, 1.0])})
    assert encode(pkt, "sessão-β", "remote", 5).hex() == (
        "87a17602a3736573aa73657373c3a36f2dceb2a473696465a672656d6f7465a2657005a373657100a174cb"
        "8000000000000000a17083a17193cb3ff0000000000000cb4004000000000000cbc008000000000000a773"
        "5f6d696e757393cb7e64e7b4f70066e8cb8000000000000000cb3fb999999999999aa2647193cb00000000"
        "00000000cb0000000000000000cb3ff0000000000000")
    pkt = Packet(2**40, 12.0, {"r": np.arange(3, dtype=np.float32)})
    assert encode(pkt, "x", "local", 0).hex() == (
        "87a17602a3736573a178a473696465a56c6f63616ca2657000a3736571cf0000010000000000a174cb4028"
        "000000000000a17081a17293cb0000000000000000cb3ff0000000000000cb4000000000000000")


GOLDEN_PACKET = (
    "87a17602a3736573a57061697231a473696465a56c6f63616ca26570cf17979cfe362a0000a3736571cd012ca1"
    "74cb3ff4000000000000a17082a6735f706c757392cb3fe0000000000000cbbff0000000000000a17192cb4008"
    "000000000000cb01a56e1fc2f8f359")


def test_a_rejection_names_the_field_its_value_and_its_bound() -> None:
    with pytest.raises(WireError) as ei:
        decode(pack(good_map(t=1e300)), **KW)
    assert ei.value.reason == "range"
    msg = str(ei.value)
    assert "'t' = 1e+300" in msg and "1e10" in msg and "s" in msg


def test_version_message_says_what_to_do() -> None:
    with pytest.raises(DecodeError, match=r"peer speaks wire version 7, this build speaks "
                                          rf"{WIRE_VERSION}: run the same teleopnet version"):
        decode(pack(good_map(v=7)), **KW)


def test_dimension_message_names_both_dofs() -> None:
    data = pack(good_map(p={"s_plus": [0.0] * 6, "q": [0.0] * 6}))
    with pytest.raises(DecodeError, match="6 entries: this arm has 2 joints"):
        decode(data, **KW)


def test_decoder_counts_rejections_by_reason() -> None:
    dec = Decoder(**KW)
    good = pack(good_map())
    nxt = pack(good_map(seq=8, t=1.501))
    for data in (good, b"\xc1", pack(good_map(v=9)), pack(good_map(v=9)), nxt, good):
        try:
            dec.decode(data)
        except DecodeError:
            pass
    assert dec.stats.accepted == 2
    assert dec.stats.rejected == 4
    assert dec.stats.rejected_by_reason == {"not_msgpack": 1, "version": 2, "replay": 1}
    assert "wire version 9" in dec.stats.last_message["version"]


def test_decoded_vectors_do_not_alias_between_packets() -> None:
    data = pack(good_map())
    a, b = decode(data, **KW), decode(data, **KW)
    a.payload["q"][0] = 99.0
    assert b.payload["q"][0] == 0.3


# -- fuzzing: nothing but DecodeError ---------------------------------------------------------

def only_decode_error(data: Any) -> None:
    try:
        decode(data, **KW)
    except DecodeError as e:
        assert isinstance(e, WireError)
        assert e.reason in REASONS
        assert "\n" not in str(e)


@given(st.binary(max_size=512))
@settings(max_examples=500, deadline=None)
def test_fuzz_random_bytes(data: bytes) -> None:
    only_decode_error(data)


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**64), 2**64 - 1) | st.floats()
    | st.text(max_size=80) | st.binary(max_size=20),
    lambda kids: st.lists(kids, max_size=8)
    | st.dictionaries(st.text(max_size=8) | st.sampled_from(["v", "ses", "side", "ep", "seq", "t",
                                                             "p", "q", "s_plus"]), kids,
                      max_size=8),
    max_leaves=30,
)


@given(msgpack_values)
@settings(max_examples=500, deadline=None)
def test_fuzz_random_msgpack_objects(obj: Any) -> None:
    try:
        data = msgpack.packb(obj, use_bin_type=True)
    except (OverflowError, ValueError):
        return  # not representable in msgpack
    only_decode_error(data)


@given(key=st.sampled_from(["v", "ses", "side", "ep", "seq", "t", "p"]), value=msgpack_values)
@settings(max_examples=500, deadline=None)
def test_fuzz_one_field_of_a_good_packet(key: str, value: Any) -> None:
    try:
        data = msgpack.packb(good_map(**{key: value}), use_bin_type=True)
    except (OverflowError, ValueError):
        return
    only_decode_error(data)


@given(st.binary(min_size=1, max_size=40), st.integers(0, 88))
@settings(max_examples=400, deadline=None)
def test_fuzz_corrupted_good_packet(noise: bytes, at: int) -> None:
    good = bytearray(pack(good_map()))
    at = at % len(good)
    good[at:at + len(noise)] = noise
    only_decode_error(bytes(good))
