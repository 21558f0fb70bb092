"""What one message's conversion costs on the ROS 2 hot paths, rosbags' path against the hand
path (teleopnet.ros2.cdr), in one run:

- telemetry → JointState CDR (the bridge, 40 Hz per side): the whole JSON and rosbags
  (what it did before) against ``joint_state_of_telemetry`` (four fields by msgspec, hand CDR);
- JointState CDR → q, q̇, τ in the URDF's order (the plant bridge, at the robot's rate):
  rosbags' decode and numpy per field (before) against ``cdr.decode_joint_state`` and
  ``JointMap.take``;
- efforts → Float64MultiArray CDR (the plant bridge, one per state) and force →
  WrenchStamped CDR (the bridge's felt force).

Each is timed warm (a tight loop: ``perf_counter_ns`` over many calls) and the way a 1 kHz loop
calls it (``time.sleep(0.001)`` before each call, each call timed alone: median and mean), old and
new alternating so that both see the same machine. ``--exchange S`` runs instead, for S
seconds, the exchange of ``teleopnet.ros2.bench_case`` with three routes in turn: the ROS 2 path
with the hand conversion, the same with the rosbags conversion, the bare exchange; latency
p50/p99 (and each one's ratio to the bare one) and sender CPU per message. Run::

    python tests/ros2/bench_hand_cdr.py [--joints 2] [--calls 2000] [--exchange 8]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from teleopnet.ros2 import cdr, messages
from teleopnet.ros2.bench_case import _telemetry
from teleopnet.ros2.bridge import joint_state_of_telemetry
from teleopnet.ros2.plant_bridge import JointMap


def old_telemetry(data: bytes, joints: tuple[str, ...]) -> bytes:
    """The bridge's conversion before the hand path: the whole JSON, rosbags' CDR."""
    tel = json.loads(data)
    stamp = round(float(tel["wall_unix_s"]) * 1e9)
    return messages.joint_state(stamp, joints, tel["q"], tel["dq"], tel["tau"])


def old_take(jmap: JointMap, msg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The plant bridge's ``JointMap.take`` before the hand path (numpy per field)."""
    idx = jmap.index(msg.name)
    pos, vel, eff = msg.position, msg.velocity, msg.effort
    q = np.asarray(pos, dtype=np.float64)[idx]
    dq = np.asarray(vel, dtype=np.float64)[idx]
    tau = np.asarray(eff, dtype=np.float64)[idx] if len(eff) else None
    if not (np.isfinite(q).all() and np.isfinite(dq).all()
            and (tau is None or np.isfinite(tau).all())):
        raise ValueError("non_finite")
    return q, dq, tau


def telemetry(n: int) -> bytes:
    """bench_case's telemetry sample with ``n`` joints."""
    tel = json.loads(_telemetry(1))
    for k in ("q", "dq", "tau", "tau_ext"):
        tel[k] = [0.1 * (i + 1) for i in range(n)]
    return json.dumps(tel, separators=(",", ":")).encode()


def warm(fn: Callable[[], Any], calls: int) -> float:
    t0 = time.perf_counter_ns()
    for _ in range(calls):
        fn()
    return (time.perf_counter_ns() - t0) / calls / 1e3


def after_sleep(fns: list[Callable[[], Any]], calls: int) -> list[list[float]]:
    """Each of ``fns`` once per round, a 1 ms sleep before each call; µs per call."""
    out: list[list[float]] = [[] for _ in fns]
    for _ in range(calls):
        for i, fn in enumerate(fns):
            time.sleep(0.001)
            t0 = time.perf_counter_ns()
            fn()
            out[i].append((time.perf_counter_ns() - t0) / 1e3)
    return out


