"""``teleopnet.plant.bench_case.run_case`` (the plant case of ``teleop bench rt``) runs on this
machine and returns its rows: a name, a measured value and a baseline, all numbers."""

from __future__ import annotations

import math

import pytest

from teleopnet.plant.bench_case import AGE_P99, AGE_TARGET_TICKS, PLANT_CPU, TARGETS, run_case

pytestmark = pytest.mark.integration


def test_the_plant_case_runs_and_measures_every_figure() -> None:
    rows = run_case(1.5)
    assert len(rows) == 5
    for name, value, baseline in rows:
        assert isinstance(name, str) and isinstance(value, float)
        assert isinstance(baseline, float)
        assert math.isfinite(value) and math.isfinite(baseline), (name, value, baseline)
    assert rows[0][2] == rows[1][2] == AGE_TARGET_TICKS
    assert 0 <= rows[0][1] <= rows[1][1]  # p50 <= p99
    assert rows[4][1] > 0 and rows[4][2] > 0  # both loops took CPU
    # the targets `teleop bench rt` prints are on these rows
    assert (rows[1][0], rows[4][0]) == (AGE_P99, PLANT_CPU) and set(TARGETS) == {AGE_P99, PLANT_CPU}
