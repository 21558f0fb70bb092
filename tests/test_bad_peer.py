"""A peer misbehaving at the boundary (issue 13, part 6), in a deterministic lockstep of the two
real-time halves (the runner's Site and Decoder objects, the wire format in between, 100 ms each
way): a peer sending at 10× the rate, bursts of far-future and far-past timestamps, a clock that
jumps forward or back. Each is bounded (counted drops by reason; the runner reports the first of
each reason once), and the remote arm never goes beyond what it does with the genuine stream."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from teleopnet.packet import Packet
from teleopnet.rt_site import build_site
from teleopnet.wire import FUTURE_RESYNC, Decoder, WireError, encode

DELAY_TICKS = 100
N_TICKS = 2500
SESSION = "bad-peer"
Hostile = Callable[[int, Packet], list[Packet]]  # local's k-th packet → what the remote gets


def run(hostile: Hostile | None, min_interval: bool = True) -> dict[str, Any]:
    _, _, loc = build_site("local", "push-release", None, None, None)
    sc, _, rem = build_site("remote", "push-release", None, None, None)
    dt = sc.dt_s
    mi = 0.95 * dt if min_interval else 0.0
    dec_r = Decoder(session=SESSION, expect_side="local", fields=rem.receives, n=rem.n,
                    min_interval_s=mi)
    dec_l = Decoder(session=SESSION, expect_side="remote", fields=loc.receives, n=loc.n,
                    min_interval_s=mi)
    to_r: dict[int, list[bytes]] = {}
    to_l: dict[int, list[bytes]] = {}
    q_r = np.zeros((N_TICKS, rem.n))
    states: list[str] = []
    seq = [0]

    def deliver(dec: Decoder, box: dict[int, list[bytes]], k: int, t: float) -> list[Packet]:
        out = []
        for data in box.pop(k, []):
            try:
                out.append(dec.decode(data, t))
            except WireError:
                pass
        return out

    for k in range(N_TICKS):
        t = k * dt
        pl = loc.tick(t, deliver(dec_l, to_l, k, t))
        pkts = hostile(k, pl) if hostile is not None else [pl]
        for p in pkts:  # the peer numbers what it sends itself
            p = Packet(seq[0], p.t_send_s, p.payload)
            seq[0] += 1
            to_r.setdefault(k + DELAY_TICKS, []).append(encode(p, SESSION, "local", 7))
        pr = rem.tick(t + dt / 2, deliver(dec_r, to_r, k, t + dt / 2))
        to_l.setdefault(k + DELAY_TICKS, []).append(encode(pr, SESSION, "remote", 9))
        q_r[k] = rem.q
        states.append(rem.safety.state if rem.safety is not None else "")
    return {"q": q_r, "by": dict(dec_r.stats.rejected_by_reason), "states": states,
            "accepted": dec_r.stats.accepted}


@pytest.fixture(scope="module")
def genuine() -> dict[str, Any]:
    return run(None)


def ten_times(k: int, p: Packet) -> list[Packet]:
    """A 10 kHz sender: nine more packets per period, q extrapolated along dq."""
    dt = 1e-3
    out = [p]
    for j in range(1, 10):
        pl = dict(p.payload)
        pl["q"] = p.payload["q"] + p.payload["dq"] * (j * dt / 10)
        out.append(Packet(0, p.t_send_s + j * dt / 10, pl))
    return out


def burst(shift_s: float, start: int = 1000, n: int = 50) -> Hostile:
    def f(k: int, p: Packet) -> list[Packet]:
        if start <= k < start + n:
            return [Packet(0, p.t_send_s + shift_s, p.payload)]
        return [p]
    return f


def jump(shift_s: float, start: int = 1000) -> Hostile:
    def f(k: int, p: Packet) -> list[Packet]:
        return [Packet(0, p.t_send_s + (shift_s if k >= start else 0.0), p.payload)]
    return f


def within_genuine(q: np.ndarray, g: np.ndarray, tol: float = 1e-3) -> bool:
    """Every joint stays inside the genuine run's range (± tol)."""
    return bool(np.all(q >= g.min(axis=0) - tol) and np.all(q <= g.max(axis=0) + tol))


def test_ten_times_the_rate_is_cut_to_the_nominal_rate(genuine: dict[str, Any]) -> None:
    r = run(ten_times)
    assert r["by"] == {"too_fast": 9 * (N_TICKS - DELAY_TICKS)}  # counted, by reason
    assert r["accepted"] == genuine["accepted"]
    assert np.array_equal(r["q"], genuine["q"])  # what the law does with the genuine stream


def test_ten_times_the_rate_without_the_limit_changes_the_motion(genuine: dict[str, Any]
                                                                  ) -> None:
    """The control case: without the minimum interval the extra packets are applied."""
    r = run(ten_times, min_interval=False)
    assert r["accepted"] == 10 * genuine["accepted"]
    assert not np.array_equal(r["q"], genuine["q"])


@pytest.mark.parametrize(("name", "hostile", "reason"), [
    ("far future", burst(1e6), "time_future"),
    ("far past", burst(-1e6), "time_backwards"),
])
def test_far_timestamps_are_dropped(genuine: dict[str, Any], name: str, hostile: Hostile,
                                    reason: str) -> None:
    r = run(hostile)
    assert r["by"] == {reason: 50}, name
    assert within_genuine(r["q"], genuine["q"]), name
    assert "safe-hold" not in r["states"]  # 50 ms of drops: within the watchdog


def test_clock_jump_forward_resyncs_after_the_resync_count(genuine: dict[str, Any]) -> None:
    r = run(jump(5.0))
    assert r["by"] == {"time_future": FUTURE_RESYNC - 1}  # then the jump is taken as real
    assert within_genuine(r["q"], genuine["q"])
    assert r["states"][-1] == "running"  # coupled again (through the resume ramp)


def test_clock_jump_back_holds_safe(genuine: dict[str, Any]) -> None:
    """CLOCK_MONOTONIC never goes back: a peer whose clock does is refused until it restarts
    (a new epoch); the watchdog holds the arm meanwhile."""
    r = run(jump(-5.0))
    assert set(r["by"]) == {"time_backwards"}
    assert r["by"]["time_backwards"] == N_TICKS - 1000 - DELAY_TICKS
    assert r["states"][-1] == "safe-hold"
    assert within_genuine(r["q"], genuine["q"])
