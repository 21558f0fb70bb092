"""The decoder's sequence accounting (``wire.Decoder.seq_summary``, issue 13): per peer epoch the
first and newest sequence number recorded and how many numbers between them never arrived
(``missing``), so that the soak can assert ``sent = first + (accepted + rejected − uncounted) +
missing + (sent − 1 − newest)`` exactly. Gaps, late fills, reordering inside the window, packets
older than the window, duplicates, rejections after the stream checks and a new epoch."""

from __future__ import annotations

import hashlib
import json
import random
from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.auth import Authenticator
from teleopnet.wire import REPLAY_WINDOW, TRAILER_BYTES, WIRE_VERSION, Decoder, WireError

KW: dict[str, Any] = {"session": "acc", "expect_side": "local", "fields": ("q",), "n": 2}


def pkt(seq: int, ep: int = 1, t: float | None = None) -> bytes:
    return msgpack.packb({"v": WIRE_VERSION, "ses": "acc", "side": "local", "ep": ep, "seq": seq,
                          "t": seq * 1e-3 if t is None else t, "p": {"q": [0.0, 0.0]}},
                         use_bin_type=True)


def feed(dec: Decoder, seqs: list[int], ep: int = 1) -> None:
    for s in seqs:
        try:
            dec.decode(pkt(s, ep))
        except WireError:
            pass


def acc(dec: Decoder) -> tuple[Any, Any, int, int]:
    a = dec.seq_summary()
    return a["first"], a["newest"], a["missing"], a["uncounted"]


def identity_holds(dec: Decoder, sent: int) -> bool:
    a, st_ = dec.seq_summary(), dec.stats
    return sent == (a["first"] + (st_.accepted + st_.rejected - a["uncounted"]) + a["missing"]
                    + (sent - 1 - a["newest"]))


def test_gaps_are_missing_and_a_late_fill_inside_the_window_is_not() -> None:
    dec = Decoder(**KW)
    assert acc(dec) == (None, None, 0, 0)
    feed(dec, [0, 1, 2, 5, 6, 9])
    assert acc(dec) == (0, 9, 4, 0)  # 3, 4, 7, 8
    feed(dec, [3, 8])  # late, inside the window: accepted, the gaps filled
    assert acc(dec) == (0, 9, 2, 0) and dec.stats.accepted == 8
    assert dec.seq_summary()["recorded"] == 8
    assert identity_holds(dec, sent=12)  # the sender sent 0..11; 10, 11 after the newest


def test_missing_numbers_that_left_the_window_stay_counted() -> None:
    dec = Decoder(**KW)
    feed(dec, [0, 2])
    feed(dec, list(range(3, 3 + 3 * REPLAY_WINDOW)))  # 1 slides out of the window, unfilled
    assert acc(dec)[2] == 1
    feed(dec, [10 * REPLAY_WINDOW])  # a jump longer than the window: every number between
    first, newest, missing, _ = acc(dec)
    assert (first, newest) == (0, 10 * REPLAY_WINDOW)
    assert missing == 1 + (10 * REPLAY_WINDOW - (3 + 3 * REPLAY_WINDOW))
    assert identity_holds(dec, sent=10 * REPLAY_WINDOW + 1)


def test_a_packet_older_than_the_window_is_old_seq_missing_and_uncounted() -> None:
    dec = Decoder(**KW)
    feed(dec, [s for s in range(2 * REPLAY_WINDOW) if s != 7])
    assert acc(dec) == (0, 2 * REPLAY_WINDOW - 1, 1, 0)
    feed(dec, [7])  # too late: old_seq, its number stays missing, the packet uncounted
    assert dec.stats.rejected_by_reason == {"old_seq": 1}
    assert acc(dec) == (0, 2 * REPLAY_WINDOW - 1, 1, 1)
    assert identity_holds(dec, sent=2 * REPLAY_WINDOW)


def test_duplicates_are_uncounted_replays() -> None:
    dec = Decoder(**KW)
    feed(dec, [0, 1, 1, 2, 0, 4, 2])
    assert dec.stats.rejected_by_reason == {"replay": 3}
    assert acc(dec) == (0, 4, 1, 3)
    assert identity_holds(dec, sent=5)


