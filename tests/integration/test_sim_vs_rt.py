"""The same scenario in the lockstep simulator and in real time (remote, proxy and local as
processes over Zenoh on loopback) give the same trajectories, to within stated tolerances.

Both run the same Site and law objects with the same scenario (as the real-time sites build it,
``_analysis.rt_scenario``) and the same impairment models and seed; they differ in:

- scheduling: real ticks wake late (p50 tens of µs; stalls of several ms on this shared VM),
  and a tick more than 3 periods late skips the missed grid points, during which the arm is
  frozen (``rt_clock``'s stall rule): after ``k`` skipped ticks the arm's own time lags the
  clock by ``k`` ms, while the human's force follows the clock;
- the network's own delay: a packet reaches the peer's loop ~0.1–0.5 ms after the delay the
  proxy imposes, so it is sometimes used one tick later than in the simulator; the two sites'
  ticks are half a period apart (the simulator runs both at the same instant);
- the start: the remote runs (in safe hold) before the local starts, and with loss, the
  Gilbert–Elliott chain of the remote→local direction has seen more packets by then, so the
  loss pattern differs from the simulator's.

Measured (2-core VM shared with other test runs, 6 s): per arm, the RMS deviation between the
simulated and the real trajectory is ~0.01–0.02 rad and the maximum ~0.04–0.12 rad, for a
motion of ~0.7 rad. The largest deviation is at the start (t ≈ 0.1 s): in real time the
local gets the remote's packets from its first tick (the remote was already running), in the
simulator only from t = 0.1 s (both start together), so the coupling and the safety layer's
resume ramp start 0.1 s earlier. Tolerances: RMS ≤ 0.05 rad, max ≤ 0.25 rad per arm, each plus
s × the motion where s is the share of grid points the run's stalls skipped (the arms' lag, as
this machine gave it in the same run), and the scored tracking metrics agree within 20 %
(test_loopback).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from teleopnet import lockstep

from ._analysis import aligned_positions, rt_scenario
from ._baseline import require_real_time

pytestmark = pytest.mark.integration

DURATION_S = 6.0  # the same runs as test_loopback (cached per test session)


def _interp(t: np.ndarray, ts: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, ts, q[:, j]) for j in range(q.shape[1])])


@pytest.mark.parametrize("scenario", ["push-release", "lossy"])
def test_lockstep_and_real_time_agree(demo_run: Any, scenario: str) -> None:
    r = demo_run(scenario, DURATION_S)
    require_real_time(r.machine)  # stalls freeze the real-time arms: a timing of this machine
    loc, rem = r.load("local"), r.load("remote")
    t, q_l, q_r = aligned_positions(loc, rem)
    tr = lockstep.run(rt_scenario(scenario).with_overrides(
        duration_s=round(float(t[-1]) + 0.05, 3))).trace
    dev_l = np.linalg.norm(q_l - _interp(t, tr.t, tr.q_l), axis=1)
    dev_r = np.linalg.norm(q_r - _interp(t, tr.t, tr.q_r), axis=1)
    motion = float(np.max(np.linalg.norm(tr.q_l - tr.q_l[0], axis=1)))
    skipped = {k: v["skipped_ticks"] for k, v in r.summary["sites"].items()}

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    print(f"{scenario}: motion {motion:.3f} rad; deviation sim vs rt, local RMS "
          f"{rms(dev_l):.4f} max {dev_l.max():.4f} rad at t = {t[np.argmax(dev_l)]:.2f} s, "
          f"remote RMS {rms(dev_r):.4f} max {dev_r.max():.4f} rad; "
          f"skipped ticks {skipped}")
    assert t[-1] - t[0] >= DURATION_S - 1.0
    # a skipped tick (a stall of this machine) advances the arm by nothing while the human and
    # the delays go on in wall time: over a run whose grid lost a share s of its points the
    # real-time arms trail the lockstep ones by up to s·t, up to s × the motion's extent
    s_lost = max(v["skipped_ticks"] / max(1, v["ticks"] + v["skipped_ticks"])
                 for v in r.summary["sites"].values())
    for name, dev in (("local", dev_l), ("remote", dev_r)):
        assert rms(dev) <= 0.05 + s_lost * motion, (name, rms(dev), s_lost)
        assert dev.max() <= 0.25 + s_lost * motion, (name, dev.max(), s_lost)
