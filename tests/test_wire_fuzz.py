"""Hostile input on the receive path, through a real Site: no exception escapes the decoder, every
bad packet is counted by reason, and no torque changes because of one.

Each case runs two remote sites of the same law side by side: the *reference* gets only the
genuine local's packets, the *victim* gets the same packets interleaved with hostile ones, all
through a ``wire.Decoder`` (with a key in the signed cases). Their torques must be identical at
every tick."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.auth import Authenticator
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.scenario import load_scenario
from teleopnet.site import Site
from teleopnet.wire import (
    MAX_PACKET_BYTES,
    REASONS,
    TRAILER_BYTES,
    WIRE_VERSION,
    Decoder,
    WireError,
    encode,
)

SESSION = "fuzz"
EPOCH = 1_700_000_000_000_000_000
KEY = b"k" * 32
LAW = get_law("scattering-tracking")
SC = load_scenario("push-release").for_dof(2)
GAINS = lockstep.make_gains(LAW, SC)
ARM_L, ARM_R = Arm.load("planar2"), Arm.load("planar2")
DT = SC.dt_s
N_TICKS = 40


def genuine_stream() -> list[Packet]:
    """What a real local site sends in its first ticks (the human pushes from t = 0)."""
    local = lockstep.build_site(SC, LAW, GAINS, "local", ARM_L)
    return [local.tick(k * DT) for k in range(N_TICKS)]


GENUINE = genuine_stream()


def remote() -> Site:
    return lockstep.build_site(SC, LAW, GAINS, "remote", ARM_R)


RECEIVES = remote().receives


def decoder(auth: Authenticator | None) -> Decoder:
    return Decoder(session=SESSION, expect_side="local", fields=RECEIVES, n=2, auth=auth)


def wire_of(pkt: Packet, auth: Authenticator | None, epoch: int = EPOCH,
            session: str = SESSION, side: str = "local") -> bytes:
    data = encode(pkt, session, side, epoch)
    return data if auth is None else auth.sign(data, epoch, pkt.seq)


def run_pair(auth: Authenticator | None,
             hostile_at: dict[int, list[Any]]) -> tuple[Decoder, int, list[WireError]]:
    """Tick a reference and a victim remote site; the victim also receives ``hostile_at[k]``
    before the genuine packet of tick ``k``. Returns its decoder, the hostile count and the
    errors raised (every one a WireError)."""
    ref, vic = remote(), remote()
    dec_ref, dec = decoder(auth), decoder(auth)
    errors: list[WireError] = []
    n_hostile = 0
    for k in range(N_TICKS):
        t = k * DT
        good = wire_of(GENUINE[k], auth)
        arrived_ref = [dec_ref.decode(good, t)]
        arrived: list[Packet] = []
        for data in [*hostile_at.get(k, []), good]:
            is_good = data is good
            n_hostile += not is_good
            try:
                pkt = dec.decode(data, t)
            except WireError as e:  # anything else fails the test
                assert not is_good, f"the genuine packet was rejected: {e}"
                errors.append(e)
                continue
            assert is_good, f"a hostile packet was accepted: {data[:60]!r}"
            arrived.append(pkt)
        ref.tick(t, arrived_ref)
        vic.tick(t, arrived)
        np.testing.assert_array_equal(vic.tau, ref.tau)
        np.testing.assert_array_equal(vic.q, ref.q)
    assert dec.stats.rejected == n_hostile == len(errors)
    assert dec.stats.accepted == N_TICKS
    assert sum(dec.stats.rejected_by_reason.values()) == n_hostile
    assert all(e.reason in REASONS and str(e) and "\n" not in str(e) for e in errors)
    return dec, n_hostile, errors


def raw_map(**changes: Any) -> dict[str, Any]:
    m: dict[str, Any] = {"v": WIRE_VERSION, "ses": SESSION, "side": "local", "ep": EPOCH,
                         "seq": 10_000, "t": 0.0105,
                         "p": {"s_plus": [50.0, -50.0], "q": [2.0, -2.0]}}  # a big motion
    p = changes.pop("p", None)
    if isinstance(p, dict):
        p = {**m["p"], **p}  # replace one field's value
    m.update(changes)
    if p is not None:
        m["p"] = p
    return m


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


# -- hand-made hostile packets, each with the reason it must be counted under ---------------

def hostile_unsigned() -> list[tuple[str, Any, str]]:
    """(what, bytes or a lambda of the genuine stream, reason) without a key."""
    g = GENUINE
    big = pack(raw_map(p={"s_plus": [1.0] * 10_000}))
    return [
        ("random bytes", bytes(range(256)) * 3, "not_map"),  # 0x00: the int 0
        ("empty", b"", "not_msgpack"),
        ("not bytes", "a str", "not_bytes"),
        ("None", None, "not_bytes"),
        ("truncated msgpack", wire_of(g[3], None)[:-5], "not_msgpack"),
        ("a msgpack list", pack([1, 2, 3]), "not_map"),
        ("too large", b"\x00" * (MAX_PACKET_BYTES + 1), "too_large"),
        ("huge array", big, "too_large" if len(big) > MAX_PACKET_BYTES else "not_msgpack"),
        ("huge array under the size cap", pack(raw_map(p={"s_plus": [1.0] * 1000})),
         "dimension"),
        ("huge string", pack(raw_map(ses="x" * 5000)), "range"),
        ("binary payload", pack(raw_map(p={"s_plus": b"\x00" * 16})), "type"),
        ("unknown version", pack(raw_map(v=WIRE_VERSION + 1)), "version"),
        ("version as str", pack(raw_map(v="2")), "type"),
        ("wrong session", pack(raw_map(ses="other")), "session"),
        ("wrong side", pack(raw_map(side="remote")), "side"),
        ("bogus side", pack(raw_map(side="robot")), "side"),
        ("missing key", pack({k: v for k, v in raw_map().items() if k != "t"}), "keys"),
        ("extra key", pack({**raw_map(), "cmd": "move"}), "keys"),
        ("seq as float", pack(raw_map(seq=3.0)), "type"),
        ("negative seq", pack(raw_map(seq=-1)), "range"),
        ("epoch as str", pack(raw_map(ep="now")), "type"),
        ("epoch far ahead", pack(raw_map(ep=2**62)), "range"),
        ("time as int", pack(raw_map(t=1)), "type"),
        ("time as bool", pack(raw_map(t=True)), "type"),
        ("time NaN", pack(raw_map(t=math.nan)), "non_finite"),
        ("time huge", pack(raw_map(t=1e300)), "range"),
        ("payload NaN", pack(raw_map(p={"s_plus": [math.nan, 0.0]})), "non_finite"),
        ("payload Inf", pack(raw_map(p={"s_plus": [math.inf, 0.0]})), "non_finite"),
        ("payload ints", pack(raw_map(p={"s_plus": [1, 2]})), "type"),
        ("payload strings", pack(raw_map(p={"s_plus": ["1", "2"]})), "type"),
        ("payload bools", pack(raw_map(p={"s_plus": [True, False]})), "type"),
        ("payload wrong dimension", pack(raw_map(p={"s_plus": [1.0, 2.0, 3.0]})), "dimension"),
        ("payload wrong field", pack(raw_map(p={"dq": [1.0, 2.0]})), "fields"),
        ("payload not a map", pack(raw_map(p=[1.0, 2.0])), "type"),
        ("nested payload", pack(raw_map(p={"s_plus": [[1.0], [2.0]]})), "type"),
        ("old epoch", pack(raw_map(ep=EPOCH - 1)), "old_epoch"),
    ]


STREAM_CASES = [
    # (what, tick, a function of the tick's index → bytes, reason): stream-dependent packets
    ("replay of the last genuine packet", 6, lambda k: wire_of(GENUINE[k - 1], None), "replay"),
    ("time going backwards", 8,
     lambda k: pack(raw_map(seq=GENUINE[k].seq + 1_000, t=GENUINE[k - 1].t_send_s - 0.5)),
     "time_backwards"),
    ("time jumping far forward", 9,
     lambda k: pack(raw_map(seq=GENUINE[k].seq + 1, t=GENUINE[k].t_send_s + 30.0)),
     "time_future"),
    ("replay of an old genuine packet", 12, lambda k: wire_of(GENUINE[2], None), "replay"),
]


def test_hand_made_hostile_packets_are_counted_and_change_no_torque() -> None:
    cases = hostile_unsigned()
    hostile: dict[int, list[Any]] = {5: [c[1] for c in cases]}
    for _, k, make, _ in STREAM_CASES:
        hostile.setdefault(k, []).append(make(k))
    _, n, errors = run_pair(None, hostile)
    expected = [c[2] for c in cases] + [c[3] for c in STREAM_CASES]
    assert [e.reason for e in errors] == expected
    assert n == len(expected)


Z = {"s_plus": np.zeros(2), "q": np.zeros(2)}


def test_an_old_packet_outside_the_replay_window_is_old_seq() -> None:
    dec = decoder(None)
    dec.decode(wire_of(Packet(1000, 1.0, Z), None), 1.0)
    with pytest.raises(WireError) as ei:
        dec.decode(wire_of(Packet(10, 0.01, Z), None), 1.001)
    assert ei.value.reason == "old_seq"
    # a late packet inside the window is accepted exactly once
    late = wire_of(Packet(990, 0.99, Z), None)
    dec.decode(late, 1.002)
    with pytest.raises(WireError, match="already received"):
        dec.decode(late, 1.003)


def test_a_lasting_forward_jump_is_a_real_delay_drop_and_resyncs() -> None:
    """One packet claiming 2 s more sender time than receiver time passed is refused; when every
    packet does (the delay really dropped by 2 s), the decoder follows after FUTURE_RESYNC."""
    from teleopnet.wire import FUTURE_RESYNC

    dec = decoder(None)
    dec.decode(wire_of(Packet(0, 0.0, Z), None), 2.1)  # 2.1 s of delay
    for k in range(1, FUTURE_RESYNC):
        with pytest.raises(WireError) as ei:
            dec.decode(wire_of(Packet(k, 2.0 + k * 1e-3, Z), None), 2.1 + k * 1e-3)  # 0.1 s now
        assert ei.value.reason == "time_future"
    dec.decode(wire_of(Packet(FUTURE_RESYNC, 2.2, Z), None), 2.3)
    dec.decode(wire_of(Packet(FUTURE_RESYNC + 1, 2.201, Z), None), 2.301)
    assert dec.stats.accepted == 3


def test_a_new_epoch_is_a_restarted_peer_and_an_older_one_is_refused() -> None:
    dec = decoder(None)
    dec.decode(wire_of(Packet(500, 0.5, Z), None, epoch=EPOCH), 0.5)
    assert not dec.new_epoch
    dec.decode(wire_of(Packet(0, 0.0, Z), None, epoch=EPOCH + 1), 0.6)
    assert dec.new_epoch and dec.stats.restarts == 1
    with pytest.raises(WireError) as ei:
        dec.decode(wire_of(Packet(501, 0.501, Z), None, epoch=EPOCH), 0.7)
    assert ei.value.reason == "old_epoch"


def test_signed_hostile_packets_tampered_unsigned_and_replayed() -> None:
    auth = Authenticator(KEY)
    other = Authenticator(b"another key of 32 bytes, not it!")
    g = GENUINE

    def flip(data: bytes, i: int) -> bytes:
        b = bytearray(data)
        b[i % len(b)] ^= 0x01
        return bytes(b)

    good3 = wire_of(g[3], auth)
    forged_seq = (good3[:-TRAILER_BYTES + 16] + struct.pack(">QQ", EPOCH, 99)  # nonce kept
                  + good3[-32:])
    # a validly signed packet whose header disagrees with the signed trailer
    mismatch = auth.sign(encode(Packet(50, 0.05, g[3].payload), SESSION, "local", EPOCH), EPOCH,
                         51)
    cases = [
        ("unsigned well-formed", wire_of(g[4], None), "bad_tag"),
        ("unsigned big motion", pack(raw_map()), "bad_tag"),
        ("too short to be signed", b"\x80", "unsigned"),
        ("other key", wire_of(g[4], other), "bad_tag"),
        ("a flipped payload bit", flip(good3, 40), "bad_tag"),
        ("a flipped tag bit", flip(good3, -1), "bad_tag"),
        ("forged trailer seq", forged_seq, "bad_tag"),
        ("header/trailer mismatch", mismatch, "auth_mismatch"),
        ("random bytes", bytes(range(200)), "bad_tag"),
    ]
    hostile: dict[int, list[Any]] = {4: [c[1] for c in cases],
                                      7: [wire_of(g[6], auth)]}  # a signed replay
    _, _, errors = run_pair(auth, hostile)
    assert [e.reason for e in errors] == [c[2] for c in cases] + ["replay"]


# -- hypothesis -----------------------------------------------------------------------------

msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats()
    | st.text(max_size=80) | st.binary(max_size=40),
    lambda kids: st.lists(kids, max_size=6)
    | st.dictionaries(st.sampled_from(["v", "ses", "side", "ep", "seq", "t", "p", "s_plus",
                                       "q"]) | st.text(max_size=6), kids, max_size=8),
    max_leaves=25,
)


def hostile_bytes() -> st.SearchStrategy[Any]:
    """Random bytes, random msgpack, near-valid maps with one field replaced, mutated genuine
    packets (a byte changed, truncated, extended)."""
    fields = st.sampled_from(["v", "ses", "side", "ep", "seq", "t", "p"])
    near = st.builds(lambda k, v: pack(raw_map(**{k: v})), fields, msgpack_values)
    mutated = st.builds(
        lambda k, i, b: (lambda d: d[: i % len(d)] + bytes([b]) + d[i % len(d) + 1:])(
            wire_of(GENUINE[k], None)),
        st.integers(0, N_TICKS - 1), st.integers(0, 10_000), st.integers(0, 255))
    truncated = st.builds(lambda k, i: wire_of(GENUINE[k], None)[: i % 40],
                          st.integers(0, N_TICKS - 1), st.integers(0, 10_000))
    return (st.binary(max_size=300) | msgpack_values.map(pack) | near | mutated | truncated)


@settings(max_examples=1500, deadline=None)
@given(data=hostile_bytes())
def test_fuzz_decoder_only_raises_counted_wire_errors(data: Any) -> None:
    dec = decoder(None)
    dec.decode(wire_of(GENUINE[0], None), 0.0)  # a stream exists: replays etc. are reachable
    try:
        dec.decode(data, 0.001)
    except WireError as e:
        assert e.reason in REASONS and "\n" not in str(e)
        assert dec.stats.rejected == 1 and dec.stats.rejected_by_reason == {e.reason: 1}
    else:
        assert dec.stats.accepted == 2  # a mutation that is still a valid packet


def _schedule(draws: Iterable[tuple[int, bytes]]) -> dict[int, list[Any]]:
    out: dict[int, list[Any]] = {}
    for k, d in draws:
        out.setdefault(k, []).append(d)
    return out


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(draws=st.lists(st.tuples(st.integers(0, N_TICKS - 1), hostile_bytes()), min_size=1,
                      max_size=12))
def test_fuzz_signed_site_torque_never_changes(draws: list[tuple[int, bytes]]) -> None:
    """With a key, no hostile packet (random, mutated genuine, unsigned) gets through: the
    victim site's torques equal the reference's exactly."""
    run_pair(Authenticator(KEY), _schedule(draws))
