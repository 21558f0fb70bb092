"""The bare baselines ``teleop bench rt`` measures the runtime against, in the same run.

Each is a small process (``python -m teleopnet.bench_baselines KIND ...``) that does only what
any 1 kHz Zenoh application must do, with the sites' and the proxy's message sizes, rates, QoS
and Zenoh configuration, and prints ``READY`` then one JSON summary line (CPU from
``getrusage`` over the run's wall time, as the sites and the proxy report theirs):

- ``exchange``: one end of a bare zenoh-python exchange. On ``RtClock``'s 1 kHz schedule it
  drains a ``RingChannel`` subscriber with ``try_recv`` (and takes each sample's bytes) and
  publishes a 60-byte packet (``seq``, the tick's deadline on its clock, padding) with the
  control QoS (express, ``REAL_TIME``, ``DROP``, best effort). Two of them, through a
  ``forwarder`` or directly, stand for remote + local: the ``CPU vs bare exchange`` ratio.
  With a ``WIRE`` argument it speaks teleopnet's wire format instead: each tick it decodes
  every received sample with a real ``teleopnet.wire.Decoder`` (the sites' validation and
  stream checks) and publishes ``teleopnet.wire.encode`` of a packet with the law's fields,
  and nothing else: no law, no arm, no telemetry. The pair's CPU against the bare pair's is
  what the wire format alone costs a 1 kHz loop, the floor of any site that speaks it.
- ``forwarder``: subscribes to both ``exchange`` outputs (callback in Zenoh's receive thread,
  as the proxy), holds each sample for the delay in a heap (a release thread sleeps on a
  condition to the earliest due time; with zero delay it republishes from the callback, as the
  proxy) and republishes it on the other end's input key, with the proxy's Zenoh queue
  settings. Stands for ``teleop-netem``: the ``proxy CPU vs bare forwarder`` ratio.
- ``sleep``: a 1 kHz ``RtClock`` loop that does nothing: the period-jitter floor of the machine
  at that moment (run beside every case).

Keys: ``teleop/<session>/<side>/out`` and ``.../in`` as the sites (``teleopnet.transport``).
"""

from __future__ import annotations

import heapq
import json
import resource
import signal
import struct
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

#: seq (int64), the tick's deadline on the sender's clock (float64 s), padding: 60 bytes, the
#: size of a teleop packet of two 2-vectors (msgpack)
PACKET = struct.Struct("<qd44x")


class _Stop:
    def __init__(self) -> None:
        self.set = False
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handler)

    def _handler(self, signum: int, frame: Any) -> None:
        self.set = True


