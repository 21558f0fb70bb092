"""``teleop bench rt`` end to end, shortened: every figure it reports is there and plausible,
and every process it started exited cleanly. (The figures themselves come from the benchmark,
not from a timed test.)"""

from __future__ import annotations

import math

import pytest

from teleopnet.bench import bench_rt

pytestmark = pytest.mark.integration


def test_bench_rt_reports_every_figure(capsys: pytest.CaptureFixture[str]) -> None:
    out = bench_rt(duration_s=2.0, modes=(False,), bare_s=1.0, short_s=2.0, cases=("rt",))
    printed = capsys.readouterr().out
    assert "bare zenoh-python one-way latency" in printed and "added one-way latency" in printed
    bare = out["bare_zenoh"]
    assert bare["exit"] == 0 and bare["samples"] > 200
    assert 0 < bare["one_way_p50_us"] < 100_000
    kinds = [(c["delay_ms"], c["direct"]) for c in out["cases"]]
    assert kinds == [(0.0, False), (20.0, False), (0.0, True)]
    for c in out["cases"]:
        assert set(c["exit_codes"].values()) == {0}, c["exit_codes"]
        for side in ("local", "remote"):
            v = c["sites"][side]
            assert v["ticks"] > 200  # ticks run: a loaded machine's stalls skip some
            for k in ("period_jitter_p50_us", "period_jitter_p99_us", "period_jitter_p999_us",
                      "period_jitter_max_us", "cpu_percent", "tick_busy_p50_us"):
                assert v[k] is not None and math.isfinite(v[k]) and v[k] >= 0, (side, k)
        for name in ("local_to_remote", "remote_to_local"):
            lat = c["latency"][name]
            assert lat["samples"] > 200, (name, lat)  # a stalled VM answers fewer probes
            # a packet is never available before its sender's tick (+ the imposed delay)
            assert 0 < lat["p50_us"] <= lat["p99_us"], (name, lat)
            assert lat["ratio_to_bare_p50"] > 0
        if not c["direct"]:
            px = c["proxy"]
            assert px["cpu_percent"] > 0
            for name in ("local_to_remote", "remote_to_local"):
                assert px[f"{name}_release_error_p50_us"] is not None
        # the bare baselines of the same shape, run just before (teleopnet.bench_baselines)
        b = c["baseline"]
        assert set(b["exit_codes"].values()) == {0}, b["exit_codes"]
        assert (b["delay_ms"], b["direct"]) == (c["delay_ms"], c["direct"])
        for side in ("local", "remote"):
            # (ticks run: a loaded machine's stalls skip some, as the sites')
            assert b["ends"][side]["ticks"] > 200 and b["ends"][side]["cpu_percent"] > 0
        for name in ("local_to_remote", "remote_to_local"):
            assert 0 < b["latency"][name]["p50_us"], (name, b["latency"])
        if c["direct"]:
            assert b["forwarder"] is None
        else:  # the forwarder republished what both ends sent
            assert b["forwarder"]["cpu_percent"] > 0 and b["forwarder"]["forwarded"] > 400
        if c["direct"]:  # and the same pair speaking the wire format: every packet it sent
            # passed the sites' decoder (none refused), and its latency was probed
            w = c["wire_baseline"]
            assert w["wire"] and set(w["exit_codes"].values()) == {0}, w["exit_codes"]
            for side in ("local", "remote"):
                e = w["ends"][side]
                assert e["received"] > 200 and e["rejected"] == 0, (side, e)
                assert e["cpu_percent"] > 0
            for name in ("local_to_remote", "remote_to_local"):
                assert w["latency"][name]["samples"] > 200, (name, w["latency"])
        else:
            assert "wire_baseline" not in c
        for sl in (c["sleep_loop"], b["sleep_loop"]):  # the sleep loop beside each (it starts
            # once the case is ready: on a short case it may run well under a second)
            assert sl["ticks"] > 0 and sl["period_jitter_p99_us"] is not None
    # every target of issue 10 got a verdict against its baseline, and is printed
    whats = {v["what"] for v in out["verdicts"]}
    assert {"local CPU / bare exchange CPU", "proxy CPU / bare forwarder CPU",
            "local jitter p99 − sleep loop p99 (µs)",
            "local to remote latency p50 / bare p50"} <= whats, whats
    assert all(v["value"] is not None and v["met"] is not None for v in out["verdicts"])
    assert "issue 10's targets" in printed and "bare baselines" in printed
    # where a site's CPU goes: each end of the direct case against both exchanges
    floor = out["wire_floor"]
    assert [(r["path"], r["end"]) for r in floor] == [("direct", "local"), ("direct", "remote")]
    direct = out["cases"][-1]
    for r in floor:  # each end's figures are its own, in each of the three pairs
        end = r["end"]
        to_peer = f"{end}_to_{'remote' if end == 'local' else 'local'}"
        for pair, cpu, lat in ((direct["baseline"], "bare_cpu_percent", "bare_latency_p50_us"),
                               (direct["wire_baseline"], "wire_cpu_percent",
                                "wire_latency_p50_us")):
            assert r[cpu] == pair["ends"][end]["cpu_percent"], (r, cpu)
            assert r[lat] == pair["latency"][to_peer]["p50_us"], (r, lat)
        assert r["site_cpu_percent"] == direct["sites"][end]["cpu_percent"], r
        assert r["site_latency_p50_us"] == direct["latency"][to_peer]["p50_us"], r
        assert r["wire_over_bare"] > 0 and r["site_over_wire"] > 0, r
        assert math.isclose(r["site_over_bare"], r["wire_over_bare"] * r["site_over_wire"])
        assert r["wire_latency_p50_us"] > 0
    assert "where a site's CPU goes" in printed
