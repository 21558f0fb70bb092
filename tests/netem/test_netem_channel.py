"""One impaired direction: release order, loss, duplication, determinism, pop_due, spec errors.

Tolerances (seeded): duplicate and drop rates over 20 000 packets within ±0.01 (≈ 5 binomial
standard errors at 0.1).
"""

from __future__ import annotations

import math
import re
from itertools import pairwise
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from netem.channel import Direction, DirectionSpec
from netem.delay import ConstantDelay, UniformDelay, delay_model_from_spec
from netem.loss import (
    BernoulliLoss,
    GilbertElliottLoss,
    NoLoss,
    loss_model_from_spec,
)
from netem.spec import DELAY_TABLES, LOSS_TABLES
from teleopnet.errors import ConfigError

W = "channel.local_to_remote"
DT = 0.001  # 1 kHz


def jittery(order: str = "fifo", dup: float = 0.0, p_loss: float = 0.0) -> DirectionSpec:
    return DirectionSpec.from_spec(
        {
            "delay": {"model": "uniform", "delay_s": 0.05, "jitter_s": 0.04},
            "loss": {"model": "bernoulli", "p": p_loss},
            "duplicate_p": dup,
            "order": order,
        },
        W,
    )


def feed(d: Direction[int], n: int) -> list[list[float]]:
    return [d.submit(k, k * DT) for k in range(n)]


def drain(d: Direction[int], t_end: float, step: float = DT) -> list[tuple[float, int]]:
    """Pop every step up to t_end; returns (pop time, item)."""
    out = []
    for k in range(round(t_end / step) + 1):
        t = k * step
        out += [(t, item) for item in d.pop_due(t)]
    return out


def test_defaults() -> None:
    spec = DirectionSpec.from_spec({}, W)
    assert spec.delay == ConstantDelay(0.0)
    assert isinstance(spec.loss, NoLoss)
    assert spec.duplicate_p == 0.0 and spec.order == "fifo"
    d: Direction[str] = Direction(spec, seed=0)
    assert d.submit("a", 1.0) == [1.0]
    assert d.next_due_s() == 1.0
    assert d.pop_due(0.999) == [] and d.pop_due(1.0) == ["a"]
    assert d.next_due_s() is None


def test_fifo_never_reorders() -> None:
    d: Direction[int] = Direction(jittery("fifo"), seed=3)
    rel = [r[0] for r in feed(d, 5000)]
    assert all(b >= a for a, b in pairwise(rel))
    # ... but jitter still shapes the delays, and the FIFO hold only ever delays a packet
    gt = d.stats.ground_truth()
    assert np.all(gt.release >= gt.t_send + gt.delay - 1e-15)
    assert np.any(gt.release > gt.t_send + gt.delay)
    assert np.ptp(gt.release - gt.t_send) > 0.03
    popped = [item for _, item in drain(d, 6.0)]
    assert popped == list(range(5000))
    assert d.stats.delivered == 5000 and len(d) == 0


def test_arrival_order_reorders_under_large_jitter() -> None:
    d: Direction[int] = Direction(jittery("arrival"), seed=3)
    rel = np.array([r[0] for r in feed(d, 5000)])
    gt = d.stats.ground_truth()
    assert np.allclose(rel, gt.t_send + gt.delay)  # each at its own due time
    inversions = np.sum(np.diff(rel) < 0)
    assert inversions > 1000
    popped = drain(d, 6.0)
    items = [item for _, item in popped]
    assert sorted(items) == list(range(5000)) and items != list(range(5000))
    # popped in release order
    assert all(rel[a] <= rel[b] for a, b in pairwise(items))


def test_loss_drops_and_records_nan() -> None:
    d: Direction[int] = Direction(jittery(p_loss=0.1), seed=4)
    out = feed(d, 20_000)
    gt = d.stats.ground_truth()
    assert d.stats.sent == 20_000
    assert d.stats.dropped == sum(1 for r in out if not r) == int(gt.dropped.sum())
    assert d.stats.dropped / 20_000 == pytest.approx(0.1, abs=0.01)
    assert np.all(np.isnan(gt.release[gt.dropped])) and np.all(np.isnan(gt.delay[gt.dropped]))
    assert not np.any(np.isnan(gt.release[~gt.dropped]))
    assert np.array_equal(gt.index, np.arange(20_000))
    assert np.allclose(gt.t_send, np.arange(20_000) * DT)
    assert len(drain(d, 21.0)) == 20_000 - d.stats.dropped


