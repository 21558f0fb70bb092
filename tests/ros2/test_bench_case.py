"""The ROS 2 case of ``teleop bench rt`` (teleopnet.ros2.bench_case) runs on loopback and
returns sane rows: each figure a finite positive number for the ROS 2 path and for its bare
baseline, the ROS 2 path's sender doing more work than the bare put (it converts the telemetry
and encodes the CDR); the bridge's CPU is measured while it converts both sites' telemetry at
the sites' rate."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("xxhash")

from teleopnet.ros2.bench_case import TARGETS, TELEMETRY_HZ, bridge_cpu, run_case

FIGURES = ["ros2 JointState latency p50 (us)", "ros2 JointState latency p99 (us)",
           "ros2 put → checked, no conversion, p50 (us)",
           "ros2 sender CPU per message (us)", "ros2 receiver CPU per message (us)",
           "ros2 bridge CPU per site at its real rates (% of a core)",
           "ros2 bridge CPU, the whole process (% of a core)"]


def test_run_case_returns_sane_rows() -> None:
    rows = run_case(0.5)
    print(rows)
    assert [r[0] for r in rows] == FIGURES
    for name, ros2, bare in rows:
        assert math.isfinite(ros2) and math.isfinite(bare), name
        assert 0.0 < ros2 < 1e6 and 0.0 < bare < 1e6, (name, ros2, bare)
    p50, p99, wire, tx, rx, per_site, whole = rows
    assert p50[1] <= p99[1] and p50[2] <= p99[2]
    assert wire[1] <= p50[1]  # the conversion is part of the path's latency
    assert tx[1] > tx[2] and rx[1] > rx[2]  # the conversion and the decode cost something
    assert per_site[1] == pytest.approx(whole[1] / 2)  # one bridge serves both sites
    assert per_site[2] == whole[2] > 1.0  # a bare 1 kHz exchange end takes CPU
    assert set(TARGETS) <= set(FIGURES)


def test_the_bridge_converts_both_sites_telemetry_at_its_rate() -> None:
    """The bridge's CPU is measured at its real rates: each site's telemetry at
    TELEMETRY_HZ became a JointState (plus the 2 Hz status), seen by a subscriber here."""
    out = bridge_cpu(1.5)
    expected = 2 * TELEMETRY_HZ + 2.0
    assert 0.8 * expected <= out["published_per_s"] <= 1.2 * expected, out
    published = out["bridge"]["published"]
    assert published["local/joint_states"] > 0 and published["remote/joint_states"] > 0
    assert out["bridge"]["telemetry_rejected"] == 0
    for k in ("bridge", "local", "remote"):
        assert out[f"{k}_cpu_percent"] > 0.0, out
