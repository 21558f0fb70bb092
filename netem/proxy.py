"""``teleop-netem``: a Zenoh application-level proxy imposing delay, loss and duplication.

It subscribes to each site's output (``teleop/<session>/<side>/out``) and republishes every
surviving packet, unchanged, to the peer's input (``teleop/<session>/<peer>/in``) after the
impairments of that direction (:class:`netem.channel.Direction`: the same models, specs and
seeds the lockstep simulator uses, from the scenario's ``[channel]`` tables, or from flags).

Event-driven, not a tick loop (a tick grid would add its own delay):

- *receive*: a Zenoh callback per direction reads the packet's header (``wire.peek_header``:
  session, side, sequence number and sender time ``f(t)``; a packet that fails is counted as
  rejected and dropped), and under the lock submits the raw bytes to the direction with the
  proxy's monotonic clock as arrival time. The delay models are drawn by the *sender's* time, so
  a sinusoid's phase starts with the sender, as in the simulator. If the new packet is due before
  the release thread's current wake-up, the thread is notified.
- *release*: one thread sleeps on a condition variable until the earliest due release of either
  direction (``Direction.next_due_s``), pops what is due and publishes it with the control QoS
  (express, real-time priority, drop, best effort). A packet due at once (no delay) is published
  by the receive callback itself. Pops and publications happen under the lock, so the two
  threads never reorder a direction.

With ``--plant SIDE`` it also carries that side's site–plant link: the site's commands from
``teleop/<session>/<side>/plant/command/netem`` to the plant's ``.../plant/command``, the
plant's states from ``.../plant/state`` to ``.../plant/state/netem`` (the site runs with
``--plant external --plant-via-proxy``), each way through ``--plant-delay-ms`` and
``--plant-jitter-ms`` (bridges ``<side>_to_plant`` and ``plant_to_<side>``; the delay is drawn by
the message's ``t``).

Ground truth per packet (``--ground-truth PATH.npz`` or ``.csv``, written on exit): direction,
submission index, sequence number, sender time, arrival, drawn delay, scheduled and actual
release (and a duplicate's), dropped, duplicated; proxy times are absolute ``CLOCK_MONOTONIC``
seconds, so the sites' logs (which carry their clock's origin) line up with it on one host.
The exit summary (one JSON line on stdout) gives, per direction, the counts, the one-way delay
imposed (actual release − arrival) and the release error (actual − scheduled) percentiles.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import resource
import sys
import threading
import time
from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from netem.channel import Direction, DirectionSpec
from teleopnet.errors import ConfigError
from teleopnet.netem_cli import build_parser, direction_specs
from teleopnet.process import StopFlag, emit_summary, run_main
from teleopnet.rt_clock import Histogram, set_timer_slack, try_sched_fifo
from teleopnet.wire import WireError, peek_header

DIRECTIONS = (("local", "remote"), ("remote", "local"))


def _ns() -> int:
    return time.monotonic_ns()


class _PlantHeader(msgspec.Struct):
    """What the proxy reads of a plant message (``teleopnet.plant.messages``): the rest is
    forwarded unread."""

    ses: str
    side: str
    seq: int
    t: float


_PLANT_HEADER = msgspec.msgpack.Decoder(_PlantHeader)


def peek_plant(body: bytes) -> tuple[str, str, int, float]:
    """(session, side, seq, sender time) of a plant state or command (its trailer removed);
    :class:`WireError` if it is not one."""
    try:
        h = _PLANT_HEADER.decode(body)
    except (msgspec.DecodeError, msgspec.ValidationError) as e:
        raise WireError("not_msgpack", f"not a plant message ({' '.join(str(e).split())[:80]})"
                        ) from None
    return h.ses, h.side, h.seq, h.t


class _Item:
    """A packet in flight: submission index, bytes, arrival, its copies' scheduled releases
    (sorted; the heap pops a packet's copies in that order), the original copy's, and how many
    copies were released."""

    __slots__ = ("arrival", "data", "index", "original", "pops", "releases")

    def __init__(self, index: int, data: bytes, arrival: float) -> None:
        self.index = index
        self.data = data
        self.arrival = arrival
        self.pops = 0
        self.releases: list[float] = []
        self.original = math.nan


class Bridge:
    """One direction: ``src`` site's output → impairments → ``dst`` site's input; or, for a
    plant link (``plant_side``), that side's site ↔ its plant (:func:`plant_bridges`)."""

    def __init__(self, src: str, dst: str, spec: DirectionSpec, seed: int, record: bool,
                 plant_side: str | None = None) -> None:
        self.src, self.dst = src, dst
        self.name = f"{src}_to_{dst}"
        #: the ``side`` its messages carry (a plant message names the arm's side both ways)
        self.side = plant_side or src
        self.plant = plant_side is not None
        self.sub_key = self.pub_key = ""  # set by Proxy.keys()
        self.direction: Direction[_Item] = Direction(spec, seed=seed, record_ground_truth=record)
        self.record = record
        self.rejected = 0
        self.rejected_by_reason: dict[str, int] = {}
        self.published = 0
        self.publish_errors = 0
        self.release_error = Histogram(max_us=100_000)
        self.imposed_delay = Histogram(max_us=10_000_000, bin_us=10)
        # per submitted packet (index = submission order), when recording
        self.seq = array("q")
        self.actual = array("d")
        self.actual_dup = array("d")
        self.pub: Any = None
        self.last_delay_s: float | None = None  # drawn for the newest packet (telemetry)

    def summary(self) -> dict[str, Any]:
        st = self.direction.stats
        re, de = self.release_error.summary(), self.imposed_delay.summary()
        return {
            "sent": st.sent, "dropped": st.dropped, "duplicated": st.duplicated,
            "delivered": self.published, "pending_at_exit": len(self.direction),
            "rejected": self.rejected, "rejected_by_reason": dict(self.rejected_by_reason),
            "imposed_delay_p50_ms": _ms(de["p50_us"]), "imposed_delay_p99_ms": _ms(de["p99_us"]),
            "imposed_delay_mean_ms": _ms(de["mean_us"]),
            "release_error_p50_us": re["p50_us"], "release_error_p99_us": re["p99_us"],
            "release_error_max_us": re["max_us"],
        }

    def ground_truth(self) -> dict[str, np.ndarray]:
        gt = self.direction.stats.ground_truth()
        n = len(gt.index)
        return {
            "index": gt.index, "seq": np.array(self.seq[:n], dtype=np.int64),
            "t_send": gt.t_send, "arrival": gt.t_arrive, "delay": gt.delay,
            "release_scheduled": gt.release, "release_actual": np.array(self.actual[:n]),
            "release_dup_scheduled": gt.release_dup,
            "release_dup_actual": np.array(self.actual_dup[:n]),
            "dropped": gt.dropped, "duplicated": gt.duplicated,
        }


def _ms(us: float | None) -> float | None:
    return None if us is None else us / 1000.0


class Proxy:
    """The two bridges, the receive callbacks and the release thread."""

    def __init__(self, session_name: str, specs: dict[str, DirectionSpec], seed: int,
                 record: bool, plant: tuple[str, DirectionSpec] | None = None) -> None:
        self.session_name = session_name
        self.auth: Any = None  # teleopnet.auth.Authenticator with --key-file
        seeds = np.random.SeedSequence(seed).generate_state(4)
        self.bridges = [Bridge(src, dst, specs[f"{src}_to_{dst}"], int(s), record)
                        for (src, dst), s in zip(DIRECTIONS, seeds[:2], strict=True)]
        if plant is not None:  # --plant SIDE: that side's site ↔ its plant, each way
            side, spec = plant
            self.bridges += [Bridge(side, "plant", spec, int(seeds[2]), record, side),
                             Bridge("plant", side, spec, int(seeds[3]), record, side)]
        self.keys()
        self.cv = threading.Condition()
        self.stopping = False
        self.wake_at = math.inf  # when the release thread will wake next (s)
        self.thread = threading.Thread(target=self._release_loop, name="netem-release",
                                       daemon=True)
        self.subs: list[Any] = []
        #: run the release thread under SCHED_FIFO at this priority (only that thread: Zenoh's
        #: threads under FIFO spin in their yields and cost more CPU, measured)
        self.fifo_priority: int | None = None
        self.fifo_note: str | None = None
        self.recorder: Any = None  # teleopnet.recording.writer.McapRecorder with --record
        self.record_channel = -1
        self.unix_minus_mono_ns = time.time_ns() - time.monotonic_ns()

    def keys(self) -> None:
        """Each bridge's keys: a site's ``out`` → its peer's ``in``; for a plant link the
        site's ``/netem`` twins of the plant's keys (``teleopnet.plant.flags.link_keys``) →
        the plant's own, and back."""
        from teleopnet import transport
        from teleopnet.plant.flags import link_keys

        name = self.session_name
        for b in self.bridges:
            if not b.plant:
                b.sub_key, b.pub_key = transport.out_key(name, b.src), transport.in_key(name,
                                                                                        b.dst)
                continue
            site_cmd, site_state = link_keys(name, b.side, via_proxy=True)
            if b.dst == "plant":
                b.sub_key, b.pub_key = site_cmd, transport.plant_command_key(name, b.side)
            else:
                b.sub_key, b.pub_key = transport.plant_state_key(name, b.side), site_state

    # -- receive (Zenoh callback thread) -------------------------------------------------------
    def on_sample(self, bridge: Bridge, sample: Any) -> None:
        t_arr = _ns() / 1e9
        try:
            data = sample.payload.to_bytes()
            body = data
            if self.auth is not None:  # WireError if unsigned or forged; data stays as is
                body = self.auth.verify(data)[0]
            ses, side, seq, t_send = (peek_plant(body) if bridge.plant else peek_header(data))
            if ses != self.session_name or side != bridge.side:
                raise WireError("session" if ses != self.session_name else "side",
                                "packet of another session or side")
        except WireError as e:
            with self.cv:
                bridge.rejected += 1
                bridge.rejected_by_reason[e.reason] = bridge.rejected_by_reason.get(e.reason, 0) + 1
            return
        with self.cv:
            item = _Item(bridge.direction.stats.sent, data, t_arr)
            rel = bridge.direction.submit(item, t_send, t_arr)
            if rel:
                item.original = rel[0]
                rel.sort()
            item.releases = rel
            bridge.last_delay_s = rel[0] - t_arr if rel else None
            if self.recorder is not None:  # O(1) hand-off; formatted by the writer thread
                self.recorder.put(self.record_channel, self.unix_minus_mono_ns
                                  + round(t_arr * 1e9), (bridge.name, seq, t_send, t_arr,
                                                         bridge.last_delay_s, len(rel)))
            if bridge.record:
                bridge.seq.append(seq)
                bridge.actual.append(math.nan)
                bridge.actual_dup.append(math.nan)
            if not rel:
                return
            if rel[0] <= t_arr:  # no delay: publish from here, no thread hand-off
                self._release(bridge, _ns() / 1e9)
            if rel[-1] > t_arr and rel[0] < self.wake_at:
                self.cv.notify()

    # -- release (under the lock, so one direction's order is never changed by two threads) ---
    def _release(self, b: Bridge, now: float) -> None:
        for item in b.direction.pop_due(now):
            sched = item.releases[item.pops]
            item.pops += 1
            try:
                b.pub.put(item.data)
            except Exception:
                b.publish_errors += 1
                continue
            t_pub = _ns() / 1e9
            b.published += 1
            b.release_error.add(round((t_pub - sched) * 1e9))
            b.imposed_delay.add(round((t_pub - item.arrival) * 1e9))
            if b.record:
                if sched == item.original and math.isnan(b.actual[item.index]):
                    b.actual[item.index] = t_pub
                else:
                    b.actual_dup[item.index] = t_pub

    def _release_loop(self) -> None:
        if self.fifo_priority is not None:
            self.fifo_note = try_sched_fifo(self.fifo_priority)
            if self.fifo_note:
                print(f"teleop-netem: warning: {self.fifo_note}", file=sys.stderr)
        cv = self.cv
        bridges = self.bridges
        with cv:
            while not self.stopping:
                now = _ns() / 1e9
                for b in bridges:
                    self._release(b, now)
                nxt = math.inf
                for b in bridges:
                    d = b.direction.next_due_s()
                    if d is not None and d < nxt:
                        nxt = d
                self.wake_at = nxt
                if nxt == math.inf:
                    cv.wait()
                else:
                    wait = nxt - _ns() / 1e9
                    if wait > 0:
                        cv.wait(wait)
                self.wake_at = math.inf

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        with self.cv:
            self.stopping = True
            self.cv.notify_all()
        self.thread.join(timeout=2.0)


def write_ground_truth(path: str, proxy: Proxy, meta: dict[str, Any]) -> None:
    p = Path(path)
    tables = {b.name: b.ground_truth() for b in proxy.bridges}
    if p.suffix == ".csv":
        cols = list(next(iter(tables.values())).keys())
        with p.open("w", encoding="utf-8") as f:
            f.write("direction," + ",".join(cols) + "\n")
            for name, t in tables.items():
                for i in range(len(t["index"])):
                    f.write(name + "," + ",".join(
                        str(int(t[c][i])) if t[c].dtype.kind in "bi" else repr(float(t[c][i]))
                        for c in cols) + "\n")
        return
    arrays = {f"{name}_{k}": v for name, t in tables.items() for k, v in t.items()}
    np.savez(p, meta=np.array(json.dumps(meta)), **arrays)  # type: ignore[arg-type]


def _start_telemetry(args: argparse.Namespace, zs: Any, name: str, proxy: Proxy, scenario: str,
                     seed: int, record_path: Path | None) -> Any:
    """The proxy's recorder (``--record``) and telemetry thread (``teleopnet.telemetry``)."""
    from teleopnet import channels
    from teleopnet.recording.writer import McapRecorder, json_bytes
    from teleopnet.telemetry import ProxyTelemetry

    if record_path is not None:
        rec = McapRecorder(record_path)

        def enc(item: Any) -> bytes:
            direction, seq, t_send, t_arr, delay, copies = item
            return json_bytes({"direction": direction, "seq": seq, "t_send_s": t_send,
                               "arrival_s": t_arr, "delay_s": delay, "dropped": copies == 0,
                               "duplicated": copies > 1})

        proxy.record_channel = rec.add_channel(channels.topic("proxy", "packet"), "packet", enc)
        proxy.recorder = rec
    tel = (ProxyTelemetry(zs, name, proxy, hz=args.telemetry_hz, recorder=proxy.recorder)
           if args.telemetry_hz > 0 else None)
    if proxy.recorder is not None:
        proxy.recorder.start({"side": "proxy", "session": name, "scenario": scenario,
                              "seed": seed, "unix_minus_mono_ns": proxy.unix_minus_mono_ns,
                              "specs": {b.name: repr(b.direction) for b in proxy.bridges}})
    if tel is not None:
        tel.start()
    return tel


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``teleop-netem``; returns the exit status."""
    p = build_parser()
    p.add_argument("--plant", choices=("local", "remote"), metavar="SIDE",
                   help="also carry SIDE's site–plant link (teleop-plant and the site's "
                        "--plant external --plant-via-proxy): its commands and states, each "
                        "way through --plant-delay-ms/--plant-jitter-ms")
    p.add_argument("--plant-delay-ms", type=float, default=0.0, metavar="MS",
                   help="the plant link's mean one-way delay (default: 0)")
    p.add_argument("--plant-jitter-ms", type=float, default=0.0, metavar="MS",
                   help="the plant link's jitter: the delay is uniform in ±MS around the mean")
    return run_main("teleop-netem", p, _run, argv)


def plant_spec(args: argparse.Namespace) -> tuple[str, DirectionSpec] | None:
    """``--plant SIDE`` and its link's impairment (the same models as the sites' link)."""
    from netem.delay import delay_model_from_spec

    side = getattr(args, "plant", None)
    if side is None:
        return None
    d, j = args.plant_delay_ms / 1e3, args.plant_jitter_ms / 1e3
    spec = ({"model": "uniform", "delay_s": d, "jitter_s": j} if j
            else {"model": "constant", "delay_s": d})
    return side, DirectionSpec(delay=delay_model_from_spec(spec, "--plant-delay-ms/"
                                                                 "--plant-jitter-ms"))


def _run(args: argparse.Namespace, stop: StopFlag) -> int:
    import zenoh

    from teleopnet import transport

    name = transport.check_session_name(args.session)
    specs, seed, scenario = direction_specs(args)
    cfg = _zenoh_config(args)
    record_path = _check_output_paths(args)
    timer_slack = set_timer_slack(1)  # inherited by the threads created below
    proxy = Proxy(name, specs, seed, record=bool(args.ground_truth), plant=plant_spec(args))
    if args.key_file:
        from teleopnet.auth import Authenticator

        proxy.auth = Authenticator.from_file(args.key_file)
    proxy.fifo_priority = 45 if args.sched_fifo else None
    zs = transport.open_session(cfg)
    tel: Any = None
    alive: transport.Liveliness | None = None
    wall0 = time.monotonic()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    try:
        alive = transport.Liveliness(zs, name, "proxy")  # teleop/<session>/proxy/alive/<host>/...
        for b in proxy.bridges:
            b.pub = zs.declare_publisher(b.pub_key, **transport.CONTROL_QOS)
        tel = _start_telemetry(args, zs, name, proxy, scenario, seed, record_path)
        proxy.start()
        _subscribe(proxy, zs, name)
        gc.freeze()  # as the sites: a full collection stays cheap (no ~35 ms pause)
        print(f"READY proxy {name}", flush=True)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.set and (t_end is None or time.monotonic() < t_end):
            time.sleep(0.02)
    except zenoh.ZError as e:
        raise transport.TransportError(f"cannot declare the proxy's keys: {e}") from None
    finally:
        wall = max(time.monotonic() - wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
        transport.close_quietly(*proxy.subs)
        if alive is not None:
            alive.close()
        proxy.stop()
        if tel is not None:
            tel.stop()
        transport.close_quietly(*(b.pub for b in proxy.bridges), zs)
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    summary: dict[str, Any] = {
        "side": "proxy", "session": name, "scenario": scenario, "seed": seed, "wall_s": wall,
        "cpu_percent": cpu, "timer_slack_1ns": timer_slack, "stop_signal": stop.signal,
        "sched_fifo": bool(args.sched_fifo) and proxy.fifo_note is None,
        "directions": {b.name: b.summary() for b in proxy.bridges},
    }
    return _write_outputs(args, proxy, summary, record_path)


def _zenoh_config(args: argparse.Namespace) -> Any:
    """The proxy's Zenoh configuration: the flags', with a deeper real-time queue."""
    from teleopnet import transport

    cfg = transport.zenoh_config(args.listen, args.connect, args.zenoh_config)
    # the release thread publishes bursts (every packet due after a stall of the thread, or a
    # FIFO backlog); Zenoh's default real-time queue of 2 batches drops the rest of a burst
    # with congestion control DROP (measured: runs of 2-5 consecutive packets lost after
    # being "released"), so the proxy gets the largest queue Zenoh allows (a --zenoh-config
    # file decides for itself)
    if args.zenoh_config is None:
        cfg.insert_json5("transport/link/tx/queue/size/real_time", "16")
        # and the proxy may wait for room (Zenoh's default 1 ms; the sites do not wait): a
        # packet it has "released" must reach the wire, or its ground truth would be wrong
        cfg.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop",
                         "1000")
    return cfg


def _check_output_paths(args: argparse.Namespace) -> Path | None:
    """``--ground-truth`` and ``--record`` checked before anything starts (one line each);
    returns the recording's path."""
    if args.ground_truth:
        gt = Path(args.ground_truth)
        if gt.suffix not in (".npz", ".csv"):
            raise ConfigError(f"--ground-truth {args.ground_truth!r}: use a .npz or .csv path")
        if not gt.parent.is_dir():
            raise ConfigError(f"--ground-truth {args.ground_truth!r}: no such directory")
    if not args.record:
        return None
    from teleopnet.recording.writer import check_record_path

    return check_record_path(args.record)


