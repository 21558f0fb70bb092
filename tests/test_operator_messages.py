"""Operator messages (teleopnet.operator.messages): round trips, hostile set-points rejected with
the right reason and counted, signatures, the replay window, and a fuzz that only ever raises
OperatorMessageError."""

from __future__ import annotations

from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.auth import Authenticator
from teleopnet.errors import DecodeError
from teleopnet.operator.messages import (
    MAX_MESSAGE_BYTES,
    OPERATOR_VERSION,
    REASONS,
    Feedback,
    OperatorMessageError,
    Setpoint,
    SetpointDecoder,
    decode_feedback,
    decode_setpoint,
    encode_feedback,
    encode_setpoint,
)
from teleopnet.transport import feedback_key, setpoint_key

SES = "op1"
N = 2
KEY = b"0123456789abcdef0123456789abcdef"
EP = 1_700_000_000_000_000_000
DEL = object()


def sp(seq: int = 0, mode: str = "cartesian", target: tuple[float, ...] = (0.3, 0.1, 0.0),
       engaged: bool = True, epoch: int = EP) -> Setpoint:
    return Setpoint(mode, target, engaged, seq, 0.01 * seq, epoch)


def good_map(**changes: Any) -> dict[str, Any]:
    m: dict[str, Any] = {"v": OPERATOR_VERSION, "ses": SES, "kind": "setpoint", "ep": EP,
                         "seq": 3, "t": 1.5, "mode": "joint", "target": [0.1, -0.2],
                         "engaged": True}
    for k, v in changes.items():
        if v is DEL:
            del m[k]
        else:
            m[k] = v
    return m


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def reason(data: Any, dec: SetpointDecoder | None = None) -> str:
    dec = dec or SetpointDecoder(SES, N)
    with pytest.raises(OperatorMessageError) as ei:
        dec.decode(data)
    msg = str(ei.value)
    assert msg and "\n" not in msg
    assert ei.value.reason in REASONS
    assert dec.stats.rejected_by_reason[ei.value.reason] == 1 and dec.stats.accepted == 0
    return ei.value.reason


def test_keys() -> None:
    assert setpoint_key("a-1") == "teleop/a-1/operator/setpoint"
    assert feedback_key("a-1") == "teleop/a-1/operator/feedback"


@pytest.mark.parametrize("auth", [None, Authenticator(KEY)])
def test_setpoint_round_trip(auth: Authenticator | None) -> None:
    dec = SetpointDecoder(SES, N, auth)
    for s in (sp(0), sp(1, "joint", (0.5, -0.25)), sp(2, engaged=False, target=())):
        assert dec.decode(encode_setpoint(s, SES, auth)) == s
    assert dec.stats.accepted == 3 and dec.stats.rejected == 0


@pytest.mark.parametrize("auth", [None, Authenticator(KEY)])
def test_feedback_round_trip(auth: Authenticator | None) -> None:
    fb = Feedback("cartesian", True, False, (0.5, -1.0), (2.0, 0.0, -1.5), (0.1, 0.2),
                  (0.0, -0.3), (0.4, 0.2, 0.0), (0.41, 0.2, 0.0), 9, 12.5, EP)
    assert decode_feedback(encode_feedback(fb, SES, auth), SES, auth) == fb
    none = Feedback("joint", False, True, (0.0,) * 6, (0.0,) * 3, (0.1,) * 6, (0.0,) * 6,
                    (0.0,) * 3, (), 0, 0.0, EP)
    assert decode_feedback(encode_feedback(none, SES, auth), SES, auth) == none


