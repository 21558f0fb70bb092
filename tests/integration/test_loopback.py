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
- delay: the mean delay the proxy imposed (release − arrival) is the configured mean over the
  run's send times within 1 ms (release error ~0.1 ms p50, jitter ±1 ms averages out);
- Ṫ: the receiver's online estimate (Remark 4) against the proxy's ground truth (the slope of
  the actually imposed delays) has RMS error ≤ 0.03 (the sinusoid's Ṫ peaks at 0.157; measured
  0.008–0.012), leaving out the 0.5 s after each stall of the receiver's loop (what its loop
  sees really was delayed then); the lockstep simulator reaches ~0.007 on the same scenario;
- every process exits with status 0 on SIGINT, and no process group is left.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from netem.loss import GilbertElliottLoss
from teleopnet import lockstep
from teleopnet.scenario import load_scenario

from ._analysis import ge_rate_sigma, rt_scenario, tdot_vs_ground_truth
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
        assert s["ticks"] >= 0.9 * DURATION_S * 1000, side


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_remote_follows_local_as_simulated(demo_run: Any, scenario: str) -> None:
    r = demo_run(scenario, DURATION_S)
    s = r.summary
    sim = _sim(scenario, s["overlap_s"]).metrics
    rms_rt, rms_sim = s["rms_position_error"], sim["rms_position_error"]
    print(f"{scenario}: RMS position error real time {rms_rt:.4f} rad, lockstep {rms_sim:.4f} "
          f"rad; final {s['final_position_error']:.2e} vs {sim['final_position_error']:.2e} rad")
    assert abs(rms_rt - rms_sim) <= 0.2 * rms_sim, (rms_rt, rms_sim)
    assert s["final_position_error"] <= max(10 * sim["final_position_error"], 1e-3), (
        s["final_position_error"], sim["final_position_error"])
    if sim["channel_energy_min"] is not None:  # wave laws: the channel stays passive
        assert s["channel_energy_min"] >= -1e-6


def test_constant_delay_matches_configuration(demo_run: Any) -> None:
    r = demo_run("push-release", DURATION_S)
    for name, ch in r.summary["channel"].items():
        print(f"push-release {name}: imposed delay mean {ch['imposed_delay_mean_ms']:.3f} ms, "
              f"sender tick → proxy release p50 {ch['one_way_delay_p50_ms']:.3f} ms")
        assert ch["dropped"] == 0 and ch["loss_rate"] == 0.0, name
        assert 100.0 <= ch["imposed_delay_mean_ms"] <= 101.0, (name, ch)
        assert 100.0 <= ch["one_way_delay_p50_ms"] <= 102.0, (name, ch)
    # Zenoh loopback itself loses (almost) nothing: what the proxy released while the
    # receiver ran (not before it subscribed, not after it stopped) reached its loop
    gt = r.load("ground_truth")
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
        assert missing <= 3 + 0.0005 * len(released) + ring_loss, (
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
        t_send = gt[f"{name}_t_send"]
        want_ms = spec.delay.mean_over(float(t_send.min()), float(t_send.max())) * 1e3
        assert abs(ch["imposed_delay_mean_ms"] - want_ms) <= 1.0, (name, ch, want_ms)
        print(f"lossy {name}: loss {ch['loss_rate']:.4f} (configured "
              f"{loss.mean_loss_rate():.3f} ± {3 * sigma:.4f} over {n} packets), imposed delay "
              f"mean {ch['imposed_delay_mean_ms']:.2f} ms (configured {want_ms:.2f} ms)")


def test_tdot_estimate_matches_proxy_ground_truth(demo_run: Any) -> None:
    r = demo_run("lossy", DURATION_S)
    gt = r.load("ground_truth")
    logs = {side: r.load(side) for side in ("local", "remote")}
    for src, dst in (("local", "remote"), ("remote", "local")):
        name = f"{src}_to_{dst}"
        t0_src = logs[src]["meta"]["t0_mono_ns"] / 1e9
        rms, n = tdot_vs_ground_truth(logs[dst], gt, name, t0_src)
        assert n >= 300, n
        assert rms <= 0.03, (name, rms)
        print(f"lossy {name}: Ṫ RMS error {rms:.4f} vs the proxy's ground truth ({n} rows), "
              f"{r.summary['channel'][name]['tdot_rms_error']:.4f} vs the delay model")
        # teleop demo's figure (against the delay model's Ṫ, stalls included: one stall of
        # the receiver once gave 0.097 here) is bounded by the sinusoid's own Ṫ amplitude
        assert r.summary["channel"][name]["tdot_rms_error"] <= 0.157, name
    assert np.isfinite(rms)
