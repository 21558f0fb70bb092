"""The plant case of ``teleop bench rt``: the external plant against the in-process arm, and
``teleop-plant`` against a bare MuJoCo loop, in one run on this machine.

:func:`run_case` runs, one after the other, ``seconds`` each:

1. ``teleop demo``'s processes on the rt scenario (``teleopnet.bench.RT_SCENARIO``, the sites
   ``--direct``, no impairment) with the in-process arms;
2. the same with the remote's arm a ``teleop-plant`` (MuJoCo, ``--plant mujoco``): the plant
   keeps the remote's time;
3. the bare loop: MuJoCo's RK4 step of the same arm at 1 kHz on the same absolute clock
   (``teleopnet.rt_clock.RtClock``), publishing the same state message on Zenoh to a
   subscriber in this process, and nothing else (no command read, no torque computed):
   ``python -m teleopnet.plant.bench_case bare SECONDS ENDPOINT SESSION``.

and returns rows ``(figure, value, baseline)``:

- the command age at the plant, p50 and p99 in plant ticks (age 0: the command of the state
  the plant steps from arrived within the period), against the target of 2 ticks;
- the remote's period jitter p99 (µs) when the plant keeps its time, against the in-process
  remote's (its own timer) in run 1;
- the remote site's CPU (% of one core) with the external plant, against the in-process arm's;
- the plant's CPU against the bare loop's.

A figure the run could not measure is NaN (say so, rather than a made-up number).
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["AGE_TARGET_TICKS", "TARGETS", "bare_loop", "run_case"]

#: the issue's target for the command age p99 on loopback at 1 kHz, plant ticks
AGE_TARGET_TICKS = 2.0
AGE_P99 = "plant command age p99 (plant ticks)"
PLANT_CPU = "plant CPU vs bare MuJoCo 1 kHz loop publishing its state (%)"
#: the issue's targets: the most each figure may be as a multiple of its baseline (the age's
#: baseline is its target), and the target as the issue says it
TARGETS: dict[str, tuple[float, str]] = {AGE_P99: (1.0, "≤ 2 ticks"), PLANT_CPU: (1.5, "≤ 1.5×")}


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _demo(seconds: float, session: str, plant: bool) -> dict[str, Any]:
    """One run of ``teleop demo``'s processes (module doc, runs 1–2); its summary."""
    from teleopnet.bench import RT_SCENARIO
    from teleopnet.demo import run_demo
    from teleopnet.demo_supervise import DemoOptions

    with tempfile.TemporaryDirectory(prefix="teleop-bench-plant-") as tmp:
        o = DemoOptions(scenario=RT_SCENARIO, duration_s=seconds, session=session,
                        log_dir=tmp, site_args=["--direct"],
                        plant="mujoco" if plant else None)
        return run_demo(o).summary


def _bare(seconds: float, session: str) -> dict[str, Any] | None:
    """Run 3 (module doc): the bare loop as a child, publishing to a subscriber here."""
    import zenoh

    from teleopnet import transport
    from teleopnet.process import Proc, free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    zs = transport.open_session(transport.zenoh_config([endpoint], []))
    got = [0]

    def on_state(sample: Any) -> None:  # the same receipt a site does: keep the bytes
        sample.payload.to_bytes()
        got[0] += 1

    sub = zs.declare_subscriber(transport.plant_state_key(session, "remote"),
                                zenoh.handlers.Callback(on_state, indirect=False))
    try:
        with tempfile.TemporaryDirectory(prefix="teleop-bench-bare-") as tmp:
            p = Proc("bare-mujoco", [sys.executable, "-m", "teleopnet.plant.bench_case", "bare",
                                     repr(seconds), endpoint, session],
                     Path(tmp) / "bare.stderr")
            p.wait_ready()
            p.popen.wait(seconds + 30)
            out = p.summary
    finally:
        transport.close_quietly(sub, zs)
    if out is not None:
        out["received"] = got[0]
    return out