def exchange(seconds: float) -> None:
    """bench_case's exchange, the ROS 2 path with either conversion and the bare one, in turn."""
    from teleopnet.ros2 import bench_case as bc

    def old_pair(data: bytes, joints: tuple[str, ...]) -> tuple[None, bytes]:
        return None, old_telemetry(data, joints)

    routes = {"hand": joint_state_of_telemetry, "rosbags": old_pair}
    lat: dict[str, list[float]] = {"hand": [], "rosbags": [], "bare": []}
    cpu: dict[str, list[int]] = {"hand": [], "rosbags": []}
    ex = bc._Exchange()
    try:
        t_ready = time.monotonic() + 10.0
        while time.monotonic() < t_ready and not (ex.ros2(0) and ex.bare(0)):
            time.sleep(0.05)
        ex.clear()
        t_end, k = time.monotonic() + seconds, 0
        while time.monotonic() < t_end:
            k += 1
            for which in ("hand", "bare", "rosbags") if k % 2 else ("rosbags", "bare", "hand"):
                if which == "bare":
                    if ex.bare(k):
                        lat["bare"].append(ex.lat["bare"][-1])
                else:
                    ex.convert = routes[which]
                    if ex.ros2(k):
                        lat[which].append(ex.lat["ros2"][-1])
                        cpu[which].append(ex.cpu_tx["ros2"][-1])
                time.sleep(bc.PERIOD_S / 2)
    finally:
        ex.close()
    b50, b99 = np.percentile(lat["bare"], 50), np.percentile(lat["bare"], 99)
    for w, xs in lat.items():
        p50, p99 = np.percentile(xs, 50), np.percentile(xs, 99)
        tx = f", sender CPU {np.mean(cpu[w]) / 1e3:5.1f} us" if w in cpu else ""
        print(f"{w:8s} n={len(xs)} p50 {p50:6.1f} us ({p50 / b50:.2f}x bare), p99 {p99:6.1f} "
              f"us ({p99 / b99:.2f}x bare){tx}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--joints", type=int, default=2)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--exchange", type=float, metavar="S",
                    help="run the exchange for S seconds instead (module doc)")
    a = ap.parse_args()
    if a.exchange:
        exchange(a.exchange)
        return
    joints = tuple(f"joint{i + 1}" for i in range(a.joints))
    tel = telemetry(a.joints)
    assert old_telemetry(tel, joints) == joint_state_of_telemetry(tel, joints)[1]
    js = messages.joint_state(time.time_ns(), tuple(reversed(joints)),
                              [0.1] * a.joints, [0.2] * a.joints, [0.3] * a.joints)
    jmap = JointMap(joints)
    tau = np.linspace(-1.0, 1.0, a.joints)
    force = (1.0, 2.0, 3.0)
    pairs: dict[str, tuple[Callable[[], Any], Callable[[], Any]]] = {
        "telemetry -> JointState CDR": (lambda: old_telemetry(tel, joints),
                                        lambda: joint_state_of_telemetry(tel, joints)),
        "JointState CDR -> q, dq, tau": (
            lambda: old_take(jmap, messages.decode(js, messages.JOINT_STATE)),
            lambda: jmap.take(cdr.decode_joint_state(js))),
        "efforts -> Float64MultiArray CDR": (lambda: messages.float64_multi_array(tau),
                                             lambda: cdr.float64_multi_array(tau)),
        "force -> WrenchStamped CDR": (
            lambda: messages.wrench_stamped(time.time_ns(), "world", force),
            lambda: cdr.wrench_stamped(time.time_ns(), "world", force)),
    }
    print(f"{a.joints} joints, {a.calls} calls each; µs per message (rosbags path / hand path "
          "= ratio)")
    for name, (old, new) in pairs.items():
        for fn in (old, new):
            warm(fn, 200)
        w_old, w_new = warm(old, a.calls * 5), warm(new, a.calls * 5)
        s_old, s_new = after_sleep([old, new], a.calls)
        med_o, med_n = statistics.median(s_old), statistics.median(s_new)
        mean_o, mean_n = statistics.fmean(s_old), statistics.fmean(s_new)
        print(f"{name:34s} warm {w_old:6.1f} / {w_new:5.1f} = {w_old / w_new:4.1f}x   "
              f"after a sleep: median {med_o:6.1f} / {med_n:5.1f} = {med_o / med_n:4.1f}x, "
              f"mean {mean_o:6.1f} / {mean_n:5.1f} = {mean_o / mean_n:4.1f}x")


if __name__ == "__main__":
    main()