def test_a_late_packet_below_the_first_lowers_first_and_uncovers_its_gap() -> None:
    dec = Decoder(**KW)
    feed(dec, [10, 11, 12])
    assert acc(dec) == (10, 12, 0, 0)
    feed(dec, [6])  # reordered at the epoch's start: 7, 8, 9 now inside [first, newest]
    assert acc(dec) == (6, 12, 3, 0)
    feed(dec, [8])
    assert acc(dec) == (6, 12, 2, 0)
    assert identity_holds(dec, sent=20)


def test_a_rejection_after_the_stream_checks_is_recorded_not_missing() -> None:
    dec = Decoder(**KW, min_interval_s=0.95e-3)
    feed(dec, [0, 1])
    dec_t = [pkt(2, t=1.2e-3), pkt(3)]  # 2 comes 0.2 ms of sender time after 1: too_fast
    for d in dec_t:
        try:
            dec.decode(d)
        except WireError:
            pass
    assert dec.stats.rejected_by_reason == {"too_fast": 1}
    assert acc(dec) == (0, 3, 0, 0)
    assert identity_holds(dec, sent=4)


def test_signed_rejections_before_the_stream_checks_are_uncounted() -> None:
    auth = Authenticator(b"k" * 32)
    nonce = b"n" * 16
    dec = Decoder(**KW, auth=auth, nonce=nonce)

    def signed(seq: int, over: bytes = nonce) -> bytes:
        return auth.sign(pkt(seq), 1, seq, over)

    for data in (signed(0), signed(1, b"x" * 16), signed(2), pkt(3), signed(4)):
        try:
            dec.decode(data)
        except WireError:
            pass
    assert sum(dec.stats.rejected_by_reason.values()) == 2
    assert "stale_nonce" in dec.stats.rejected_by_reason
    assert acc(dec) == (0, 4, 2, 2)  # 1 and 3 never passed the stream checks
    assert identity_holds(dec, sent=5)


def test_a_new_epoch_starts_the_accounting_over() -> None:
    dec = Decoder(**KW)
    run1 = [0, 1, *range(3, REPLAY_WINDOW + 10), REPLAY_WINDOW + 11]  # 2 leaves the window
    feed(dec, run1, ep=1)
    assert acc(dec) == (0, REPLAY_WINDOW + 11, 2, 0)
    feed(dec, [50, 52], ep=2)  # the peer restarted (and its first packets were lost)
    a = dec.seq_summary()
    assert (a["epoch"], a["first"], a["newest"], a["missing"]) == (2, 50, 52, 1)
    assert (a["earlier_epochs_missing"], a["earlier_epochs_recorded"]) == (2, len(run1))
    assert dec.stats.restarts == 1
    feed(dec, [5], ep=1)  # the old run's straggler: old_epoch, uncounted
    assert dec.seq_summary()["uncounted"] == 1 and dec.seq_summary()["missing"] == 1


@settings(max_examples=300, deadline=None)
@given(sent=st.integers(1, 3 * REPLAY_WINDOW), loss=st.floats(0.0, 0.6),
       dup=st.floats(0.0, 0.2), spread=st.integers(0, REPLAY_WINDOW - 1),
       seed=st.integers(0, 2**32 - 1))
def test_identity_and_missing_under_loss_reordering_and_duplicates(
        sent: int, loss: float, dup: float, spread: int, seed: int) -> None:
    """Any loss, duplication and reordering by less than the window: ``missing`` is exactly the
    numbers in [first, newest] that never arrived, and the soak's identity holds."""
    rng = random.Random(seed)
    arrivals: list[tuple[float, int]] = []
    for s in range(sent):
        if rng.random() < loss:
            continue
        for _ in range(2 if rng.random() < dup else 1):
            arrivals.append((s + rng.uniform(0, spread), s))
    arrivals.sort()
    dec = Decoder(**KW)
    feed(dec, [s for _, s in arrivals])
    got = {s for _, s in arrivals}
    if not got:
        assert acc(dec) == (None, None, 0, 0)
        return
    lo, hi = min(got), max(got)
    first, newest, missing, _ = acc(dec)
    assert (first, newest) == (lo, hi)
    assert missing == (hi - lo + 1) - len(got)
    assert identity_holds(dec, sent)


