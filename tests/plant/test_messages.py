"""The plant messages on the message layer: a state or command that is malformed, non-finite,
of another DOF, replayed, late, of an older epoch, unsigned or forged is counted under its
reason and never returned; a valid one round-trips. Signed, each is over its receiver's nonce
of this run: a recorded stream replayed into a freshly started receiver is ``stale_nonce``."""

from __future__ import annotations

import math
import time

import pytest

from teleopnet.auth import NO_NONCE, Authenticator, new_nonce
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
    raw = ENCODER.encode({"v": 2, "ses": "s", "kind": "plant-state", "side": "remote",
                          "ep": EP, "seq": 0, "t": 0.0, "dt": 1e-3, "q": [0, 0.2],
                          "dq": [0.0, 0.0], "tau": [0.0, 0.0], "tau_ext": [], "gcomp": False,
                          "status": "running", "nonce": "00" * 16})
    assert refused(states(), raw) == "type"


def test_a_plant_off_the_sites_grid_is_refused() -> None:
    """A plant's period is a whole multiple of its site's (the site holds each state that
    many ticks): a 500 Hz plant beside a 1 kHz site is accepted; a faster plant, or one off the
    grid, is ``range``."""
    dec = states(dt_s=1e-3)
    assert dec.decode(state(0, dt_s=2e-3)).seq == 0  # a 500 Hz plant, a 1 kHz site
    assert refused(dec, state(1, dt_s=5e-4)) == "range"  # 2 kHz: faster than the site
    assert refused(dec, state(2, dt_s=1.5e-3)) == "range"  # 667 Hz: off the grid
    assert refused(dec, state(3, dt_s=20e-3)) == "range"  # 50 Hz: more than 10 site ticks
    assert dec.decode(state(4)).seq == 4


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


def test_a_state_carries_the_plants_nonce() -> None:
    plant = new_nonce()
    dec = states()
    assert dec.peer_nonce == NO_NONCE
    m = dec.decode(state(0, plant_nonce=plant))
    assert bytes.fromhex(m.nonce) == plant and dec.peer_nonce == plant
    assert refused(dec, state(1).replace(b"0" * 32, b"X" * 32)) == "type"  # not hex


def test_signed_states_are_over_the_sites_nonce() -> None:
    site = new_nonce()
    dec = states(auth=KEY, nonce=site)
    assert dec.decode(state(0, auth=KEY, nonce=site)).seq == 0
    assert refused(dec, state(1, auth=KEY)) == "stale_nonce"  # before the plant saw it
    assert refused(dec, state(2, auth=KEY, nonce=new_nonce())) == "stale_nonce"
    assert dec.stats.rejected_by_reason == {"stale_nonce": 2}


def test_a_recorded_stream_replayed_after_a_restart_is_refused() -> None:
    """A site and a plant run; then each receiver restarts (a fresh decoder, a fresh nonce) and
    the other's recorded stream of the first run is replayed into it: every message refused
    as ``stale_nonce``. The new run's own messages are accepted."""
    site1, plant1 = new_nonce(), new_nonce()
    rec_states = [state(k, auth=KEY, nonce=site1, plant_nonce=plant1) for k in range(20)]
    rec_commands = [encode_command("s", "remote", EP, k, k * 1e-3, k, (1.0, 2.0), auth=KEY,
                                   nonce=plant1) for k in range(20)]
    run1_site = states(auth=KEY, nonce=site1)
    run1_plant = PlantDecoder(PlantCommandMessage, "s", "remote", 2, auth=KEY, nonce=plant1)
    assert [run1_site.decode(d).seq for d in rec_states] == list(range(20))
    assert [run1_plant.decode(d).seq for d in rec_commands] == list(range(20))
    # the restarted receivers: fresh decoders (no stream history) and fresh nonces
    site2, plant2 = new_nonce(), new_nonce()
    run2_site = states(auth=KEY, nonce=site2)
    run2_plant = PlantDecoder(PlantCommandMessage, "s", "remote", 2, auth=KEY, nonce=plant2)
    for d in rec_states:
        assert refused(run2_site, d) == "stale_nonce"
    for d in rec_commands:
        assert refused(run2_plant, d) == "stale_nonce"
    assert run2_site.stats.rejected_by_reason == {"stale_nonce": 20}
    assert run2_plant.stats.rejected_by_reason == {"stale_nonce": 20}
    assert run2_site.decode(state(0, ep=EP + 1, auth=KEY, nonce=site2)).seq == 0
    assert run2_plant.decode(encode_command("s", "remote", EP + 1, 0, 0.0, 0, (1.0, 2.0),
                                            auth=KEY, nonce=plant2)).seq == 0