def run_case(seconds: float) -> list[tuple[str, float, float]]:
    """The plant case's rows ``(figure, value, baseline)`` (module doc)."""
    tag = f"{os.getpid()}-{time.monotonic_ns() % 10**6}"
    inproc = _demo(seconds, f"bench-plant-in-{tag}", plant=False)
    ext = _demo(seconds, f"bench-plant-ext-{tag}", plant=True)
    bare = _bare(seconds, f"bench-plant-bare-{tag}") or {}
    site_in = inproc["sites"]["remote"]
    site_ext = ext["sites"]["remote"]
    plant = (ext.get("plants") or {}).get("remote") or {}
    return [
        ("plant command age p50 (plant ticks)", _num(plant.get("age_p50_ticks")),
         AGE_TARGET_TICKS),
        (AGE_P99, _num(plant.get("age_p99_ticks")),
         AGE_TARGET_TICKS),
        ("remote period jitter p99, plant keeps time vs own timer (µs)",
         _num(site_ext.get("period_jitter_p99_us")), _num(site_in.get("period_jitter_p99_us"))),
        ("remote CPU, external plant vs in-process arm (%)", _num(site_ext.get("cpu_percent")),
         _num(site_in.get("cpu_percent"))),
        (PLANT_CPU, _num(plant.get("cpu_percent")), _num(bare.get("cpu_percent"))),
    ]


# -- the bare loop (run 3) -----------------------------------------------------------------------

def bare_loop(seconds: float, endpoint: str, session: str) -> dict[str, Any]:
    """MuJoCo's step of planar2 at 1 kHz on ``RtClock``, each state encoded as the plant does
    and put on ``plant_state_key(session, "remote")``; its CPU and clock figures."""
    import numpy as np

    from teleopnet import transport
    from teleopnet.arm import Arm
    from teleopnet.auth import new_nonce
    from teleopnet.envelope import PROCESS_EPOCH
    from teleopnet.plant.messages import StateWriter
    from teleopnet.plant.mujoco_arm import MujocoArm
    from teleopnet.rt_clock import RtClock, set_timer_slack

    rate_hz = 1000.0
    sim = MujocoArm(Arm.load("planar2"), 1.0 / rate_hz)
    sim.set_state(np.array([0.3, 0.4]), np.zeros(2))
    tau = np.zeros(sim.n)
    nonce = new_nonce()
    set_timer_slack(1)
    zs = transport.open_session(transport.zenoh_config([], [endpoint]))
    pub = zs.declare_publisher(transport.plant_state_key(session, "remote"),
                               **transport.CONTROL_QOS)
    clock = RtClock(rate_hz)
    writer = StateWriter(session, "remote", PROCESS_EPOCH, sim.dt_s)  # the plant's encoder
    data = sim.data
    print(f"READY bare-mujoco {session}", flush=True)
    try:
        wall0, ru0 = time.monotonic(), resource.getrusage(resource.RUSAGE_SELF)
        clock.start()
        for k in range(round(seconds * rate_hz)):
            clock.wait()
            sim.step(tau)
            pub.put(writer.encode(k + 1, data.time, data.qpos, data.qvel, tau,
                                  sim.external_torque(), False, "running", plant_nonce=nonce))
        wall = max(time.monotonic() - wall0, 1e-9)
        ru1 = resource.getrusage(resource.RUSAGE_SELF)
    finally:
        transport.close_quietly(pub, zs)
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall * 100.0
    return {"prog": "bare-mujoco", "cpu_percent": cpu, "wall_s": wall, **clock.summary()}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m teleopnet.plant.bench_case bare SECONDS ENDPOINT SESSION``."""
    a = list(sys.argv[1:] if argv is None else argv)
    if len(a) != 4 or a[0] != "bare":
        print("usage: python -m teleopnet.plant.bench_case bare SECONDS ENDPOINT SESSION",
              file=sys.stderr)
        return 2
    print(json.dumps(bare_loop(float(a[1]), a[2], a[3])), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