@pytest.mark.parametrize("window", [8, REPLAY_WINDOW])
def test_every_arrival_order_of_a_small_stream(window: int) -> None:
    """Exhaustive over the orders of a short stream with a gap (window 8 makes some late)."""
    import itertools

    base = [0, 1, 2, 4, 5, 12]
    for order in itertools.permutations(base):
        dec = Decoder(**KW, window=window)
        feed(dec, list(order))
        assert identity_holds(dec, sent=14), order


# -- the decoder's verdicts and counters over a mixed stream, pinned --------------------------

_AUTH = Authenticator(b"k" * 32)
_NONCE = b"n" * 16


def _raw(seq: int, ep: int = 1, t: float | None = None, **changes: Any) -> bytes:
    """A packet of two 2-vectors (``s``, ``q``), with any header or payload field replaced."""
    m: dict[str, Any] = {"v": WIRE_VERSION, "ses": "acc", "side": "local", "ep": ep, "seq": seq,
                         "t": seq * 1e-3 if t is None else t,
                         "p": {"s": [0.25, -0.5], "q": [float(seq), 1e-300]}}
    m.update(changes)
    return msgpack.packb(m, use_bin_type=True)


def _events(rng: random.Random, signed: bool, count: int) -> list[tuple[bytes, float]]:
    """``count`` arrivals: mostly in order, with duplicates, reordering, gaps, packets older
    than the window, an older and a newer (restarted) epoch, sender-time faults, malformed
    packets (each check of ``decode_full``, two faults at once too) and, signed, forgeries."""
    out: list[tuple[bytes, float]] = []
    ep, seq, sent = 1, 0, list[tuple[int, float]]()
    bad = [
        b"\xc1", b"\x93\x01\x02\x03", msgpack.packb({"v": 1}), msgpack.packb({"v": 2}),
        _raw(0, v=3), _raw(0, ses="other"),
        _raw(0, side="remote"), _raw(0, p={"s": [0.0, 0.0]}), _raw(0, p={"s": [0.0], "r": [1.0]}),
        _raw(0, p={"s": [0.0, 0.0], "q": [0.0]}), _raw(0, p={"s": [0.0, 1], "q": [0.0, 0.0]}),
        _raw(0, p={"s": [0.0, 1], "x": [0.0, 0.0]}), _raw(0, p={"s": [0.0, 0.0, 0.0], "x": []}),
        _raw(0, p={"s": [0.0, 0.0], "q": [0.0, 0.0], "r": [0.0, 0.0]}), _raw(0, t=1),
        _raw(0, ep=2**62), _raw(0, p={"s": [float("nan"), 0.0], "q": [0.0, 0.0]}),
    ]
    for _ in range(count):
        r, ahead, e = rng.random(), False, ep
        if r < 0.55 or not sent:
            if rng.random() < 0.01:  # a clean run longer than the window (it fills it)
                for s in range(seq, seq + 300):
                    out.append((_AUTH.sign(_raw(s, ep), ep, s, _NONCE) if signed
                                else _raw(s, ep), s * 1e-3 + 1e-4))
                sent += [(s, s * 1e-3) for s in range(seq, seq + 300)]
                seq += 300
            body, s, t = _raw(seq, ep), seq, seq * 1e-3
            seq += 1
        elif r < 0.62:  # a duplicate
            s, t = rng.choice(sent[-300:])
            body = _raw(s, ep, t)
        elif r < 0.68:  # a gap: numbers never sent
            seq += rng.randint(1, 40)
            continue
        elif r < 0.74:  # reordered: a recent number again or one older than the window
            s = max(0, seq - rng.choice((1, 2, 3, 5, 30, 200, 255, 256, 257, 400)))
            t = s * 1e-3
            body = _raw(s, ep, t)
        elif r < 0.78:  # an older epoch, or the peer restarts (a newer one)
            if rng.random() < 0.95:
                e = ep - 1
                body, s, t = _raw(seq, e), seq, seq * 1e-3
            else:
                ep, seq, sent = ep + 1, rng.randint(0, 5), []
                continue
        elif r < 0.86:  # sender-time faults: too soon, backwards, far ahead
            s = seq
            seq += 1
            t = rng.choice(((s - 0.5) * 1e-3, (s - 3) * 1e-3, s * 1e-3 + 5.0, s * 1e-3))
            body = _raw(s, ep, t)
            ahead = t > s * 1e-3 + 1.0  # received when sent: time_future
        else:
            body, s, t = rng.choice(bad), -1, 0.0
        if s >= 0:
            sent.append((s, t))
        if signed:
            fault = rng.random()
            s_ = seq if s < 0 else s  # a malformed body: signed as the next number
            s_ = s_ if fault > 0.06 else s_ + 1  # auth_mismatch
            over = _NONCE if fault > 0.1 or fault < 0.06 else b"x" * 16  # stale_nonce
            body = _AUTH.sign(body, e, s_, over)
            if 0.9 < fault < 0.95:  # a flipped bit: bad_tag
                body = body[:-1] + bytes([body[-1] ^ 1])
            elif fault >= 0.95:
                body = body[:-TRAILER_BYTES] if rng.random() < 0.5 else b"\x80"  # unsigned
        late = max(s, 0) * 1e-3 + 0.05 * rng.random()  # received up to 50 ms after sent
        out.append((body, max(s, 0) * 1e-3 if ahead else late))
    return out


