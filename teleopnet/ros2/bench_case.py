"""The ROS 2 case of ``teleop bench rt``: what the ROS 2 path costs beside a bare Zenoh exchange
of the same bytes, measured in one run.

Two Zenoh sessions of this process on loopback (one listens on a free ``tcp/127.0.0.1`` port, the
other connects; no scouting), alternating two exchanges of a 2-joint ``sensor_msgs/JointState``
so that both see the same machine:

- **ROS 2 path** (the project's code, what ``teleop-ros2`` and a ROS 2 subscriber do): the sender
  converts one site telemetry sample (JSON) to the JointState's CDR
  (``teleopnet.ros2.bridge.joint_state_of_telemetry``: rosbags) and puts it on its rmw_zenoh key
  with the 33-byte attachment (``teleopnet.ros2.node.Publisher``); the receiver checks key,
  type hash and attachment (``Subscription.check``) and decodes the CDR (rosbags);
- **bare**: the same CDR bytes, encoded once beforehand, put on a plain key with the same QoS
  (express, drop, best effort) and taken as bytes on arrival.

Latency is one-way, from before the sender's first step to after the receiver's last, on one
monotonic clock (``time.perf_counter_ns``): the receiver's Zenoh callback only keeps the sample
and wakes the measuring thread, which does the receiver's work, so both paths pay the same
wake-up. CPU per message is the measuring thread's CPU time (``time.thread_time_ns``) of the
sender's work (conversion, put) and of the receiver's (check, decode) — Zenoh's own threads do
the same work for both, 33 bytes of attachment aside.

:func:`run_case` returns ``(figure, ROS 2 path, bare)`` rows; the issue's targets: latency
≤ 1.5× the bare exchange, the bridge's CPU ≤ 10 % of it (see ``docs/ros2.md``).
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from typing import Any

import numpy as np

__all__ = ["run_case"]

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


def run_case(seconds: float) -> list[tuple[str, float, float]]:
    """Run the two exchanges alternately for ``seconds`` (at least :data:`MIN_MESSAGES` each);
    ``(figure, ROS 2 path, bare)`` rows: latency p50/p99 (µs), sender and receiver CPU per
    message (µs)."""
    from teleopnet import transport
    from teleopnet.process import free_tcp_port
    from teleopnet.ros2 import messages
    from teleopnet.ros2.bridge import joint_state_of_telemetry
    from teleopnet.ros2.node import ROS2_QOS, Node

    messages.store()
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    a = transport.open_session(transport.zenoh_config(listen=[ep]))
    b: Any = None
    node_a = node_b = None
    ents: list[Any] = []
    lat: dict[str, list[float]] = {"ros2": [], "bare": []}
    cpu_tx: dict[str, list[int]] = {"ros2": [], "bare": []}
    cpu_rx: dict[str, list[int]] = {"ros2": [], "bare": []}
    try:
        b = transport.open_session(transport.zenoh_config(connect=[ep]))
        node_a = Node(a, "bench_tx", "/bench", 0)
        node_b = Node(b, "bench_rx", "/bench", 0)
        pub = node_a.publisher("joint_states", messages.JOINT_STATE)
        ros_wake = threading.Event()
        sub = node_b.subscription("joint_states", messages.JOINT_STATE, wake=ros_wake)
        bare_key = f"bench/ros2/bare/{port}"
        bare_pub = a.declare_publisher(bare_key, **ROS2_QOS)
        bare_in = _Inbox()
        ents += [bare_pub, b.declare_subscriber(bare_key, bare_in)]
        _, cdr0 = joint_state_of_telemetry(_telemetry(0), JOINTS)

        def ros2(k: int) -> float | None:
            data = _telemetry(k)
            t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            _, cdr = joint_state_of_telemetry(data, JOINTS)
            pub.put(cdr)
            c1 = time.thread_time_ns()
            if not ros_wake.wait(1.0):
                return None
            ros_wake.clear()
            s = next(sub.drain(), None)
            if s is None:
                return None
            c2 = time.thread_time_ns()
            msg = messages.decode(sub.check(s), messages.JOINT_STATE)
            t1, c3 = time.perf_counter_ns(), time.thread_time_ns()
            if len(msg.position) != len(JOINTS):
                return None
            cpu_tx["ros2"].append(c1 - c0)
            cpu_rx["ros2"].append(c3 - c2)
            return (t1 - t0) / 1e3

        def bare(k: int) -> float | None:
            t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            bare_pub.put(cdr0)
            c1 = time.thread_time_ns()
            s = bare_in.take(1.0)
            if s is None:
                return None
            c2 = time.thread_time_ns()
            got = s.payload.to_bytes()
            t1, c3 = time.perf_counter_ns(), time.thread_time_ns()
            if len(got) != len(cdr0):
                return None
            cpu_tx["bare"].append(c1 - c0)
            cpu_rx["bare"].append(c3 - c2)
            return (t1 - t0) / 1e3

        # readiness: both routes deliver (the sessions have met and declared their interest)
        t_ready = time.monotonic() + 10.0
        while time.monotonic() < t_ready and (ros2(0) is None or bare(0) is None):
            time.sleep(0.05)
        for d in (lat, cpu_tx, cpu_rx):
            for v in d.values():
                v.clear()
        n_min = MIN_MESSAGES
        t_end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < t_end or min(len(lat["ros2"]), len(lat["bare"])) < n_min:
            k += 1
            for name, fn in (("ros2", ros2), ("bare", bare)) if k % 2 else (("bare", bare),
                                                                           ("ros2", ros2)):
                x = fn(k)
                if x is not None:
                    lat[name].append(x)
            time.sleep(PERIOD_S)
            if k > 100 * n_min and min(len(lat["ros2"]), len(lat["bare"])) < n_min:
                break  # a route delivers (almost) nothing: report what came, not loop forever
    finally:
        transport.close_quietly(*ents)
        for n in (node_a, node_b):
            if n is not None:
                n.close()
        transport.close_quietly(b, a)

    def us(xs: list[int]) -> float:
        return float(np.mean(xs)) / 1e3 if xs else float("nan")

    return [("ros2 JointState latency p50 (us)", _pct(lat["ros2"], 50), _pct(lat["bare"], 50)),
            ("ros2 JointState latency p99 (us)", _pct(lat["ros2"], 99), _pct(lat["bare"], 99)),
            ("ros2 sender CPU per message (us)", us(cpu_tx["ros2"]), us(cpu_tx["bare"])),
            ("ros2 receiver CPU per message (us)", us(cpu_rx["ros2"]), us(cpu_rx["bare"]))]