@pytest.mark.parametrize("order", ["fifo", "arrival"])
def test_duplicates_at_configured_rate(order: str) -> None:
    d: Direction[int] = Direction(jittery(order, dup=0.1, p_loss=0.05), seed=5)
    out = feed(d, 20_000)
    n_dup = sum(1 for r in out if len(r) == 2)
    survived = 20_000 - d.stats.dropped
    assert d.stats.duplicated == n_dup
    assert n_dup / survived == pytest.approx(0.1, abs=0.01)
    gt = d.stats.ground_truth()
    assert int(gt.duplicated.sum()) == n_dup
    assert np.all(np.isnan(gt.release_dup[~gt.duplicated]))
    assert not np.any(np.isnan(gt.release_dup[gt.duplicated]))
    assert d.stats.pending == survived + n_dup == len(d)
    popped = [item for _, item in drain(d, 21.0)]
    assert len(popped) == survived + n_dup
    counts = np.bincount(popped, minlength=20_000)
    assert np.array_equal(counts[gt.duplicated], np.full(n_dup, 2))
    if order == "fifo":
        flat = [t for r in out for t in r]
        assert all(b >= a for a, b in pairwise(flat))


def test_same_seed_same_releases_different_seed_differs() -> None:
    spec = DirectionSpec(UniformDelay(0.05, 0.04), GilbertElliottLoss.from_rate(0.1, 3.0), 0.05,
                         "arrival")
    runs = []
    for seed in (11, 11, 12):
        d: Direction[int] = Direction(spec, seed=seed)
        runs.append(feed(d, 3000))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    # the spec's stateful loss model is not shared between directions
    assert spec.loss.bad is False  # type: ignore[attr-defined]


def test_draw_order_loss_then_delay() -> None:
    """Documented order: one loss draw, then one delay draw, per packet."""
    spec = DirectionSpec(UniformDelay(0.05, 0.01), BernoulliLoss(0.3), order="arrival")
    d: Direction[int] = Direction(spec, seed=21)
    rng = np.random.Generator(np.random.PCG64(21))
    for k in range(500):
        out = d.submit(k, k * DT)
        if rng.random() < 0.3:
            assert out == []
        else:
            assert out == [pytest.approx(k * DT + 0.05 + 0.01 * (2.0 * rng.random() - 1.0))]


def test_pop_due_returns_exactly_the_due_items() -> None:
    """Against a reference: a plain list of (release, submit order, item) still pending."""
    d: Direction[int] = Direction(jittery("arrival", dup=0.05, p_loss=0.02), seed=8)
    pending: list[tuple[float, int, int]] = []
    order = 0
    rng = np.random.default_rng(0)
    now = 0.0
    n_pops = 0
    for k in range(3000):
        t = k * DT
        for r in d.submit(k, t):
            pending.append((r, order, k))
            order += 1
        if rng.random() < 0.3:  # pop at irregular, non-decreasing instants
            now = max(now, t + rng.uniform(-0.01, 0.02))
            got = d.pop_due(now)
            due = sorted(p for p in pending if p[0] <= now)
            assert got == [item for _, _, item in due]
            pending = [p for p in pending if p[0] > now]
            nxt = d.next_due_s()
            if pending:
                assert nxt == min(p[0] for p in pending) and nxt > now
            else:
                assert nxt is None
            assert len(d) == len(pending)
            n_pops += len(got)
    assert n_pops > 2000 and d.stats.delivered == n_pops


def test_t_arrive_shifts_release() -> None:
    d: Direction[str] = Direction(DirectionSpec(ConstantDelay(0.1)), seed=0)
    assert d.submit("x", t_send_s=5.0, t_arrive_s=5.02) == [pytest.approx(5.12)]
    gt = d.stats.ground_truth()
    assert gt.t_send[0] == 5.0 and gt.t_arrive[0] == 5.02 and gt.delay[0] == 0.1


