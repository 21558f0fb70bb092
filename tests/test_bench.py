"""``teleop bench sim --json`` prints one JSON object with a row per (arm, controller) and the
issue-10 target beside each real-time factor; the bare baselines' packet codec."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest

from teleopnet.bench_baselines import PACKET, unpack_probe


def test_bench_sim_json_prints_one_json_object() -> None:
    r = subprocess.run([sys.executable, "-m", "teleopnet.cli", "bench", "sim", "--duration",
                        "0.2", "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # the whole of stdout: no table
    rows = {(x["arm"], x["controller"]): x for x in out["rows"]}
    assert set(rows) == {(a, c) for a in ("planar2", "sample6")
                         for c in ("pd+d", "scattering-tracking-vtd")}
    for (arm, _), x in rows.items():
        assert x["realtime_factor_median"] >= x["realtime_factor_min"] > 0
        assert x["cpu_realtime_factor_median"] > 0
        assert x["target"] == {"planar2": 30.0, "sample6": 15.0}[arm]
        assert x["met"] == (x["realtime_factor_median"] >= x["target"])
    assert out["duration_s"] == 0.2 and "loadavg_1min_before" in out
    for x in rows.values():  # the tick against its 8 pin.aba calls, timed in the same run
        assert x["aba_cpu_us"] > 0 and x["tick_over_8_aba"] > 0
        assert x["tick_over_8_aba"] == pytest.approx(
            x["cpu_us_per_tick"] / (out["aba_per_tick"] * x["aba_cpu_us"]), rel=1e-12)
        # the same run's by-CPU figure: 1 ms simulated per tick
        assert x["cpu_us_per_tick"] == pytest.approx(1e3 / x["cpu_realtime_factor_median"],
                                                     rel=1e-9)


def test_bench_sim_prints_the_tick_against_8_aba(capsys: pytest.CaptureFixture[str]) -> None:
    """The planar2 pd+d tick's CPU over its 8 forward-dynamics calls (two arms × RK4's 4
    stages), a finite ratio printed beside the by-CPU figure; an untimed (zero) aba baseline
    would leave it undefined ("—")."""
    from teleopnet.bench import bench_sim

    rows = bench_sim(0.2)
    text = capsys.readouterr().out
    got = re.search(r"planar2 pd\+d: tick = (\S+) × 8 aba", text)
    assert got is not None, text
    ratio = float(got.group(1))
    assert math.isfinite(ratio) and ratio > 0
    row = next(r for r in rows if (r["arm"], r["controller"]) == ("planar2", "pd+d"))
    assert ratio == pytest.approx(float(row["tick_over_8_aba"]), abs=0.05)  # type: ignore[arg-type]
    line = next(ln for ln in text.splitlines() if ln.startswith("planar2 pd+d "))
    assert re.search(rf" {row['cpu_realtime_factor_median']:.1f} +{ratio:.1f} ", line), line


def test_bare_exchange_packet_is_teleop_sized_and_round_trips() -> None:
    data = PACKET.pack(12345, 6.789)
    assert len(data) == 60  # a teleop packet of two 2-vectors is ~60-70 bytes of msgpack
    assert unpack_probe(data) == (12345, 6.789)


def test_bench_sim_table_fits_80_columns() -> None:
    """A pipe or a default terminal: nothing truncated or wrapped (the controller's name and the
    verdict were cut to ``scatteri…`` and ``missed`` wrapped onto a second line)."""
    import io

    from rich.console import Console

    from teleopnet.bench import print_sim_table

    rows = [{"arm": arm, "controller": c, "realtime_factor_median": 123.4,
             "realtime_factor_min": 100.2, "us_per_tick": 1234.5,
             "cpu_realtime_factor_median": 99.9, "target": 30.0, "aim": 50.0, "met": c == "pd+d"}
            for arm in ("planar2", "sample6") for c in ("pd+d", "scattering-tracking-vtd")]
    buf = io.StringIO()
    print_sim_table(Console(file=buf, width=80), "lockstep real-time factor (a long title "
                    "that folds onto the next line rather than being cut, as the machine's "
                    "description does)", rows)
    lines = buf.getvalue().splitlines()
    assert max(len(ln) for ln in lines) <= 80
    assert "…" not in buf.getvalue()
    body = [ln for ln in lines if ln.startswith(("planar2 ", "sample6 "))]
    assert len(body) == 4
    for ln in body:
        assert "123.4" in ln and "1234.5" in ln and "≥ 30 (50)" in ln
        assert ln.rstrip().endswith("met") or ln.rstrip().endswith("missed")
    assert sum("scattering-tracking-vtd" in ln for ln in body) == 2


def test_loop_gap_bench_runs_both_schedules_with_the_real_telemetry() -> None:
    """tests/bench/bench_loop_gap.py (docs/performance.md's collision counts): both schedules ran a
    round with the site's telemetry thread publishing, and the gap round reports its holds."""
    r = subprocess.run([sys.executable, "tests/bench/bench_loop_gap.py", "--rounds", "1",
                        "--seconds", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("planar2 pd+d: a 1 kHz loop with the site's 40 Hz telemetry")
    rows = [ln.split() for ln in lines[2:]]
    assert [row[0] for row in rows] == ["timer", "gap"]
    for row in rows:
        assert int(row[1]) >= 30 and float(row[2]) > 0.0, row  # ~40 holds in 1 s, timed


def test_wake_cost_bench_runs_every_mode_on_fresh_packets() -> None:
    """tests/bench/bench_wake_cost.py (docs/performance.md's in-loop costs): every mode ran, each
    part's site received every packet it was given (none ignored as a replay or as old)."""
    r = subprocess.run([sys.executable, "tests/bench/bench_wake_cost.py", "--ticks", "30",
                        "--rounds", "1", "planar2", "scattering-tracking-vtd"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("planar2 scattering-tracking-vtd: a bare 1 kHz RtClock loop")
    assert lines[-1] == "every packet was decoded and used"
    rows = {ln[:12].strip(): ln[12:].split() for ln in lines[2:-1]}
    assert list(rows) == ["sleep only", "decode", "Site.tick", "encode", "all three"]
    assert rows["sleep only"][2] == "—"
    for mode in ("decode", "Site.tick", "encode", "all three"):  # every part has a warm cost
        assert float(rows[mode][2]) > 0.0, rows[mode]


def test_added_latency_skips_the_senders_first_half_second_and_the_imposed_delay() -> None:
    """``teleop bench rt``'s one-way latency (sites and bare pairs alike): arrival − (the
    sender's t0 + its tick time) − the imposed delay, without the sender's first 0.5 s."""
    from teleopnet.bench import _added_latency

    t0_ns, delay_ms = 5_000_000_000, 20.0
    extra_us = {0.1: 9000.0, 0.6: 100.0, 0.7: 300.0, 0.8: 200.0}  # 0.1 s: warm-up, left out
    rows = [(k, ts, int(t0_ns + ts * 1e9 + delay_ms * 1e6 + us * 1e3))
            for k, (ts, us) in enumerate(extra_us.items())]
    got = _added_latency(rows, t0_ns, delay_ms)
    assert got["samples"] == 3
    assert got["p50_us"] == pytest.approx(200.0, abs=1e-3)
    assert got["max_us"] == pytest.approx(300.0, abs=1e-3)
    assert list(got) == ["samples", "p50_us", "p99_us", "max_us"]


def test_print_rt_prints_every_table_in_order(capsys: pytest.CaptureFixture[str]) -> None:
    """The report's header, then its five tables (sites, latency, baselines, where a site's CPU
    goes, the targets), each titled, even with no case to fill them."""
    from teleopnet.bench import _print_rt

    _print_rt({"date": "today", "machine": "this one", "scenario": "push-release", "cases": [],
               "bare_zenoh": {"one_way_p50_us": 101.0, "one_way_p99_us": None,
                              "one_way_max_us": 300.0, "samples": 5}})
    text = " ".join(capsys.readouterr().out.split())
    assert "bare zenoh-python one-way latency (process → process, callback): p50 101 µs, " \
           "p99 — µs, max 300 µs (5 samples)" in text
    titles = ["sites: period jitter", "added one-way latency", "the bare baselines of each case",
              "where a site's CPU goes", "issue 10's targets"]
    at = [text.find(t) for t in titles]
    assert -1 not in at and at == sorted(at), dict(zip(titles, at, strict=True))


def test_cases_parse_in_order_and_a_bad_name_is_one_line() -> None:
    """``--cases``: the names given, in the report's order; a bad one (or none) is one line
    naming it and the choices."""
    from teleopnet.bench import CASES, parse_cases
    from teleopnet.errors import ConfigError

    assert parse_cases("ros2, rt") == ("rt", "ros2")
    assert parse_cases("plant") == ("plant",)
    assert parse_cases(",".join(reversed(CASES))) == CASES
    for bad, what in (("rt,bogus", "'bogus'"), (" , ", "no case")):
        with pytest.raises(ConfigError) as e:
            parse_cases(bad)
        msg = str(e.value)
        assert "\n" not in msg and what in msg and "rt, plant, ros2" in msg, msg


def test_case_seconds_are_a_third_within_2_to_10() -> None:
    from teleopnet.bench import case_seconds

    assert case_seconds(30.0) == 10.0 and case_seconds(60.0) == 10.0
    assert case_seconds(9.0) == 3.0 and case_seconds(1.0) == 2.0


def test_an_extra_case_gets_its_ratio_and_target_per_row() -> None:
    """Each row: value, its same-run baseline, the ratio and the module's target; a NaN (not
    measured) is None, never a ratio; an exception is the section's one-line error."""
    from teleopnet.bench import extra_case
    from teleopnet.ros2.bench_case import BRIDGE_PER_SITE, LATENCY_P50

    rows = [(LATENCY_P50, 150.0, 100.0), (BRIDGE_PER_SITE, 0.5, 8.0),
            ("ros2 sender CPU per message (us)", math.nan, 10.0)]
    sec = extra_case("ros2", 1.0, run=lambda s: rows)
    got = {r["figure"]: r for r in sec["rows"]}
    assert sec["missing"] is None and sec["error"] is None and sec["seconds"] == 1.0
    assert got[LATENCY_P50]["ratio"] == pytest.approx(1.5)
    assert got[LATENCY_P50]["target"] == "≤ 1.5×" and got[LATENCY_P50]["met"] is True
    assert got[BRIDGE_PER_SITE]["ratio"] == pytest.approx(0.0625)
    assert got[BRIDGE_PER_SITE]["met"] is True
    sender = got["ros2 sender CPU per message (us)"]
    assert sender["value"] is None and sender["ratio"] is None and sender["met"] is None
    json.dumps(sec, allow_nan=False)  # JSON without NaN

    def boom(s: float) -> list[tuple[str, float, float]]:
        raise RuntimeError("the plant\nfell over")

    sec = extra_case("plant", 1.0, run=boom)
    assert sec["rows"] == [] and sec["error"] == "RuntimeError: the plant fell over"


def test_a_case_whose_extra_is_missing_says_what_to_install(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """Without MuJoCo (or rosbags/xxhash) the case is not run: its section names the extra,
    and ``bench_rt`` runs only the cases chosen (here no rt run at all)."""
    import importlib.util

    from teleopnet import bench

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("mujoco", "xxhash") else real(name, *a))
    out = bench.bench_rt(cases=("plant", "ros2"), json_out=True, case_s=0.1)  # short if run
    printed = json.loads(capsys.readouterr().out)
    assert printed["selected_cases"] == ["plant", "ros2"] and printed["cases"] == []
    assert "bare_zenoh" not in printed
    assert out["plant"]["missing"] == "mujoco not installed: pip install 'teleopnet[plant]'"
    assert out["ros2"]["missing"] == "xxhash not installed: pip install 'teleopnet[ros2]'"
    bench._print_rt(out)
    text = " ".join(capsys.readouterr().out.split())
    assert "plant case (issue 23)" in text and "not run — mujoco not installed: pip install " \
                                                "'teleopnet[plant]'" in text
    assert "ROS 2 case (issue 24)" in text and "'teleopnet[ros2]'" in text


def test_print_rt_prints_the_extra_cases_after_the_rt_tables(
        capsys: pytest.CaptureFixture[str]) -> None:
    """The plant and ROS 2 sections come after issue 10's targets, each row with its
    baseline, ratio, target and verdict."""
    from teleopnet.bench import _print_rt

    def sec(case: str, figure: str) -> dict[str, object]:
        return {"case": case, "seconds": 2.0, "missing": None, "error": None,
                "loadavg_1min_before": 1.0, "loadavg_1min_after": 1.5,
                "rows": [{"figure": figure, "value": 3.0, "baseline": 2.0, "ratio": 1.5,
                          "target": "≤ 2 ticks", "met": False}]}

    _print_rt({"date": "today", "machine": "this one", "scenario": "push-release", "cases": [],
               "bare_zenoh": {"one_way_p50_us": 101.0, "one_way_p99_us": None,
                              "one_way_max_us": 300.0, "samples": 5},
               "ros2": sec("ros2", "ros2 figure"), "plant": sec("plant", "plant figure")})
    text = " ".join(capsys.readouterr().out.split())
    at = [text.find(t) for t in ("issue 10's targets", "plant case (issue 23)", "plant figure",
                                 "ROS 2 case (issue 24)", "ros2 figure")]
    assert -1 not in at and at == sorted(at), at
    assert "plant figure 3.00 2.00 1.50 ≤ 2 ticks no" in text.replace("│", "").replace("  ", " ")
