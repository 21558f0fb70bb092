"""The envelope (teleopnet.envelope): one replay window for every receiver, the epoch rules, the
signed trailer's order, and the security reasons as counters of their own."""

from __future__ import annotations

from collections.abc import Callable

import msgpack
import numpy as np
import pytest

from teleopnet import envelope, wire
from teleopnet.arm import Arm
from teleopnet.auth import NO_NONCE, Authenticator
from teleopnet.envelope import REPLAY_WINDOW, SECURITY_REASONS, ReplayWindow
from teleopnet.errors import WireError
from teleopnet.laws import get_law
from teleopnet.operator import messages
from teleopnet.operator.messages import Setpoint, SetpointDecoder, encode_setpoint
from teleopnet.packet import Packet
from teleopnet.site import Site
from teleopnet.wire import Decoder, encode

EP = 1_700_000_000_000_000_000
KEY = b"0123456789abcdef0123456789abcdef"
NEWEST = 1001
#: (seq, the window's verdict): the first, the next (the window slides), their repeats, a late
#: one inside the window, its repeat, the first number beyond the window, the last one inside
SCRIPT = [(NEWEST - 1, "new"), (NEWEST, "new"), (NEWEST, "seen"), (NEWEST - 1, "seen"),
          (990, "new"), (990, "seen"), (NEWEST - REPLAY_WINDOW, "seen"),
          (NEWEST - REPLAY_WINDOW + 1, "new")]


def _site_user() -> Callable[[int], str]:
    law = get_law("p+d")
    site = Site("remote", law, law.GainsT(), Arm.load("planar2"), 1e-3, np.zeros(2))

    def feed(seq: int) -> str:
        before = site.received
        site.receive(0.0, Packet(seq, seq * 1e-3, {"q": np.zeros(2)}))
        return "new" if site.received > before else "seen"
    return feed


def _wire_user() -> Callable[[int], str]:
    dec = Decoder(session="s", expect_side="local", fields=("q",), n=2)

    def feed(seq: int) -> str:
        try:
            dec.decode(encode(Packet(seq, seq * 1e-3, {"q": np.zeros(2)}), "s", "local", EP))
        except WireError as e:
            assert e.reason in ("replay", "old_seq"), e
            return "seen"
        return "new"
    return feed


def _setpoint_user() -> Callable[[int], str]:
    dec = SetpointDecoder("s", 2)

    def feed(seq: int) -> str:
        try:
            dec.decode(encode_setpoint(Setpoint("joint", (0.0, 0.0), True, seq, 0.0, EP), "s"))
        except WireError as e:
            assert e.reason in ("replay", "old_seq", "late"), e
            return "new" if e.reason == "late" else "seen"  # late: new to the window
        return "new"
    return feed


@pytest.mark.parametrize("user", [_site_user, _wire_user, _setpoint_user],
                         ids=["site", "wire.Decoder", "SetpointDecoder"])
def test_every_receiver_follows_the_one_replay_window(user: Callable[[], Callable[[int], str]]
                                                      ) -> None:
    """The site, the packet decoder and the set-point decoder give the same verdict on the same
    numbers: each is :class:`ReplayWindow`'s (the decoders' ``status``/``mark``, the site's
    ``take``), so a regression of the window fails its users here."""
    feed = user()
    assert [feed(seq) for seq, _ in SCRIPT] == [v for _, v in SCRIPT]


def test_the_window_itself() -> None:
    w = ReplayWindow(4)
    assert [w.take(s) for s in (10, 10, 7, 6, 7, 11, 8, 8, 7)] == [
        True, False, True, False, False, True, True, False, False]
    w.reset()
    assert w.take(0) and not w.take(0)
    w.restart(5)
    assert not w.take(5) and w.take(4)
    w = ReplayWindow(4)
    w.mark(10)
    w.mark(8)
    assert [w.status(s) for s in (11, 10, 9, 8, 7, 6)] == [
        envelope.NEWER, envelope.REPEAT, envelope.LATE, envelope.REPEAT, envelope.LATE,
        envelope.OUTSIDE]
    huge = ReplayWindow()
    assert huge.take(2**62) and huge.take(0) is False and huge.take(2**62 + 1)


def test_epochs_are_the_same_rule_for_both_decoders() -> None:
    """An older epoch is ``old_epoch``; a newer one is a restart and starts the window over."""
    pkt = Packet(5, 0.005, {"q": np.zeros(2)})
    sp = Setpoint("joint", (0.0, 0.0), True, 5, 0.0, EP)
    dec, spdec = Decoder(session="s", expect_side="local", fields=("q",), n=2), \
        SetpointDecoder("s", 2)
    dec.decode(encode(pkt, "s", "local", EP))
    spdec.decode(encode_setpoint(sp, "s"))
    for call in (lambda: dec.decode(encode(pkt, "s", "local", EP - 1)),
                 lambda: spdec.decode(encode_setpoint(Setpoint("joint", (0.0, 0.0), True, 6,
                                                               0.0, EP - 1), "s"))):
        with pytest.raises(WireError) as ei:
            call()
        assert ei.value.reason == "old_epoch"
    dec.decode(encode(pkt, "s", "local", EP + 1))  # the same seq, a restarted sender
    spdec.decode(encode_setpoint(Setpoint("joint", (0.0, 0.0), True, 5, 0.0, EP + 1), "s"))
    assert dec.new_epoch and spdec.new_epoch
    assert dec.stats.restarts == spdec.stats.restarts == 1


def test_the_tag_is_checked_before_msgpack_reads_a_byte() -> None:
    """A signed body that is not msgpack at all: with a wrong tag it is ``bad_tag`` (nothing
    parsed it); with the right tag the decoder then finds it is not msgpack."""
    auth = Authenticator(KEY)
    body = b"\xc1" * 20  # not msgpack
    good = envelope.seal(body, auth, EP, 1)
    assert envelope.open_signed(good, auth, None, WireError) == (body, EP, 1)
    bad = good[:-1] + bytes([good[-1] ^ 1])
    with pytest.raises(WireError) as ei:
        envelope.open_signed(bad, auth, None, WireError)
    assert ei.value.reason == "bad_tag"
    nonce = bytes(range(16))
    with pytest.raises(WireError) as ei:
        envelope.open_signed(good, auth, nonce, WireError)  # signed over NO_NONCE
    assert ei.value.reason == "stale_nonce"
    assert envelope.open_signed(envelope.seal(body, auth, EP, 1, nonce), auth, nonce,
                                WireError)[0] == body
    assert envelope.seal(body, None, EP, 1) == body and NO_NONCE != nonce


def test_security_reasons_are_counted_each_on_its_own() -> None:
    """Every security reason is a reason of a decoder (never merged into another)."""
    assert set(SECURITY_REASONS) <= set(wire.REASONS) | set(messages.REASONS)
    auth = Authenticator(KEY)
    dec = SetpointDecoder("s", 2, auth)
    body = msgpack.packb({"v": 1}, use_bin_type=True)
    for data in (b"\x80", body + bytes(64), auth.sign(body, EP, 1)):
        with pytest.raises(WireError):
            dec.decode(data)
    assert dec.stats.rejected_by_reason == {"unsigned": 1, "bad_tag": 1, "keys": 1}
