"""The ROS 2 case of ``teleop bench rt`` (teleopnet.ros2.bench_case) runs on loopback and
returns sane rows: the four figures, each a finite positive number for the ROS 2 path and for
the bare exchange of the same bytes, the ROS 2 path's sender doing more work than the bare
put (it converts the telemetry and encodes the CDR)."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("rosbags")
pytest.importorskip("xxhash")

from teleopnet.ros2.bench_case import run_case

FIGURES = ["ros2 JointState latency p50 (us)", "ros2 JointState latency p99 (us)",
           "ros2 sender CPU per message (us)", "ros2 receiver CPU per message (us)"]


def test_run_case_returns_sane_rows() -> None:
    rows = run_case(0.3)
    print(rows)
    assert [r[0] for r in rows] == FIGURES
    for name, ros2, bare in rows:
        assert math.isfinite(ros2) and math.isfinite(bare), name
        assert 0.0 < ros2 < 1e6 and 0.0 < bare < 1e6, (name, ros2, bare)
    p50, p99, tx, rx = rows
    assert p50[1] <= p99[1] and p50[2] <= p99[2]
    assert tx[1] > tx[2] and rx[1] > rx[2]  # the conversion and the decode cost something
