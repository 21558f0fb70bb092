"""The ROS 2 case of ``teleop bench rt``: what the ROS 2 path costs beside a bare Zenoh exchange
of the same bytes, measured in one run.

**Latency and CPU per message.** Two Zenoh sessions of this process on loopback (one listens on
a free ``tcp/127.0.0.1`` port, the other connects; no scouting), alternating two exchanges of a
2-joint ``sensor_msgs/JointState`` so that both see the same machine:

- **ROS 2 path** (the project's code, what ``teleop-ros2`` and a ROS 2 subscriber do): the sender
  converts one site telemetry sample (JSON) to the JointState's CDR
  (``teleopnet.ros2.bridge.joint_state_of_telemetry``: rosbags) and puts it on its rmw_zenoh key
  with the 33-byte attachment (``teleopnet.ros2.node.Publisher``); the receiver checks key,
  type hash and attachment (``Subscription.check``): the CDR bytes are then in a ROS 2
  subscriber's hands. It decodes them too (rosbags), outside the latency: a real subscriber
  decodes with its own (C++) CDR library, the bare exchange does not decode at all;
- **bare**: the same CDR bytes, encoded once beforehand, put on a plain key with the same QoS
  (express, drop, best effort) and taken as bytes on arrival.

Latency is one-way, from before the sender's first step to the checked bytes at the receiver,
on one monotonic clock (``time.perf_counter_ns``): the receiver's Zenoh callback only keeps the
sample and wakes the measuring thread, which does the receiver's work, so both paths pay the
same wake-up. The "put → checked" figure leaves the conversion out (what rmw_zenoh's key,
attachment and check cost beside the bare put). CPU per message is the measuring thread's CPU
time (``time.thread_time_ns``) of the sender's work (conversion, put) and of the receiver's
(check, decode). Each step runs just after a sleep, as in the bridge's poll loop: cold caches
make it several times dearer than in a tight loop.

**The bridge's CPU at its real rates.** ``teleop-ros2`` (``python -m teleopnet.ros2.bridge``,
no router) runs against a telemetry stream of both sites from this process at the sites'
``--telemetry-hz`` (:data:`TELEMETRY_HZ`), its status at its default 2 Hz, a subscriber here on
every topic it publishes (as ``ros2 topic echo``); beside it, for the same seconds, a bare
1 kHz exchange pair (``teleopnet.bench``'s, as ``teleop bench rt`` runs it). Both processes'
CPU is read from ``/proc`` (every thread's run time) over the same window: the bridge's per
site (it serves the two sites of a session) against one bare end's.

:func:`run_case` returns ``(figure, ROS 2 path, bare)`` rows; :data:`TARGETS` holds the issue's
targets as the most the ratio may be: latency ≤ 1.5× the bare exchange, the bridge's CPU per
site ≤ 10 % of a bare exchange (``docs/ros2.md``).
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from typing import Any

import numpy as np

__all__ = ["TARGETS", "bridge_cpu", "run_case"]

JOINTS = ("joint1", "joint2")
#: pace of the exchanges (one ROS 2 and one bare message per period)
PERIOD_S = 0.002
#: fewest exchanges of each kind, whatever ``seconds``
MIN_MESSAGES = 20


def _telemetry(k: int) -> bytes:
    """A site telemetry sample as the sites publish it (the fields the bridge reads, and the
    others' weight)."""
    x = 0.001 * k
    return json.dumps({
        "kind": "site", "side": "local", "session": "bench", "controller": "pd-d",
        "wall_unix_s": time.time(), "t_s": x, "q": [0.3 + x, -0.2], "dq": [0.01, -0.02],
        "tau": [1.5, -0.5], "tau_ext": [0.0, 0.0], "error_norm": 0.001, "state": "running",
        "state_reason": "", "alerts": [],
        "channel": {"delay_s": 0.01, "delay_max_s": 0.012, "tdot": 0.0, "gamma": 1.0},
        "energy": {"kinetic_J": 0.1, "E_ext_J": 0.0, "E_port_J": 0.0, "beta_r": 1.0}},
        separators=(",", ":")).encode()


class _Inbox:
    """A Zenoh callback that keeps the sample and wakes the measuring thread."""

    def __init__(self) -> None:
        self.samples: deque[Any] = deque()
        self.event = threading.Event()

    def __call__(self, sample: Any) -> None:
        self.samples.append(sample)
        self.event.set()

    def take(self, timeout_s: float) -> Any:
        if not self.event.wait(timeout_s):
            return None
        self.event.clear()
        return self.samples.popleft() if self.samples else None


def _pct(xs: list[float], p: float) -> float:
    return float(np.percentile(np.asarray(xs), p)) if xs else float("nan")


#: the latency rows, and the figures whose ratio to the bare exchange has a target
LATENCY_P50 = "ros2 JointState latency p50 (us)"
LATENCY_P99 = "ros2 JointState latency p99 (us)"
BRIDGE_PER_SITE = "ros2 bridge CPU per site at its real rates (% of a core)"
#: the issue's targets: the most each figure may be as a multiple of its bare baseline, and
#: the target as the issue says it
TARGETS: dict[str, tuple[float, str]] = {LATENCY_P50: (1.5, "≤ 1.5×"),
                                         LATENCY_P99: (1.5, "≤ 1.5×"),
                                         BRIDGE_PER_SITE: (0.10, "≤ 10 %")}
#: the sites' telemetry rate the bridge converts (``teleop-site --telemetry-hz``'s default)
TELEMETRY_HZ = 40.0
SIDES = ("local", "remote")


class _Exchange:
    """The two sessions, the ROS 2 and the bare routes between them, and what each
    :meth:`ros2` / :meth:`bare` exchange measured (µs, ns)."""

    def __init__(self) -> None:
        from teleopnet import transport
        from teleopnet.process import free_tcp_port
        from teleopnet.ros2 import messages
        from teleopnet.ros2.bridge import joint_state_of_telemetry
        from teleopnet.ros2.node import ROS2_QOS, Node

        messages.store()
        self.messages = messages
        self.convert = joint_state_of_telemetry
        port = free_tcp_port()
        ep = f"tcp/127.0.0.1:{port}"
        self.sessions: list[Any] = [transport.open_session(transport.zenoh_config(listen=[ep]))]
        self.nodes: list[Any] = []
        self.ents: list[Any] = []
        self.lat: dict[str, list[float]] = {"ros2": [], "bare": []}
        #: the ROS 2 path's put → checked bytes (µs): its conversion left out
        self.wire: list[float] = []
        self.cpu_tx: dict[str, list[int]] = {"ros2": [], "bare": []}
        self.cpu_rx: dict[str, list[int]] = {"ros2": [], "bare": []}
        a = self.sessions[0]
        b = transport.open_session(transport.zenoh_config(connect=[ep]))
        self.sessions.insert(0, b)  # closed first
        self.nodes += [Node(a, "bench_tx", "/bench", 0), Node(b, "bench_rx", "/bench", 0)]
        self.pub = self.nodes[0].publisher("joint_states", messages.JOINT_STATE)
        self.ros_wake = threading.Event()
        self.sub = self.nodes[1].subscription("joint_states", messages.JOINT_STATE,
                                              wake=self.ros_wake)
        bare_key = f"bench/ros2/bare/{port}"
        self.bare_pub = a.declare_publisher(bare_key, **ROS2_QOS)
        self.bare_in = _Inbox()
        self.ents += [self.bare_pub, b.declare_subscriber(bare_key, self.bare_in)]
        _, self.cdr0 = joint_state_of_telemetry(_telemetry(0), JOINTS)

    def ros2(self, k: int) -> bool:
        """One ROS 2 path exchange (module doc); False if nothing usable arrived."""
        data = _telemetry(k)
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        _, cdr = self.convert(data, JOINTS)
        tp = time.perf_counter_ns()
        self.pub.put(cdr)
        c1 = time.thread_time_ns()
        if not self.ros_wake.wait(1.0):
            return False
        self.ros_wake.clear()
        s = next(self.sub.drain(), None)
        if s is None:
            return False
        c2 = time.thread_time_ns()
        payload = self.sub.check(s)
        t1 = time.perf_counter_ns()
        msg = self.messages.decode(payload, self.messages.JOINT_STATE)
        c3 = time.thread_time_ns()
        if len(msg.position) != len(JOINTS):
            return False
        self.lat["ros2"].append((t1 - t0) / 1e3)
        self.wire.append((t1 - tp) / 1e3)
        self.cpu_tx["ros2"].append(c1 - c0)
        self.cpu_rx["ros2"].append(c3 - c2)
        return True

    def bare(self, k: int) -> bool:
        """One bare exchange of the same CDR bytes (module doc)."""
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        self.bare_pub.put(self.cdr0)
        c1 = time.thread_time_ns()
        s = self.bare_in.take(1.0)
        if s is None:
            return False
        c2 = time.thread_time_ns()
        got = s.payload.to_bytes()
        t1, c3 = time.perf_counter_ns(), time.thread_time_ns()
        if len(got) != len(self.cdr0):
            return False
        self.lat["bare"].append((t1 - t0) / 1e3)
        self.cpu_tx["bare"].append(c1 - c0)
        self.cpu_rx["bare"].append(c3 - c2)
        return True

    def clear(self) -> None:
        for d in (self.lat, self.cpu_tx, self.cpu_rx):
            for v in d.values():
                v.clear()
        self.wire.clear()

    def close(self) -> None:
        from teleopnet import transport

        transport.close_quietly(*self.ents)
        for n in self.nodes:
            n.close()
        transport.close_quietly(*self.sessions)


def _exchange(seconds: float) -> _Exchange:
    """Both exchanges alternately, one of each per :data:`PERIOD_S`, for ``seconds`` (at least
    :data:`MIN_MESSAGES` each) once both routes deliver."""
    ex = _Exchange()
    try:
        t_ready = time.monotonic() + 10.0
        while time.monotonic() < t_ready and not (ex.ros2(0) and ex.bare(0)):
            time.sleep(0.05)
        ex.clear()

        def fewest() -> int:
            return min(len(ex.lat["ros2"]), len(ex.lat["bare"]))

        t_end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < t_end or fewest() < MIN_MESSAGES:
            k += 1
            for fn in (ex.ros2, ex.bare) if k % 2 else (ex.bare, ex.ros2):
                fn(k)
                time.sleep(PERIOD_S / 2)
            if k > 100 * MIN_MESSAGES and fewest() < MIN_MESSAGES:
                break  # a route delivers (almost) nothing: report what came, not loop forever
    finally:
        ex.close()
    return ex


# -- the bridge's CPU at its real rates --------------------------------------------------------

def _cpu_ns(pid: int) -> int | None:
    """CPU time (ns) of every thread of ``pid`` so far (``/proc/<pid>/task/*/schedstat``), or
    None when it cannot be read."""
    from pathlib import Path

    total = 0
    try:
        for t in Path(f"/proc/{pid}/task").iterdir():
            try:
                total += int((t / "schedstat").read_text().split()[0])
            except (OSError, ValueError, IndexError):
                continue  # a thread that ended meanwhile
    except OSError:
        return None
    return total


def _feed(session: str, zs: Any, stop: threading.Event) -> None:
    """Both sites' telemetry on their keys at :data:`TELEMETRY_HZ` (absolute schedule)."""
    from teleopnet import transport

    pubs = [zs.declare_publisher(transport.telemetry_key(session, s)) for s in SIDES]
    try:
        period, k = 1.0 / TELEMETRY_HZ, 0
        t_next = time.monotonic()
        while not stop.is_set():
            k += 1
            for p in pubs:
                p.put(_telemetry(k))
            t_next += period
            stop.wait(max(t_next - time.monotonic(), 0.0))
    finally:
        transport.close_quietly(*pubs)


def bridge_cpu(seconds: float) -> dict[str, Any]:
    """``teleop-ros2`` against both sites' telemetry, beside a bare 1 kHz exchange pair, for
    ``seconds`` (module doc): each one's CPU (% of one core) over the same window, and what
    the bridge published."""
    import sys
    import tempfile
    from pathlib import Path

    from teleopnet import transport
    from teleopnet.bench import BarePair
    from teleopnet.process import Proc, free_tcp_port, stop_all

    session = f"bench-ros2-{time.monotonic_ns() % 10**9}"
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    zs = transport.open_session(transport.zenoh_config(listen=[ep]))
    got = [0]

    def on_ros(sample: Any) -> None:  # a `ros2 topic echo` of every topic: take the bytes
        sample.payload.to_bytes()
        got[0] += 1

    ents = [zs.declare_subscriber("0/bench/**", on_ros)]
    stop = threading.Event()
    feeder = threading.Thread(target=_feed, args=(session, zs, stop), name="telemetry",
                              daemon=True)
    pair = BarePair(False, 0.0, direct=True, wire=False)
    procs: list[Any] = []
    out: dict[str, Any] = {"seconds": seconds}
    with tempfile.TemporaryDirectory(prefix="teleop-bench-ros2-") as tmp:
        try:
            pair.start(Path(tmp), seconds)
            bridge = Proc("ros2", [sys.executable, "-m", "teleopnet.ros2.bridge", "--session",
                                   session, "--connect", ep, "--router", "none",
                                   "--namespace", "/bench", "--scenario", _scenario()],
                          Path(tmp) / "ros2.stderr")
            procs.append(bridge)
            bridge.wait_ready()
            feeder.start()
            time.sleep(0.5)  # the bridge's subscriptions have met the feeder's publishers
            pids = {"bridge": bridge.popen.pid, **{p.name: p.popen.pid for p in pair.procs}}
            c0, t0, n0 = {k: _cpu_ns(v) for k, v in pids.items()}, time.monotonic_ns(), got[0]
            time.sleep(seconds)
            c1, t1, n1 = {k: _cpu_ns(v) for k, v in pids.items()}, time.monotonic_ns(), got[0]
            out.update({f"{k}_cpu_percent": _percent(c0[k], c1[k], t1 - t0) for k in pids})
            out["published_per_s"] = (n1 - n0) / ((t1 - t0) / 1e9)
        finally:
            stop.set()
            if feeder.is_alive():
                feeder.join(5.0)
            stop_all(procs)
            pair.stop()
            transport.close_quietly(*ents, zs)
    out["bridge"] = procs[0].summary if procs else None
    return out


def _scenario() -> str:
    from teleopnet.bench import RT_SCENARIO

    return RT_SCENARIO


def _percent(c0: int | None, c1: int | None, wall_ns: int) -> float:
    if c0 is None or c1 is None or wall_ns <= 0:
        return float("nan")
    return 100.0 * (c1 - c0) / wall_ns


def run_case(seconds: float) -> list[tuple[str, float, float]]:
    """The exchanges for ``seconds`` then the bridge beside a bare pair for ``seconds``;
    ``(figure, ROS 2 path, bare)`` rows: latency p50/p99 and put → checked p50 (µs), sender and
    receiver CPU per message (µs), the bridge's CPU per site and whole (% of a core) against
    one bare 1 kHz exchange end's."""
    ex = _exchange(seconds)
    cpu = bridge_cpu(seconds)
    bare_end = float(np.nanmean([cpu.get("local_cpu_percent", np.nan),
                                 cpu.get("remote_cpu_percent", np.nan)]))
    whole = float(cpu.get("bridge_cpu_percent", np.nan))

    def us(xs: list[int]) -> float:
        return float(np.mean(xs)) / 1e3 if xs else float("nan")

    lat = ex.lat
    return [(LATENCY_P50, _pct(lat["ros2"], 50), _pct(lat["bare"], 50)),
            (LATENCY_P99, _pct(lat["ros2"], 99), _pct(lat["bare"], 99)),
            ("ros2 put → checked, no conversion, p50 (us)", _pct(ex.wire, 50),
             _pct(lat["bare"], 50)),
            ("ros2 sender CPU per message (us)", us(ex.cpu_tx["ros2"]), us(ex.cpu_tx["bare"])),
            ("ros2 receiver CPU per message (us)", us(ex.cpu_rx["ros2"]),
             us(ex.cpu_rx["bare"])),
            (BRIDGE_PER_SITE, whole / len(SIDES), bare_end),
            ("ros2 bridge CPU, the whole process (% of a core)", whole, bare_end)]