@pytest.mark.parametrize(("obj", "why"), [
    (good_map(v=2), "version"),
    (good_map(v=1.0), "type"),
    (good_map(v=DEL), "keys"),
    (good_map(engaged=DEL), "keys"),
    (good_map(extra=1), "keys"),
    (good_map(kind="feedback"), "kind"),
    (good_map(ses="other"), "session"),
    (good_map(ses=3), "type"),
    (good_map(ep=-1), "range"),
    (good_map(seq=2**64 - 1), "range"),
    (good_map(seq=1.0), "type"),
    (good_map(t=1), "type"),
    (good_map(t=True), "type"),
    (good_map(t=float("nan")), "non_finite"),
    (good_map(t=1e12), "range"),
    (good_map(mode="polar"), "mode"),
    (good_map(mode=1), "type"),
    (good_map(target=[0.1]), "dimension"),
    (good_map(target=[0.1, 0.2, 0.3]), "dimension"),
    (good_map(mode="cartesian"), "dimension"),
    (good_map(target=[]), "dimension"),  # an engaged set-point needs its target
    (good_map(target=[1, 2]), "type"),
    (good_map(target=["1", "2"]), "type"),
    (good_map(target=[True, 0.0]), "type"),
    (good_map(target=[0.1, float("inf")]), "non_finite"),
    (good_map(target=[float("nan"), 0.0]), "non_finite"),
    (good_map(target="ab"), "type"),
    (good_map(engaged=1), "type"),
    (good_map(engaged=None), "type"),
    ([1, 2], "not_map"),
])
def test_malformed_setpoint_rejected_with_reason(obj: Any, why: str) -> None:
    assert reason(pack(obj)) == why


@pytest.mark.parametrize(("data", "why"), [
    ("text", "not_bytes"),
    (None, "not_bytes"),
    (b"\xc1", "not_msgpack"),
    (b"", "not_msgpack"),
    (b"\x00" * (MAX_MESSAGE_BYTES + 1), "too_large"),
    (pack({"v": 1, "ses": "x" * 65}), "range"),  # the string bound, before the keys
    (pack({"v": 1, "target": [0.0] * 65}), "dimension"),  # the array bound
    (pack({str(i): i for i in range(17)}), "keys"),  # an unknown key: refused there
    (pack({**good_map(), "target": b"\x00"}), "type"),  # no binaries
    (pack(good_map()) + b"\x00", "not_msgpack"),
])
def test_bytes_rejected_before_decoding(data: Any, why: str) -> None:
    assert reason(data) == why


def test_a_rejection_names_the_field_its_value_and_its_bound() -> None:
    with pytest.raises(OperatorMessageError) as ei:
        decode_setpoint(pack(good_map(t=1e12)), SES, N)
    msg = str(ei.value)
    assert ei.value.reason == "range" and "set-point field 't' = 1000000000000.0" in msg
    assert "1e10" in msg and "\n" not in msg


@pytest.mark.parametrize("auth", [None, Authenticator(KEY)])
def test_the_bytes_are_the_golden_ones(auth: Authenticator | None) -> None:
    """The encoders' bytes, pinned (signed: the trailer over the all-zero nonce)."""
    s = Setpoint("cartesian", (0.3, 0.1, 0.0), True, 7, 0.07, EP)
    fb = Feedback("joint", True, False, (0.5, -1.0), (2.0, 0.0, -1.5), (0.1, 0.2), (0.0, -0.3),
                  (0.4, 0.2, 0.0), (0.1, 0.2), 9, 12.5, EP)
    signed = auth is not None
    assert encode_setpoint(s, SES, auth).hex() == (GOLDEN_SP_SIGNED if signed else GOLDEN_SP)
    assert encode_feedback(fb, SES, auth).hex() == (GOLDEN_FB_SIGNED if signed else GOLDEN_FB)


GOLDEN_SP = (
    "89a17601a3736573a36f7031a46b696e64a8736574706f696e74a26570cf17979cfe362a0000a373657107a1"
    "74cb3fb1eb851eb851eca46d6f6465a963617274657369616ea674617267657493cb3fd3333333333333cb3f"
    "b999999999999acb0000000000000000a7656e6761676564c3")
GOLDEN_SP_SIGNED = GOLDEN_SP + (
    "0000000000000000000000000000000017979cfe362a0000000000000000000726c5bf91cccf61173bfab5af"
    "4a662ce4074165e96b31d6752364cf342a21906d")
GOLDEN_FB = (
    "8fa17601a3736573a36f7031a46b696e64a8666565646261636ba26570cf17979cfe362a0000a373657109a1"
    "74cb4029000000000000a46d6f6465a56a6f696e74a7656e6761676564c3a57374616c65c2a57461755f6892"
    "cb3fe0000000000000cbbff0000000000000a5666f72636593cb4000000000000000cb0000000000000000cb"
    "bff8000000000000a17192cb3fb999999999999acb3fc999999999999aa2647192cb0000000000000000cbbf"
    "d3333333333333a17893cb3fd999999999999acb3fc999999999999acb0000000000000000a6746172676574"
    "92cb3fb999999999999acb3fc999999999999a")
