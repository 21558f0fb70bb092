"""The plant messages on the message layer: a state or command that is malformed, non-finite,
of another DOF, replayed, late, of an older epoch, unsigned or forged is counted under its
reason and never returned; a valid one round-trips."""

from __future__ import annotations

import math
import time

import pytest

from teleopnet.auth import Authenticator
from teleopnet.plant.messages import (
    REASONS,
    PlantCommandMessage,
    PlantDecoder,
    PlantMessageError,
    PlantStateMessage,
    encode_command,
    encode_state,
)
from teleopnet.schemas import ENCODER

KEY = Authenticator(b"0123456789abcdef0123456789abcdef")
EP = time.time_ns()


def state(seq: int = 0, q: tuple[float, ...] = (0.1, 0.2), ep: int = EP, **kw: object) -> bytes:
    args = dict(session="s", side="remote", epoch=ep, seq=seq, t_s=seq * 1e-3, dt_s=1e-3, q=q,
                dq=(0.0, -0.5), tau=(1.0, 2.0), tau_ext=(), gcomp=False, status="running")
    args.update(kw)
    return encode_state(**args)  # type: ignore[arg-type]


def states(**kw: object) -> PlantDecoder:
    return PlantDecoder(PlantStateMessage, "s", "remote", 2, **kw)  # type: ignore[arg-type]


def refused(dec: PlantDecoder, data: bytes) -> str:
    before = dec.stats.accepted
    with pytest.raises(PlantMessageError) as e:
        dec.decode(data)
    assert dec.stats.accepted == before  # never used
    assert e.value.reason in REASONS
    assert "\n" not in str(e.value)
    return e.value.reason


def test_a_valid_state_and_command_round_trip() -> None:
    m = states().decode(state(7, (0.25, -1.5)))
    assert (m.seq, m.q, m.dq, m.tau, m.status) == (7, [0.25, -1.5], [0.0, -0.5], [1.0, 2.0],
                                                    "running")
    cmd = PlantDecoder(PlantCommandMessage, "s", "remote", 2).decode(encode_command(
        "s", "remote", EP, 3, 0.5, 7, (1.0, 2.0), ((0.1, 0.2), (0.0, 0.0), (5.0, 5.0),
                                                   (1.0, 1.0))))
    assert (cmd.ref, cmd.mode, cmd.K, cmd.tau) == (7, "impedance", [5.0, 5.0], [1.0, 2.0])


@pytest.mark.parametrize(("data", "reason"), [
    (state(q=(math.nan, 0.2)), "non_finite"),
    (state(tau=(math.inf, 0.0)), "non_finite"),
    (state(q=(0.1, 0.2, 0.3)), "dimension"),
    (state(tau_ext=(0.0,)), "dimension"),
    (state(session="other"), "session"),
    (state(side="local"), "side"),
    (state(status="flying"), "range"),
    (b"\x93\x01\x02\x03", "not_map"),
    (b"\xc1", "not_msgpack"),
    (bytes(9000), "too_large"),
])
def test_a_bad_state_is_counted_by_reason(data: bytes, reason: str) -> None:
    dec = states()
    assert refused(dec, data) == reason
    assert dec.stats.rejected_by_reason == {reason: 1}


def test_an_int_where_a_float_belongs_is_a_type_error() -> None:
    raw = ENCODER.encode({"v": 1, "ses": "s", "kind": "plant-state", "side": "remote",
                          "ep": EP, "seq": 0, "t": 0.0, "dt": 1e-3, "q": [0, 0.2],
                          "dq": [0.0, 0.0], "tau": [0.0, 0.0], "tau_ext": [], "gcomp": False,
                          "status": "running"})
    assert refused(states(), raw) == "type"


def test_a_plant_at_another_rate_is_refused() -> None:
    dec = states(dt_s=1e-3)
    assert refused(dec, state(0, dt_s=2e-3)) == "range"  # a 500 Hz plant, a 1 kHz site
    assert dec.decode(state(1)).seq == 1


def test_a_command_is_not_a_state() -> None:
    cmd = encode_command("s", "remote", EP, 0, 0.0, 0, (1.0, 2.0))
    assert refused(states(), cmd) == "kind"


def test_replayed_late_and_old_epoch_states_are_refused() -> None:
    dec = states()
    dec.decode(state(5))
    assert refused(dec, state(5)) == "replay"
    dec.decode(state(9))
    assert refused(dec, state(7)) == "late"  # older than the newest, which is in use
    assert refused(dec, state(10, ep=EP - 1)) == "old_epoch"
    dec.decode(state(0, ep=EP + 1))  # a restarted plant: a newer epoch starts over
    assert dec.new_epoch and dec.stats.restarts == 1
    assert dec.stats.rejected_by_reason == {"replay": 1, "late": 1, "old_epoch": 1}


def test_with_a_key_unsigned_and_forged_states_are_refused() -> None:
    dec = states(auth=KEY)
    assert refused(dec, b"\x80" * 10) == "unsigned"  # no room for a trailer
    assert refused(dec, state(0)) == "bad_tag"  # an unsigned plant's state (the protocol's rule)
    other = Authenticator(b"another key of 32 bytes, exactly")
    assert refused(dec, state(1, auth=other)) == "bad_tag"
    signed = state(2, auth=KEY)
    tampered = signed[:20] + bytes([signed[20] ^ 1]) + signed[21:]
    assert refused(dec, tampered) == "bad_tag"
    assert dec.decode(signed).seq == 2
    assert refused(dec, signed) == "replay"
    assert dec.stats.rejected_by_reason == {"unsigned": 1, "bad_tag": 3, "replay": 1}


def test_bad_commands_are_counted_by_reason() -> None:
    dec = PlantDecoder(PlantCommandMessage, "s", "remote", 2)
    imp = ((0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (0.0, 0.0))
    assert refused(dec, encode_command("s", "remote", EP, 0, 0.0, 0, (1.0, 2.0), imp)) == "range"
    short = ((0.0,), (0.0, 0.0), (1.0, 1.0), (0.0, 0.0))
    assert refused(dec, encode_command("s", "remote", EP, 1, 0.0, 0, (1.0, 2.0), short)
                   ) == "dimension"
    assert refused(dec, encode_command("s", "remote", EP, 2, 0.0, 0, (math.nan, 2.0))
                   ) == "non_finite"
    assert refused(dec, encode_command("s", "remote", EP, 3, 0.0, 0, (1.0,))) == "dimension"