def test_time_varying_delay_is_drawn_by_send_time() -> None:
    spec = DirectionSpec.from_spec(
        {"delay": {"model": "steps", "steps": [[0, 0.01], [1, 0.2]], "ramp_s": 0.5},
         "order": "arrival"}, W
    )
    d: Direction[int] = Direction(spec, seed=0)
    assert d.submit(0, 0.5, t_arrive_s=1.4) == [pytest.approx(1.41)]
    assert d.submit(1, 1.25, t_arrive_s=1.25) == [pytest.approx(1.25 + 0.105)]


def test_no_ground_truth_recording() -> None:
    d: Direction[int] = Direction(jittery(), seed=1, record_ground_truth=False)
    feed(d, 100)
    assert d.stats.sent == 100 and d.stats.ground_truth().t_send.size == 0


def test_submit_and_pop_are_cheap() -> None:
    import time

    d: Direction[int] = Direction(jittery(p_loss=0.01), seed=1)
    t0 = time.perf_counter()
    for k in range(20_000):
        d.submit(k, k * DT)
        d.pop_due(k * DT)
    per_packet = (time.perf_counter() - t0) / 20_000
    assert per_packet < 50e-6  # typically ~3 µs; generous for slow CI machines


# -------------------------------------------------------------------------------------------
# Spec errors
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        ({"dealy": {}}, rf"^{W}\.dealy = \{{\}}: unknown key; allowed: "
                        r"delay, duplicate_p, loss, order$"),
        ({"duplicate_p": 1.5}, rf"^{W}\.duplicate_p = 1\.5: must be in \[0, 1\] \(probability\)$"),
        ({"duplicate_p": "x"}, rf"^{W}\.duplicate_p = \"x\": must be a number"),
        ({"order": "lifo"}, rf'^{W}\.order = "lifo": must be one of: arrival, fifo \(fifo never '
                            r"reorders; arrival releases each packet at its own due time\)$"),
        ({"order": 1}, rf"^{W}\.order = 1: must be one of: arrival, fifo"),
        ({"delay": 0.1}, rf"^{W}\.delay = 0\.1: must be a table"),
        ({"delay": {"model": "uniform", "delay_s": 0.1, "jitter_s": -0.1}},
         rf"^{W}\.delay\.jitter_s = -0\.1: must be in \[0, 3600\] \(s\)$"),
        ({"loss": {"model": "bernoulli", "p": 2}}, rf"^{W}\.loss\.p = 2: must be in \[0, 1\]"),
        ({"loss": {"model": "gilbert"}}, rf'^{W}\.loss\.model = "gilbert": unknown model'),
    ],
)
def test_direction_spec_errors(spec: dict, pattern: str) -> None:
    with pytest.raises(ConfigError) as err:
        DirectionSpec.from_spec(spec, W)
    assert re.search(pattern, str(err.value)), str(err.value)


def test_direction_spec_trace_uses_base_dir(tmp_path: Path) -> None:
    (tmp_path / "t.csv").write_text("t_s,delay_s\n0,0.02\n10,0.04\n")
    spec = DirectionSpec.from_spec({"delay": {"model": "trace", "file": "t.csv"}}, W,
                                   base_dir=tmp_path)
    assert spec.delay.nominal(5.0) == pytest.approx(0.03)


def test_direct_construction_is_checked() -> None:
    with pytest.raises(ConfigError, match=r"duplicate_p = -0\.5"):
        DirectionSpec(duplicate_p=-0.5)
    with pytest.raises(ConfigError, match=r"order"):
        DirectionSpec(order="lifo")  # type: ignore[arg-type]


# Hypothesis: random garbage never raises anything but ConfigError, and whatever is accepted
# behaves (delays within [0, upper bound], rates in [0, 1]).