GOLDEN_FB_SIGNED = GOLDEN_FB + (
    "0000000000000000000000000000000017979cfe362a000000000000000000093b01426720e301fcbb7d4ac8"
    "e69fab8809da12797111d189241b685f45275004")


def test_empty_target_when_let_go() -> None:
    s = decode_setpoint(pack(good_map(target=[], engaged=False)), SES, N)
    assert s.target == () and not s.engaged


def test_replay_late_and_epochs() -> None:
    dec = SetpointDecoder(SES, N)
    dec.decode(encode_setpoint(sp(5), SES))
    assert reason(encode_setpoint(sp(5), SES), _fresh(dec)) == "replay"
    dec.decode(encode_setpoint(sp(7), SES))
    with pytest.raises(OperatorMessageError, match="after the newer") as ei:
        dec.decode(encode_setpoint(sp(6), SES))  # reordered: the newer one is in use
    assert ei.value.reason == "late"
    with pytest.raises(OperatorMessageError) as ei:
        dec.decode(encode_setpoint(sp(6), SES))
    assert ei.value.reason == "replay"
    with pytest.raises(OperatorMessageError) as ei:
        dec.decode(encode_setpoint(sp(7 + 1000), SES))
        dec.decode(encode_setpoint(sp(8), SES))
    assert ei.value.reason == "old_seq"
    with pytest.raises(OperatorMessageError) as ei:
        dec.decode(encode_setpoint(sp(9999, epoch=EP - 1), SES))
    assert ei.value.reason == "old_epoch"
    dec.decode(encode_setpoint(sp(0, epoch=EP + 1), SES))  # a restarted operator
    assert dec.new_epoch and dec.stats.restarts == 1
    assert dec.stats.rejected_by_reason == {"late": 1, "replay": 2, "old_seq": 1,
                                            "old_epoch": 1}


def _fresh(dec: SetpointDecoder) -> SetpointDecoder:
    """``dec`` with its counts cleared (``reason`` checks a single rejection)."""
    dec.stats.accepted = 0
    return dec


def test_signed_decoder_rejects_unsigned_forged_and_mismatched() -> None:
    auth = Authenticator(KEY)
    dec = SetpointDecoder(SES, N, auth)
    good = encode_setpoint(sp(1), SES, auth)
    assert reason(encode_setpoint(sp(1), SES), SetpointDecoder(SES, N, auth)) in (
        "unsigned", "bad_tag")
    assert reason(pack(good_map())[:20], SetpointDecoder(SES, N, auth)) == "unsigned"
    forged = encode_setpoint(sp(1), SES, Authenticator(b"another key of 32 bytes........."))
    assert reason(forged, SetpointDecoder(SES, N, auth)) == "bad_tag"
    flipped = bytearray(good)
    flipped[10] ^= 0x01
    assert reason(bytes(flipped), SetpointDecoder(SES, N, auth)) == "bad_tag"
    # a header that lies about the signed (epoch, seq)
    body = pack(good_map(mode="cartesian", target=[0.1, 0.2, 0.3], seq=4))
    assert reason(auth.sign(body, EP, 5), SetpointDecoder(SES, N, auth)) == "auth_mismatch"
    # a signed feedback is not a set-point
    fb = Feedback("joint", False, False, (0.0, 0.0), (0.0,) * 3, (0.0, 0.0), (0.0, 0.0),
                  (0.0,) * 3, (), 2, 0.0, EP)
    assert reason(encode_feedback(fb, SES, auth), SetpointDecoder(SES, N, auth)) == "kind"
    assert dec.decode(good) == sp(1)
    assert reason(good, _fresh(dec)) == "replay"


