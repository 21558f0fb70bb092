"""Benchmark of the hardened channel: µs per packet to encode, sign, verify and decode, to reject
a hostile packet, and the cost of energy-bounded wave loss and TDPA on a Site tick.

Run: ``python tests/bench/bench_receive_path.py`` (not collected by pytest). Medians of 7 rounds
of 20 000 calls (planar2, scattering-tracking: two 2-vectors per packet).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.auth import Authenticator
from teleopnet.laws import get_law
from teleopnet.packet import Packet
from teleopnet.scenario import load_scenario
from teleopnet.site import ReceivePolicy
from teleopnet.wire import Decoder, WireError, encode

N = 20_000
ROUNDS = 7


def per_call_us(fn: Callable[[int], Any], n: int = N) -> float:
    times = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def main() -> None:
    auth = Authenticator(b"k" * 32)
    payload = {"s_plus": np.array([0.1, -0.2]), "q": np.array([0.3, 0.4])}
    fields = ("s_plus", "q")
    pkts = [Packet(i, i * 1e-3, payload) for i in range(N)]
    bodies = [encode(p, "bench", "local", 1) for p in pkts]
    signed = [auth.sign(b, 1, i) for i, b in enumerate(bodies)]
    rows: list[tuple[str, float]] = []
    rows.append(("encode", per_call_us(lambda i: encode(pkts[i], "bench", "local", 1))))
    rows.append(("sign (HMAC-SHA256)", per_call_us(lambda i: auth.sign(bodies[i], 1, i))))

    def fresh(a: Authenticator | None) -> Decoder:
        return Decoder(session="bench", expect_side="local", fields=fields, n=2, auth=a)

    state: dict[str, Any] = {}

    def dec(data: list[bytes], a: Authenticator | None) -> Callable[[int], Any]:
        def f(i: int) -> Any:
            if i == 0:
                state["d"] = fresh(a)
            return state["d"].decode(data[i], i * 1e-3)
        return f

    rows.append(("decode + stream checks", per_call_us(dec(bodies, None))))
    rows.append(("verify + decode + stream checks", per_call_us(dec(signed, auth))))
    decode_one = dec(bodies, None)

    def exchange(i: int) -> None:  # ``teleop bench rt``'s wire exchange: one in, one out a tick
        decode_one(i)
        encode(Packet(i, i * 1e-3, payload), "bench", "remote", 1)

    rows.append(("decode + encode (the wire exchange's tick)", per_call_us(exchange)))
    bad = bytes(range(100))

    def reject(i: int) -> None:
        try:
            state["r"].decode(bad, 0.0)
        except WireError:
            pass

    state["r"] = fresh(auth)
    rows.append(("reject an unsigned packet (bad_tag)", per_call_us(reject)))

    sc = load_scenario("push-release").for_dof(2)
    law = get_law("scattering-tracking")
    gains = lockstep.make_gains(law, sc)
    arm = Arm.load("planar2")
    from dataclasses import replace

    for label, pol in (("Site tick, wave_loss=zero", ReceivePolicy()),
                       ("Site tick, energy-bounded", ReceivePolicy(wave_loss="energy-bounded")),
                       ("Site tick, energy-bounded + TDPA",
                        ReceivePolicy(wave_loss="energy-bounded", tdpa=True))):
        sc_p = replace(sc, policy=pol)
        extra = {"tdpa_E": np.zeros(2)} if pol.tdpa else {}
        ins = [Packet(i, i * 1e-3, {**payload, **extra}) for i in range(5000)]

        def tick(i: int, sc_p: Any = sc_p, ins: list[Packet] = ins) -> None:
            if i == 0:  # a fresh site per round (built outside the timed ticks' budget)
                state["site"] = lockstep.build_site(sc_p, law, gains, "remote", arm)
            state["site"].tick(i * 1e-3, [ins[i]] if i % 10 else [])  # 10 % lost

        rows.append((label, per_call_us(tick, n=5000)))
    w = max(len(r[0]) for r in rows)
    print(f"{'operation':<{w}}  µs/call (median of {ROUNDS})")
    for name, us in rows:
        print(f"{name:<{w}}  {us:8.2f}")


if __name__ == "__main__":
    main()
