"""``teleop bench rt`` end to end, shortened: every figure it reports is there and plausible,
and every process it started exited cleanly. (The figures themselves come from the benchmark,
not from a timed test.)"""

from __future__ import annotations

import math

import pytest

from teleopnet.bench import bench_rt

pytestmark = pytest.mark.integration


def test_bench_rt_reports_every_figure(capsys: pytest.CaptureFixture[str]) -> None:
    out = bench_rt(duration_s=2.0, modes=(False,), bare_s=1.0, short_s=2.0)
    printed = capsys.readouterr().out
    assert "bare zenoh-python one-way latency" in printed and "added one-way latency" in printed
    bare = out["bare_zenoh"]
    assert bare["exit"] == 0 and bare["samples"] > 500
    assert 0 < bare["one_way_p50_us"] < 100_000
    kinds = [(c["delay_ms"], c["direct"]) for c in out["cases"]]
    assert kinds == [(0.0, False), (20.0, False), (0.0, True)]
    for c in out["cases"]:
        assert set(c["exit_codes"].values()) == {0}, c["exit_codes"]
        for side in ("local", "remote"):
            v = c["sites"][side]
            assert v["ticks"] > 1000
            for k in ("period_jitter_p50_us", "period_jitter_p99_us", "period_jitter_p999_us",
                      "period_jitter_max_us", "cpu_percent", "tick_busy_p50_us"):
                assert v[k] is not None and math.isfinite(v[k]) and v[k] >= 0, (side, k)
        for name in ("local_to_remote", "remote_to_local"):
            lat = c["latency"][name]
            assert lat["samples"] > 500, (name, lat)
            # a packet is never available before its sender's tick (+ the imposed delay)
            assert 0 < lat["p50_us"] <= lat["p99_us"], (name, lat)
            assert lat["ratio_to_bare_p50"] > 0
        if not c["direct"]:
            px = c["proxy"]
            assert px["cpu_percent"] > 0
            for name in ("local_to_remote", "remote_to_local"):
                assert px[f"{name}_release_error_p50_us"] is not None