def test_a_site_with_its_nonce_takes_only_set_points_signed_over_it() -> None:
    """A set-point signed over another nonce (16 zero bytes, or a recording of an operator made
    for the site's previous run) is ``stale_nonce``; over the site's own it is accepted; a
    decoder without a nonce (the unsigned and the nonce-less paths) takes any."""
    auth = Authenticator(KEY)
    mine, old = bytes(range(1, 17)), bytes(range(2, 18))
    assert reason(encode_setpoint(sp(1), SES, auth),
                  SetpointDecoder(SES, N, auth, nonce=mine)) == "stale_nonce"
    assert reason(encode_setpoint(sp(2), SES, auth, old),
                  SetpointDecoder(SES, N, auth, nonce=mine)) == "stale_nonce"
    dec = SetpointDecoder(SES, N, auth, nonce=mine)
    assert dec.decode(encode_setpoint(sp(3), SES, auth, mine)) == sp(3)
    assert SetpointDecoder(SES, N, auth).decode(encode_setpoint(sp(1), SES, auth, old)) == sp(1)


def test_signed_feedback_checked() -> None:
    auth = Authenticator(KEY)
    fb = Feedback("joint", False, False, (0.0, 0.0), (0.0,) * 3, (0.0, 0.0), (0.0, 0.0),
                  (0.0,) * 3, (), 2, 0.0, EP)
    with pytest.raises(OperatorMessageError) as ei:
        decode_feedback(encode_feedback(fb, SES), SES, auth)
    assert ei.value.reason in ("unsigned", "bad_tag")
    with pytest.raises(OperatorMessageError) as ei:
        decode_feedback(encode_feedback(fb, SES, auth), SES)  # signed, read without the key
    assert ei.value.reason == "not_msgpack"


@pytest.mark.parametrize(("change", "why"), [
    ({"q": [0.0]}, "dimension"),
    ({"force": [0.0, 0.0]}, "dimension"),
    ({"tau_h": []}, "dimension"),
    ({"target": [0.0]}, "dimension"),
    ({"stale": 0}, "type"),
    ({"x": [0.0, float("nan"), 0.0]}, "non_finite"),
    ({"kind": "setpoint"}, "kind"),
])
def test_malformed_feedback(change: dict[str, Any], why: str) -> None:
    fb = Feedback("joint", True, False, (0.5, -1.0), (2.0, 0.0, -1.5), (0.1, 0.2),
                  (0.0, -0.3), (0.4, 0.2, 0.0), (0.1, 0.2), 9, 12.5, EP)
    obj = msgpack.unpackb(encode_feedback(fb, SES))
    obj.update(change)
    with pytest.raises(OperatorMessageError) as ei:
        decode_feedback(pack(obj), SES)
    assert ei.value.reason == why


_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=70)
    | st.binary(max_size=8),
    lambda kids: st.lists(kids, max_size=70) | st.dictionaries(st.text(max_size=8), kids,
                                                                max_size=18),
    max_leaves=40,
)


@settings(max_examples=300, deadline=None)
@given(obj=st.dictionaries(st.sampled_from([*sorted(good_map()), "x"]), _values, max_size=10),
       base=st.booleans(), signed=st.booleans())
def test_fuzz_setpoint_only_raises_decode_error(obj: dict[str, Any], base: bool,
                                                signed: bool) -> None:
    auth = Authenticator(KEY) if signed else None
    dec = SetpointDecoder(SES, N, auth)
    m = {**good_map(), **obj} if base else obj
    try:
        body = pack(m)
    except (OverflowError, ValueError, TypeError):
        return
    data = auth.sign(body, EP, 3) if auth is not None else body
    try:
        s = dec.decode(data)
    except DecodeError as e:
        assert isinstance(e, OperatorMessageError) and e.reason in REASONS
        assert dec.stats.rejected == 1 and dec.stats.accepted == 0
        return
    # accepted: it is exactly a valid set-point
    assert s.mode in ("joint", "cartesian") and all(type(x) is float for x in s.target)
    assert dec.stats.accepted == 1


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=300))
def test_fuzz_bytes(data: bytes) -> None:
    for auth in (None, Authenticator(KEY)):
        dec = SetpointDecoder(SES, N, auth)
        try:
            dec.decode(data)
        except OperatorMessageError as e:
            assert e.reason in REASONS
        try:
            decode_feedback(data, SES, auth)
        except OperatorMessageError as e:
            assert e.reason in REASONS