def _trace(signed: bool, seed: int, count: int) -> list[Any]:
    """Every arrival's verdict (the packet, or the reason and message), then the counters."""
    dec = Decoder(session="acc", expect_side="local", fields=("s", "q"), n=2,
                  min_interval_s=0.95e-3, auth=_AUTH if signed else None,
                  nonce=_NONCE if signed else None)
    trace: list[Any] = []
    for data, t_recv in _events(random.Random(seed), signed, count):
        try:
            p = dec.decode(data, t_recv)
        except WireError as e:
            trace.append([e.reason, str(e), dec.new_epoch])
        else:
            trace.append([p.seq, p.t_send_s, {k: v.tolist() for k, v in p.payload.items()},
                          [str(v.dtype) for v in p.payload.values()], dec.new_epoch])
    trace.append([dec.stats.as_dict(), dec.stats.uncounted, dict(dec.stats.last_message),
                  dec.seq_summary()])
    return trace


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


#: the traces' digests as the decoder gave them before the receive path was made leaner (its
#: verdicts are the protocol: a change that is meant to alter one re-pins them, and says so)
MIXED_TRACES = {
    (False, 1): "33aaac479dbcefcf50c990cba5a8b4a940d24ac02d44616f6742ec1502897ebc",
    (False, 2): "c27270112658c24580132f71f4daa8b3701681ff949904ccb192c3e87c3082c3",
    (True, 2): "7d8b4155ef7dfbdc91adfeb1aca6dd180e0c3ba4d75c9d2becddbfd6acf43092",
    (True, 3): "f65c501047b090c9ed0b6b3feffc61de2c9f1a69a406c0c79c09b920c986a027",
}


@pytest.mark.parametrize(("signed", "seed"), sorted(MIXED_TRACES))
def test_verdicts_and_counters_over_a_mixed_stream_are_pinned(signed: bool, seed: int) -> None:
    """In order, duplicates, reordered, gaps, older than the window, old and new epochs,
    sender-time faults, malformed, and (signed) bad tags, stale nonces and mismatches: each
    arrival's verdict and message, and the counters after, are the pinned ones."""
    trace = _trace(signed, seed, 3000)
    reasons = {t[0] for t in trace[:-1] if isinstance(t[0], str)}
    assert {"replay", "old_seq", "old_epoch", "too_fast", "time_backwards", "time_future",
            "keys", "version", "fields", "dimension", "type", "non_finite"} <= reasons
    assert trace[-1][0]["peer_restarts"] >= 2
    if signed:
        assert {"bad_tag", "unsigned", "stale_nonce", "auth_mismatch"} <= reasons
    else:
        assert "range" in reasons  # signed: the trailer's epoch is checked, auth_mismatch
    assert _digest(trace) == MIXED_TRACES[(signed, seed)], trace[-1]  # the counters
