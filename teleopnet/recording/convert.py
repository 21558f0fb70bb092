"""A lockstep run written as a recording: ``teleop sim --record``.

:func:`record_trace` turns a ``lockstep.SimResult`` into the sites' ``/<side>/tick`` channels
(both sides in one file, clock origin 0), the same channels a real-time run records, so
``teleop report`` and the station's replay read a simulated run as they read a real one.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet import channels
from teleopnet.arm import Arm
from teleopnet.laws import get_law
from teleopnet.recording.writer import McapRecorder, tick_encoder

__all__ = ["record_trace"]


def record_trace(path: str | Path, res: Any, sc: Any) -> dict[str, Any]:
    """Write a lockstep run (``lockstep.SimResult``) as the sites' ``/<side>/tick`` channels
    (both sides in one file, clock origin 0): the same channels a real-time run records.
    Per tick ``q, dq`` are the state after the tick (as the real-time sites record them),
    ``E_port_J`` carries the whole channel energy on the local side (so E = local − remote),
    and what the trace does not keep (τ_e/τ_h, the peer's packets) is null."""
    tr = res.trace
    law = get_law(res.controller)
    gains = law.GainsT.from_mapping(sc.gains.get(law.name, {}), where=f"gains.{law.name}")
    N = len(tr.t)
    n = tr.q_l.shape[1] if N else 0
    rec = McapRecorder(path, queue_capacity=max(16, 2 * N + 4))
    enc = tick_encoder(n)
    chans = {s: rec.add_channel(channels.topic(s, "tick"), "tick", enc) for s in ("local",
                                                                                  "remote")}
    rec.start({"side": "sim", "session": "lockstep", "controller": res.controller,
               "scenario": res.scenario, "rate_hz": sc.rate_hz, "dt_s": sc.dt_s, "n": n,
               "arm": sc.arm_local, "has_channel_energy": law.has_channel_energy(),
               "beta_r": law.beta_r(gains), "t0_unix_ns": 0, "t0_mono_ns": 0})
    arms = {"local": Arm.load(sc.arm_local), "remote": Arm.load(sc.arm_remote)}
    nan = math.nan
    for s, q, dq, tau, tdot, hold in (
        ("local", tr.q_l, tr.dq_l, tr.tau_l, tr.tdot_l_est, tr.hold_l),
        ("remote", tr.q_r, tr.dq_r, tr.tau_r, tr.tdot_r_est, tr.hold_r),
    ):
        arm = arms[s]
        zeros = np.zeros(n)
        for k in range(N):
            j = min(k + 1, N - 1)
            E = float(tr.E[k]) if s == "local" and law.has_channel_energy() else 0.0
            rec.put(chans[s], round(float(tr.t[k]) * 1e9),
                    (float(tr.t[k]), q[j], dq[j], tau[k], zeros, None, nan, float(tdot[k]),
                     nan, arm.kinetic_energy(q[j], dq[j]), nan, E, 2 if hold[k] else 1, 0.0))
    return rec.close({"metrics": res.metrics})