def _cpu(ru0: Any, ru1: Any, wall: float) -> float:
    return (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0


def _matching(pub: Any) -> bool:
    ms = pub.matching_status
    return bool(getattr(ms, "matching", ms))


def _clock_loop(duration_s: float, rate_hz: float, phase_s: float, fifo: bool,
                stop: _Stop, tick: Any = None) -> dict[str, Any]:
    """The loop of ``exchange`` and ``sleep``: ``RtClock`` as the sites run it."""
    from teleopnet.rt_clock import RtClock, try_sched_fifo

    note = try_sched_fifo(50) if fifo else None
    clock = RtClock(rate_hz, phase_offset_s=phase_s)
    n = round(duration_s * rate_hz)
    wall0 = time.monotonic()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    clock.start()
    k = 0
    while k < n and not stop.set:
        t = clock.wait()
        if tick is not None:
            tick(k, t)
        k += 1
    wall = max(time.monotonic() - wall0, 1e-9)
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    return {"cpu_percent": _cpu(ru0, ru1, wall), "wall_s": wall, "t0_mono_ns": clock.t0_ns,
            "sched_fifo": fifo and note is None, **clock.summary()}


def sleep_main(argv: Sequence[str]) -> int:
    """``sleep DURATION_S RATE_HZ PHASE_S FIFO(0|1)``."""
    from teleopnet.rt_clock import set_timer_slack

    duration_s, rate_hz, phase_s, fifo = (float(argv[0]), float(argv[1]), float(argv[2]),
                                          argv[3] == "1")
    set_timer_slack(1)
    stop = _Stop()
    print("READY sleep", flush=True)
    out = _clock_loop(duration_s, rate_hz, phase_s, fifo, stop)
    print(json.dumps({"kind": "sleep", **out}), flush=True)
    return 0


def wire_arg(session: str, sends: Sequence[str], receives: Sequence[str], n: int) -> str:
    """The ``WIRE`` argument of ``exchange``: what a site of ``session`` sends and receives."""
    return json.dumps({"session": session, "sends": list(sends), "receives": list(receives),
                       "n": n})


def _wire_tick(name: str, wire: dict[str, Any], rate_hz: float, put: Any, try_recv: Any,
               count: list[int]) -> Any:
    """``exchange``'s tick speaking the wire format (module doc): the sites' ``Decoder``
    (as ``sites/runner.py`` builds it, without a key) and ``encode``."""
    import numpy as np

    from teleopnet.packet import Packet
    from teleopnet.wire import Decoder, WireError, encode

    session, n = str(wire["session"]), int(wire["n"])
    peer = "remote" if name == "local" else "local"
    dec = Decoder(session=session, expect_side=peer, fields=wire["receives"], n=n,
                  min_interval_s=0.95 / rate_hz)
    decode = dec.decode
    payload = {f: np.zeros(n) for f in wire["sends"]}
    first = next(iter(payload.values()))

    def tick(k: int, t: float) -> None:
        s = try_recv()
        while s is not None:
            try:
                decode(s.payload.to_bytes(), t)
            except WireError:
                count[1] += 1
            else:
                count[0] += 1
            s = try_recv()
        first[0] = t  # a value that changes, as a site's state
        put(encode(Packet(k, t, payload), session, name))

    return tick


def exchange_main(argv: Sequence[str]) -> int:
    """``exchange NAME LISTEN|- CONNECT,..|- PUB_KEY SUB_KEY DURATION_S RATE_HZ PHASE_S FIFO
    WAIT_PEER_S [WIRE]`` (``WIRE``: :func:`wire_arg`'s JSON; the packets are then
    teleopnet's wire format, and the summary counts the ``rejected`` ones)."""
    import zenoh

    from teleopnet import transport
    from teleopnet.rt_clock import set_timer_slack

    name, listen, connect, pub_key, sub_key = argv[:5]
    duration_s, rate_hz, phase_s = float(argv[5]), float(argv[6]), float(argv[7])
    fifo, wait_peer_s = argv[8] == "1", float(argv[9])
    wire = json.loads(argv[10]) if len(argv) > 10 else None
    set_timer_slack(1)
    stop = _Stop()
    cfg = transport.zenoh_config([] if listen == "-" else [listen],
                                 [] if connect == "-" else connect.split(","))
    zs = transport.open_session(cfg)
    pub = zs.declare_publisher(pub_key, **transport.CONTROL_QOS)
    sub = zs.declare_subscriber(sub_key, zenoh.handlers.RingChannel(64))
    try:
        t_end = time.monotonic() + wait_peer_s
        while wait_peer_s > 0 and not _matching(pub) and time.monotonic() < t_end:
            time.sleep(0.01)
        print(f"READY {name}", flush=True)
        put, try_recv, pack = pub.put, sub.try_recv, PACKET.pack
        count = [0, 0]  # received (decoded, with WIRE), rejected (WIRE)

        def tick(k: int, t: float) -> None:
            s = try_recv()
            while s is not None:
                s.payload.to_bytes()
                count[0] += 1
                s = try_recv()
            put(pack(k, t))

        if wire is not None:
            tick = _wire_tick(name, wire, rate_hz, put, try_recv, count)
        out = _clock_loop(duration_s, rate_hz, phase_s, fifo, stop, tick)
    finally:
        transport.close_quietly(sub, pub, zs)
    print(json.dumps({"kind": "exchange", "name": name, "wire": wire is not None,
                      "received": count[0], "rejected": count[1], **out}), flush=True)
    return 0


def forwarder_main(argv: Sequence[str]) -> int:
    """``forwarder LISTEN|- CONNECT SESSION DELAY_S DURATION_S FIFO``."""
    import zenoh

    from teleopnet import transport
    from teleopnet.rt_clock import set_timer_slack, try_sched_fifo

    listen, connect, session = argv[0], argv[1], argv[2]
    delay_s, duration_s, fifo = float(argv[3]), float(argv[4]), argv[5] == "1"
    set_timer_slack(1)
    stop = _Stop()
    cfg = transport.zenoh_config([] if listen == "-" else [listen], [connect])
    # the proxy's queue settings (netem.proxy): the largest real-time queue, 1 ms wait
    cfg.insert_json5("transport/link/tx/queue/size/real_time", "16")
    cfg.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "1000")
    zs = transport.open_session(cfg)
    heap: list[tuple[float, int, Any, bytes]] = []
    cv = threading.Condition()
    state = {"stopping": False, "n": 0, "forwarded": 0}
    pubs = {side: zs.declare_publisher(transport.in_key(session, side), **transport.CONTROL_QOS)
            for side in ("local", "remote")}
    mono = time.monotonic

    def release_loop() -> None:
        if fifo:
            try_sched_fifo(45)
        with cv:
            while not state["stopping"]:
                now = mono()
                while heap and heap[0][0] <= now:
                    _, _, pub, data = heapq.heappop(heap)
                    pub.put(data)
                    state["forwarded"] += 1
                if heap:
                    cv.wait(max(0.0, heap[0][0] - mono()))
                else:
                    cv.wait()

    thread = threading.Thread(target=release_loop, name="forwarder-release", daemon=True)
    thread.start()
    subs = []
    for src, dst in (("local", "remote"), ("remote", "local")):
        pub = pubs[dst]

        def cb(sample: Any, pub: Any = pub) -> None:
            data = sample.payload.to_bytes()
            due = mono() + delay_s
            with cv:
                if delay_s <= 0.0:  # as the proxy: no delay, publish from the callback
                    pub.put(data)
                    state["forwarded"] += 1
                    return
                state["n"] += 1
                wake = not heap or due < heap[0][0]
                heapq.heappush(heap, (due, state["n"], pub, data))
                if wake:
                    cv.notify()

        subs.append(zs.declare_subscriber(transport.out_key(session, src),
                                          zenoh.handlers.Callback(cb, indirect=False)))
    print("READY forwarder", flush=True)
    wall0 = time.monotonic()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    t_end = wall0 + duration_s
    while not stop.set and time.monotonic() < t_end:
        time.sleep(0.02)
    wall = max(time.monotonic() - wall0, 1e-9)
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    transport.close_quietly(*subs)
    with cv:
        state["stopping"] = True
        cv.notify_all()
    thread.join(2.0)
    transport.close_quietly(*pubs.values(), zs)
    print(json.dumps({"kind": "forwarder", "cpu_percent": _cpu(ru0, ru1, wall), "wall_s": wall,
                      "forwarded": state["forwarded"], "delay_s": delay_s,
                      "sched_fifo": fifo}), flush=True)
    return 0


def unpack_probe(data: bytes) -> tuple[int, float]:
    """(seq, sender's deadline in s since its first) of an ``exchange`` packet."""
    seq, t = PACKET.unpack_from(data)
    return int(seq), float(t)


MAINS = {"sleep": sleep_main, "exchange": exchange_main, "forwarder": forwarder_main}

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in MAINS:
        raise SystemExit(f"usage: python -m teleopnet.bench_baselines {{{','.join(MAINS)}}} ...")
    raise SystemExit(MAINS[sys.argv[1]](sys.argv[2:]))