KEYS = [
    "model", "delay_s", "jitter_s", "mean_s", "std_s", "shape", "scale_s", "cap_s",
    "amplitude_s", "freq_hz", "phase_rad", "steps", "ramp_s", "file", "p", "p_gb", "p_bg",
    "loss_good", "loss_bad", "rate", "mean_burst", "delay", "loss", "duplicate_p", "order",
    "bogus", "",
]
MODELS = ["constant", "uniform", "normal", "pareto", "sinusoid", "steps", "trace", "none",
          "bernoulli", "gilbert-elliott", "fifo", "arrival", "builtin:example-delay.csv",
          "builtin:../x.csv", "nope.csv"]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0),
    st.sampled_from(MODELS), st.text(max_size=8),
)
pairs = st.lists(st.one_of(st.tuples(st.floats(0, 10), st.floats(0, 1)).map(list), scalars),
                 max_size=4)
values = st.recursive(
    st.one_of(scalars, pairs),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.sampled_from(KEYS), inner, max_size=4)),
    max_leaves=12,
)
garbage = st.dictionaries(st.one_of(st.sampled_from(KEYS), st.integers(), st.text(max_size=4)),
                          values, max_size=6)


# "Plausible" specs: a real model with its own keys and mostly numeric values, so that a good
# share is accepted and then exercised.
numbers = st.one_of(st.floats(-0.2, 1.5), st.integers(-1, 4), st.floats(0.0, 0.2),
                    st.sampled_from([0.0, 1.0, 1e-300, 1e300]))
step_lists = st.lists(st.tuples(st.floats(0.0, 10.0), st.floats(0.0, 0.5)).map(list),
                      min_size=1, max_size=4).map(lambda xs: [[0.0, xs[0][1]], *sorted(xs[1:])])
FILES = st.sampled_from(["builtin:example-delay.csv", "missing.csv", "builtin:nope.csv"])


def _plausible(models: dict[str, Any], special: dict[str, Any]) -> Any:
    def one(name: str) -> Any:
        return st.fixed_dictionaries(
            {"model": st.just(name)},
            optional={f.encode_name: special.get(f.encode_name, numbers)
                      for f in msgspec.structs.fields(models[name])},
        )
    return st.sampled_from(sorted(models)).flatmap(one)


delay_like = _plausible(DELAY_TABLES, {"steps": st.one_of(step_lists, values), "file": FILES})
loss_like = _plausible(LOSS_TABLES, {})
direction_like = st.fixed_dictionaries(
    {}, optional={"delay": st.one_of(delay_like, values), "loss": st.one_of(loss_like, values),
                  "duplicate_p": st.one_of(values, st.floats(0, 1)),
                  "order": st.sampled_from(["fifo", "arrival", "x"])},
)


def _exercise_delay(m: Any) -> None:
    rng = np.random.default_rng(0)
    ub = m.upper_bound_s()
    assert math.isfinite(ub) and ub >= 0.0
    for t in (0.0, 0.37, 5.0, 60.0):
        x = m.sample(t, rng)
        assert 0.0 <= x <= ub
        tr = t + m.nominal(t)
        assert math.isfinite(m.send_time_for(tr)) and math.isfinite(m.tdot_true(tr))
    assert math.isfinite(m.mean_s())


@settings(max_examples=200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(spec=st.one_of(garbage, delay_like))
def test_garbage_delay_specs_raise_only_config_error(spec: dict) -> None:
    try:
        m = delay_model_from_spec(spec, "x.delay", base_dir=Path(__file__).parent)
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith("x.delay")
        return
    _exercise_delay(m)


@settings(max_examples=200, deadline=None, database=None)
@given(spec=st.one_of(garbage, loss_like))
def test_garbage_loss_specs_raise_only_config_error(spec: dict) -> None:
    try:
        m = loss_model_from_spec(spec, "x.loss")
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith("x.loss")
        return
    assert 0.0 <= m.mean_loss_rate() <= 1.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        assert m.lost(rng) in (True, False)


@settings(max_examples=200, deadline=None, database=None)
@given(spec=st.one_of(garbage, direction_like))
def test_garbage_direction_specs_raise_only_config_error(spec: dict) -> None:
    try:
        ds = DirectionSpec.from_spec(spec, "x")
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith("x")
        return
    d: Direction[int] = Direction(ds, seed=0)
    for k in range(20):
        for r in d.submit(k, k * DT):
            assert r >= k * DT
    _exercise_delay(ds.delay)