def _subscribe(proxy: Proxy, zs: Any, name: str) -> None:
    """One subscriber per direction, on the sender's output key, feeding its bridge."""
    import zenoh

    for b in proxy.bridges:
        def cb(sample: Any, b: Bridge = b) -> None:
            proxy.on_sample(b, sample)
        # indirect=False: the callback runs in Zenoh's receive thread (no extra Python
        # thread hop); it only parses the header and pushes to the heap
        handler = zenoh.handlers.Callback(cb, indirect=False)
        proxy.subs.append(zs.declare_subscriber(b.sub_key, handler))


def _write_outputs(args: argparse.Namespace, proxy: Proxy, summary: dict[str, Any],
                   record_path: Path | None) -> int:
    """``--ground-truth``, the recording's summary, the exit summary; the exit status."""
    if args.ground_truth:
        try:
            write_ground_truth(args.ground_truth, proxy, {k: summary[k] for k in (
                "session", "scenario", "seed")})
        except OSError as e:
            print(f"teleop-netem: error: cannot write --ground-truth {args.ground_truth!r}: "
                  f"{e.strerror or e}", file=sys.stderr)
            return 1
    if proxy.recorder is not None:
        summary["recorder"] = proxy.recorder.close(dict(summary))
        summary["record"] = str(record_path)
    return 0 if emit_summary("teleop-netem", summary, args.summary_json) else 1


if __name__ == "__main__":
    raise SystemExit(main())
