"""Loopback integration: teleop-remote, teleop-netem and teleop-local as real processes over
real Zenoh (``teleop demo``'s ``run_demo``), with constant delay (push-release) and with
variable delay plus bursty loss (lossy), for a few seconds each.

Tolerances (and why):

- tracking: the real-time RMS position error over the local's run lies within 20 % of what the
  lockstep simulator predicts for the same scenario and duration (as the sites run it: with
  the safety layer they add by default, ``_analysis.rt_scenario``), and the final error (last
  1 s max) is below ``max(10 × simulated, 1e-3 rad)`` — the runs differ by scheduling jitter,
  skipped ticks and the network's own sub-millisecond delay (test_sim_vs_rt quantifies it);
- loss: the proxy's measured loss rate lies within 3 σ of the configured rate (σ of a
  Gilbert–Elliott chain's rate over the packets seen, see ``_analysis.ge_rate_sigma``);
- delay: what the proxy imposed (release − arrival) is the delay it drew plus its release error,
  checked apart: the mean of the drawn delays (scheduled release − arrival, no timing in it) is
  the configured mean over the run's send times within 1 ms (jitter ±1 ms averages out), and the
  release error (actual − scheduled release) has a median ≤ 1 ms (~0.1 ms measured). A stall of
  the shared VM delays a burst of releases by tens of ms; at most 10 % of the packets may be
  released ≥ 5 ms late that way (a proxy that releases late by itself is late for all of them);
- Ṫ: the receiver's online estimate (Remark 4) has RMS error ≤ 0.03 (the sinusoid's Ṫ peaks at
  0.157; measured ~0.008) against the Ṫ of the delays as its loop received them (each packet's
  tick time − send time: the estimator's own error, no timing in it); against the proxy's ground
  truth (the slope of the actually imposed delays) and against the delay model, ≤ 0.03 plus the
  RMS difference between those two truths measured in the same run (the receiver's loop timing:
  a tick that wakes late, under the 3 periods RtClock counts as a stall, stamps what it reads
  with its grid time; ~0.001 on a quiet machine, enough to pass 0.03 on a loaded CI runner).
  Rows in the 0.25 s (the estimator's window and a margin) after each stall ≥ 10 ms of the
  receiver's loop are left out, over ≥ 1 s of rows (else skipped, naming the stalls); the
  lockstep simulator reaches ~0.007 on the same scenario;
- every process exits with status 0 on SIGINT, and no process group is left.

The timing figures (release errors, one-way delays, Ṫ, tracking against lockstep) are judged
only where a bare 1 kHz sleep loop beside the run kept its schedule (``_baseline.py``: an
oversubscribed VM cannot keep 1 kHz, and then the test says so and skips them); the
configuration, accounting and passivity checks always run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from netem.loss import GilbertElliottLoss
from teleopnet import lockstep
from teleopnet.loop_gap import LoopGap
from teleopnet.scenario import load_scenario

from ._analysis import ge_rate_sigma, rt_scenario, tdot_error_split, tdot_vs_model
from ._baseline import require_real_time
from .conftest import group_alive

pytestmark = pytest.mark.integration

DURATION_S = 6.0
SCENARIOS = ("push-release", "lossy")


def _sim(scenario: str, duration_s: float) -> Any:
    return lockstep.run(rt_scenario(scenario).with_overrides(duration_s=round(duration_s, 3)))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_processes_exit_cleanly(demo_run: Any, scenario: str) -> None:
    r = demo_run(scenario, DURATION_S)
    assert r.result.exit_codes == {"teleop-local": 0, "teleop-netem": 0, "teleop-remote": 0}
    assert len(r.pids) == 3
    assert not [pid for pid in r.pids if group_alive(pid)], "a process group is left"
    for side, s in r.summary["sites"].items():
        assert s["fault"] is None, side
        assert s["rejected"] == 0, side
        # the loop kept its 1 kHz grid while both sites ran: every grid point of the overlap
        # is a tick run or a counted skip, and skips come only after late ticks (a stall of
        # this machine: RtClock skips the grid points of a stall ≥ 3 periods)
        assert r.summary["overlap_s"] >= 0.5 * DURATION_S
        assert s["ticks"] + s["skipped_ticks"] >= 1000 * r.summary["overlap_s"] - 3, (side, s)
        assert s["skipped_ticks"] <= 100 * s["late_ticks"], (side, s)
        tel = s["telemetry"]  # the telemetry thread woke in the loop's idle gap (loop_gap.py)
        # a snapshot a telemetry period of the loop's ticks run (a starved loop posts fewer)
        assert tel["published"] >= 0.8 * tel["hz"] * s["ticks"] / 1000, (side, tel)
        # of the wakes the machine let look for the gap (LoopGap.share_in_gap)
        assert tel["in_gap"] > 0 and LoopGap.share_in_gap(tel) >= 0.8, (side, tel)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_remote_follows_local_as_simulated(demo_run: Any, scenario: str) -> None:
    r = demo_run(scenario, DURATION_S)
    s = r.summary
    sim = _sim(scenario, s["overlap_s"]).metrics
    if sim["channel_energy_min"] is not None:  # wave laws: the channel stays passive, always
        assert s["channel_energy_min"] >= -1e-6
    require_real_time(r.machine)  # how closely real time follows lockstep is a timing
    rms_rt, rms_sim = s["rms_position_error"], sim["rms_position_error"]
    print(f"{scenario}: RMS position error real time {rms_rt:.4f} rad, lockstep {rms_sim:.4f} "
          f"rad; final {s['final_position_error']:.2e} vs {sim['final_position_error']:.2e} rad")
    assert abs(rms_rt - rms_sim) <= 0.2 * rms_sim, (rms_rt, rms_sim)
    # the final error against the lockstep run as long as the sites' simulated time: a tick
    # skipped after a stall of this machine advances the arms by nothing, so the real-time
    # arms are where the lockstep ones were that many ticks earlier
    ticks = min(v["ticks"] for v in s["sites"].values())
    short = _sim(scenario, min(s["overlap_s"], ticks / 1000)).metrics
    final_sim = max(sim["final_position_error"], short["final_position_error"])
    assert s["final_position_error"] <= max(10 * final_sim, 1e-3), (
        s["final_position_error"], final_sim, ticks)


STALL_S = 0.005  # a release this late after its schedule is a stall of the proxy's host
STALL_SHARE_MAX = 0.10  # 2 % was exceeded once on a quiet fresh-clone CI run (2.1 %: ~0.1 s
# of stalls of the proxy in the 6-s run); a proxy that is late by itself is late for all


def timer_latency_s(summary: dict[str, Any]) -> float:
    """The machine's wake-up latency in this run: the larger of the two sites' median lateness
    (their loops sleep to a deadline, as the proxy's release thread does)."""
    return max(float(v["lateness_p50_us"] or 0.0) for v in summary["sites"].values()) * 1e-6


def drawn_delay_mean_ms(gt: dict[str, Any], name: str) -> float:
    """Mean of the delays the proxy drew (scheduled release − arrival) over the delivered
    packets: what its model imposed, with no timing of this machine in it (module doc)."""
    rel = gt[f"{name}_release_actual"]
    ok = ~gt[f"{name}_dropped"] & np.isfinite(rel)
    return float((gt[f"{name}_release_scheduled"][ok] - gt[f"{name}_arrival"][ok]).mean() * 1e3)


def check_release_error(gt: dict[str, Any], name: str, summary: dict[str, Any]) -> None:
    """The proxy released on time: median error within 1 ms plus twice the run's timer latency,
    and few releases late by a stall (module doc)."""
    rel = gt[f"{name}_release_actual"]
    ok = ~gt[f"{name}_dropped"] & np.isfinite(rel)
    late = rel[ok] - gt[f"{name}_release_scheduled"][ok]
    bound = 1e-3 + 2.0 * timer_latency_s(summary)
    assert float(np.median(late)) <= bound, (name, float(np.median(late)), bound)
    # releases late by a stall: at most 10 % more than the share of ticks the sites' loops
    # woke > 1 ms late in the same run (the machine's stalls hit the proxy as much)
    share = float((late >= STALL_S + bound).mean())
    sites_late = max(v["late_ticks"] / max(1, v["ticks"]) for v in summary["sites"].values())
    assert share <= STALL_SHARE_MAX + sites_late, (name, share, sites_late)


def test_constant_delay_matches_configuration(demo_run: Any) -> None:
    r = demo_run("push-release", DURATION_S)
    gt = r.load("ground_truth")
    for name, ch in r.summary["channel"].items():
        imposed = drawn_delay_mean_ms(gt, name)
        print(f"push-release {name}: drawn delay mean {imposed:.3f} ms (imposed, all packets "
              f"{ch['imposed_delay_mean_ms']:.3f} ms), sender tick → proxy release p50 "
              f"{ch['one_way_delay_p50_ms']:.3f} ms")
        assert ch["dropped"] == 0 and ch["loss_rate"] == 0.0, name
        # 1e-6 ms: scheduled − arrival subtracts two CLOCK_MONOTONIC readings (~1e3–1e6 s),
        # whose ulps leave ~1e-10 ms in the mean of exact 100 ms delays
        assert 100.0 - 1e-6 <= imposed <= 101.0, (name, imposed, ch)
    require_real_time(r.machine)  # the rest are timings of this machine
    for name, ch in r.summary["channel"].items():
        check_release_error(gt, name, r.summary)
        # sender tick → proxy release: the drawn 100 ms plus what this machine added in this
        # run (sender tick → proxy arrival, the proxy's release error), within 1 ms
        assert 100.0 <= ch["one_way_delay_p50_ms"] <= (
            101.0 + ch["sender_to_proxy_p50_ms"] + ch["release_error_p50_us"] / 1e3), (name, ch)
    # Zenoh loopback itself loses (almost) nothing: what the proxy released while the
    # receiver ran (not before it subscribed, not after it stopped) reached its loop
    for src, dst in (("local", "remote"), ("remote", "local")):
        name = f"{src}_to_{dst}"
        rx = r.load(dst)
        t0 = rx["meta"]["t0_mono_ns"] / 1e9
        rel = gt[f"{name}_release_actual"]
        live = (rel > t0 + 0.05) & (rel < t0 + rx["t"][-1] - 0.05)
        released = set(gt[f"{name}_seq"][live].tolist())
        got = set(rx["rx_seq"].tolist())
        missing = len(released - got)
        # the receiver's ring keeps the newest 64 samples: a loop stalled longer than 64 ms
        # (this shared VM stalls) loses the oldest; the log's rows (every 10 ticks) show the
        # stalls, and only what exceeds the ring is excused
        gaps = np.diff(rx["t"]) - rx["meta"]["log_every"] * rx["meta"]["dt_s"]
        ring_loss = float(np.sum(np.maximum(gaps - 0.064, 0.0))) * 1000.0
        assert len(released) > 4000, name
        # (and a stall can overflow the proxy's transmit queue with a burst of due releases:
        # up to 0.5 % of them, as test_proxy_stats measures at 6 kHz)
        assert missing <= 3 + 0.005 * len(released) + ring_loss, (
            name, missing, len(released), ring_loss)


def test_variable_delay_and_loss_match_configuration(demo_run: Any) -> None:
    r = demo_run("lossy", DURATION_S)
    sc = load_scenario("lossy")
    gt = r.load("ground_truth")
    for name, spec in (("local_to_remote", sc.local_to_remote),
                       ("remote_to_local", sc.remote_to_local)):
        ch = r.summary["channel"][name]
        loss = spec.loss
        assert isinstance(loss, GilbertElliottLoss)
        n = ch["proxy_received"]
        sigma = ge_rate_sigma(loss, n)
        assert abs(ch["loss_rate"] - loss.mean_loss_rate()) <= 3 * sigma, (name, ch, sigma)
        # the model's expected delay at each delivered packet's own sender time (a stall of
        # the sender leaves gaps in t_send, so a time average over the range would not do)
        rel = gt[f"{name}_release_actual"]
        ok = ~gt[f"{name}_dropped"] & np.isfinite(rel)
        want_ms = float(np.mean([spec.delay.expected_at(float(t))
                                 for t in gt[f"{name}_t_send"][ok]])) * 1e3
        imposed = drawn_delay_mean_ms(gt, name)
        assert abs(imposed - want_ms) <= 1.0, (name, imposed, ch, want_ms)
        print(f"lossy {name}: loss {ch['loss_rate']:.4f} (configured "
              f"{loss.mean_loss_rate():.3f} ± {3 * sigma:.4f} over {n} packets), delay mean "
              f"{imposed:.2f} ms drawn, {ch['imposed_delay_mean_ms']:.2f} ms imposed "
              f"(configured {want_ms:.2f} ms)")
    require_real_time(r.machine)  # the release timing is this machine's
    for name in ("local_to_remote", "remote_to_local"):
        check_release_error(gt, name, r.summary)


def test_tdot_estimate_matches_proxy_ground_truth(demo_run: Any) -> None:
    r = demo_run("lossy", DURATION_S)
    sc = load_scenario("lossy")
    gt = r.load("ground_truth")
    logs = {side: r.load(side) for side in ("local", "remote")}
    require_real_time(r.machine)  # the receive times are this machine's timing
    for src, dst in (("local", "remote"), ("remote", "local")):
        name = f"{src}_to_{dst}"
        t0_src = logs[src]["meta"]["t0_mono_ns"] / 1e9
        split = tdot_error_split(logs[dst], gt, name, t0_src)
        n = int(split["n"])
        if n < 100:  # < 1 s of 100 Hz rows outside the stalls' shadows: nothing to score
            stalls = r.summary["sites"][dst]["stalls"]
            pytest.skip(f"this machine stalled the {dst} loop {stalls} times in "
                        f"{DURATION_S:g} s: {n} rows of Ṫ left to score")
        rms_model, _ = tdot_vs_model(logs[dst], sc.local_to_remote.delay if src == "local"
                                     else sc.remote_to_local.delay, t0_src)
        print(f"lossy {name}: Ṫ RMS error {split['total']:.4f} vs the proxy's ground truth "
              f"({n} rows): the estimator's own {split['estimator']:.4f}, the receiver's loop "
              f"timing's {split['machine']:.4f}; {rms_model:.4f} vs the delay model; teleop "
              f"demo's figure (stalls included) {r.summary['channel'][name]['tdot_rms_error']:.4f}")
        # the estimator against what its loop gave it (no timing in it)
        assert split["estimator"] <= 0.03, (name, split)
        # against the proxy and the model: the same, plus the share of the receiver's loop
        # timing measured in this run (late ticks under RtClock's stall rule stamp packets
        # with their grid time)
        assert split["total"] <= 0.03 + split["machine"], (name, split)
        assert rms_model <= 0.03 + split["machine"], (name, rms_model, split)
        # teleop demo's own figure scores every row, the transients after the receiver's
        # stalls included (a stall of the loaded VM once gave 0.17): it must be reported
        assert np.isfinite(r.summary["channel"][name]["tdot_rms_error"]), name
