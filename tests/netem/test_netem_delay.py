"""Delay models: bounds, moments, the smooth part, A4 checks, traces, and the receiver-side Ṫ.

Tolerances: over N = 20 000 seeded draws a sample mean must be within 5 standard errors
(5·σ/√N) of the model's mean, a sample standard deviation within 3 % of the law's, and a tail
frequency within 5 binomial standard errors of its probability.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from netem.delay import (
    ConstantDelay,
    DelayModel,
    NormalDelay,
    ParetoDelay,
    SinusoidDelay,
    StepsDelay,
    TraceDelay,
    UniformDelay,
    delay_model_from_spec,
)
from netem.delay_traces import EXAMPLE_TRACE, load_trace
from teleopnet.errors import ConfigError

N = 20_000
W = "channel.local_to_remote.delay"


def draws(model: DelayModel, seed: int = 1, t_max: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ts = np.linspace(0.0, t_max, N) if t_max > 0 else np.zeros(N)
    return np.array([model.sample(float(t), rng) for t in ts])


def assert_mean(x: np.ndarray, mean: float, std: float) -> None:
    se = std / math.sqrt(len(x))
    assert abs(x.mean() - mean) <= 5 * se + 1e-12, (x.mean(), mean, se)


SPECS = [
    {"model": "constant", "delay_s": 0.05},
    {"model": "uniform", "delay_s": 0.05, "jitter_s": 0.02},
    {"model": "uniform", "delay_s": 0.01, "jitter_s": 0.03},  # clips at 0
    {"model": "normal", "mean_s": 0.08, "std_s": 0.01},
    {"model": "normal", "mean_s": 0.01, "std_s": 0.02},  # truncated hard at 0
    {"model": "pareto", "delay_s": 0.04, "shape": 2.5, "scale_s": 0.01},
    {"model": "pareto", "delay_s": 0.04, "shape": 1.5, "scale_s": 0.01, "cap_s": 0.1},
    {"model": "sinusoid", "mean_s": 0.1, "amplitude_s": 0.05, "freq_hz": 0.5, "jitter_s": 0.01},
    {"model": "sinusoid", "mean_s": 0.02, "amplitude_s": 0.02, "freq_hz": 1.0, "jitter_s": 0.01},
    {"model": "steps", "steps": [[0, 0.05], [2, 0.2], [5, 0.1]], "ramp_s": 0.5, "jitter_s": 0.005},
    {"model": "trace", "file": "builtin:example-delay.csv", "jitter_s": 0.003},
]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s["model"])
def test_samples_within_zero_and_upper_bound(spec: dict) -> None:
    model = delay_model_from_spec(spec, W)
    x = draws(model, t_max=30.0)
    assert np.all(x >= 0.0)
    assert np.all(x <= model.upper_bound_s())
    assert np.all(np.isfinite(x))


def test_constant() -> None:
    m = delay_model_from_spec({"model": "constant", "delay_s": 0.07}, W)
    assert isinstance(m, ConstantDelay)
    assert m.sample(3.0, np.random.default_rng(0)) == 0.07
    assert m.mean_s() == m.upper_bound_s() == m.nominal(12.0) == 0.07
    assert m.send_time_for(1.0) == pytest.approx(0.93)
    assert m.tdot_true(1.0) == 0.0


def test_uniform_moments() -> None:
    m = delay_model_from_spec({"model": "uniform", "delay_s": 0.05, "jitter_s": 0.02}, W)
    assert isinstance(m, UniformDelay)
    x = draws(m)
    std = 0.02 / math.sqrt(3.0)
    assert m.mean_s() == pytest.approx(0.05)
    assert_mean(x, 0.05, std)
    assert x.std() == pytest.approx(std, rel=0.03)
    assert x.min() >= 0.03 and x.max() <= 0.07
    assert m.nominal(4.0) == 0.05 and m.tdot_true(4.0) == 0.0


def test_uniform_clipped_at_zero_mean() -> None:
    m = UniformDelay(0.01, 0.03)
    x = draws(m)
    assert m.mean_s() == pytest.approx((0.01 + 0.03) ** 2 / (4 * 0.03))
    assert_mean(x, m.mean_s(), x.std())
    assert np.mean(x == 0.0) == pytest.approx(1 / 3, abs=0.02)


@pytest.mark.parametrize(("mean", "std"), [(0.08, 0.01), (0.01, 0.02)])
def test_normal_truncated_moments(mean: float, std: float) -> None:
    m = delay_model_from_spec({"model": "normal", "mean_s": mean, "std_s": std}, W)
    assert isinstance(m, NormalDelay)
    assert m.upper_bound_s() == pytest.approx(mean + 4 * std)
    x = draws(m)
    assert_mean(x, m.mean_s(), m.std_s_true())
    assert x.std() == pytest.approx(m.std_s_true(), rel=0.03)
    if mean >= 4 * std:  # practically untruncated: the spec's parameters
        assert m.mean_s() == pytest.approx(mean, rel=1e-3)
        assert m.std_s_true() == pytest.approx(std, rel=1e-3)
    else:  # truncation at 0 raises the mean above mean_s
        assert m.mean_s() > mean + 0.5 * std


def test_normal_zero_std_is_constant() -> None:
    m = NormalDelay(0.03, 0.0)
    assert m.sample(0.0, np.random.default_rng(0)) == 0.03 == m.mean_s() == m.upper_bound_s()


def test_pareto_mean_tail_and_cap() -> None:
    m = delay_model_from_spec(
        {"model": "pareto", "delay_s": 0.04, "shape": 2.5, "scale_s": 0.01}, W
    )
    assert isinstance(m, ParetoDelay)
    assert m.upper_bound_s() == pytest.approx(0.04 + 20 * 0.01)  # the default cap
    x = draws(m)
    assert x.min() >= 0.04
    assert_mean(x, m.mean_s(), x.std())
    # the capped mean is a hair below the uncapped delay_s + scale_s/(shape-1)
    assert 0.0 < (0.04 + 0.01 / 1.5) - m.mean_s() < 1e-4
    for y in (0.5, 1.0, 3.0):
        p = m.tail_probability(0.04 + y * 0.01)
        assert p == pytest.approx((1 + y) ** -2.5)
        se = math.sqrt(p * (1 - p) / N)
        assert abs(np.mean(x > 0.04 + y * 0.01) - p) <= 5 * se


def test_pareto_explicit_cap_is_hit() -> None:
    m = ParetoDelay(0.04, 1.5, 0.01, cap_s=0.1)
    x = draws(m)
    assert x.max() == 0.1
    p_cap = (1 + 6.0) ** -1.5  # P(scale·Y > 0.06)
    assert np.mean(x == 0.1) == pytest.approx(p_cap, abs=5 * math.sqrt(p_cap / N))
    assert_mean(x, m.mean_s(), x.std())


def test_sinusoid_nominal_and_moments() -> None:
    spec = {"model": "sinusoid", "mean_s": 0.1, "amplitude_s": 0.05, "freq_hz": 0.5,
            "phase_rad": 0.3, "jitter_s": 0.01}
    m = delay_model_from_spec(spec, W)
    assert isinstance(m, SinusoidDelay)
    for t in (0.0, 0.25, 1.0, 1.7, 13.2):
        assert m.nominal(t) == pytest.approx(0.1 + 0.05 * math.sin(math.pi * t + 0.3))
        assert m.nominal_rate(t) == pytest.approx(0.05 * math.pi * math.cos(math.pi * t + 0.3))
    assert m.upper_bound_s() == pytest.approx(0.16)
    assert m.max_abs_rate() == pytest.approx(0.05 * math.pi)
    # the jitter around the nominal: uniform ± 0.01 at each send time
    rng = np.random.default_rng(3)
    ts = np.linspace(0.0, 40.0, N)
    resid = np.array([m.sample(float(t), rng) - m.nominal(float(t)) for t in ts])
    assert np.abs(resid).max() <= 0.01 + 1e-15
    assert resid.std() == pytest.approx(0.01 / math.sqrt(3), rel=0.03)
    x = draws(m, t_max=40.0)
    assert m.mean_s() == 0.1
    assert_mean(x, 0.1, x.std())


def test_sinusoid_mean_with_clipping_matches_time_average() -> None:
    m = SinusoidDelay(0.02, 0.02, 1.0, jitter_s=0.01)
    assert m.mean_s() > 0.02  # clipping at 0 lifts the mean
    x = draws(m, t_max=20.0)
    assert_mean(x, m.mean_s(), x.std())


def test_sinusoid_a4_rejected() -> None:
    with pytest.raises(ConfigError, match=r"amplitude_s = 0\.2: .*A4"):
        delay_model_from_spec(
            {"model": "sinusoid", "mean_s": 0.3, "amplitude_s": 0.2, "freq_hz": 1.0}, W
        )
    # just inside A4 is accepted
    SinusoidDelay(0.3, 0.99 / (2 * math.pi), 1.0)


def test_sinusoid_send_time_and_tdot_true_against_finite_differences() -> None:
    m = SinusoidDelay(0.1, 0.05, 0.5)
    t_r = np.linspace(0.5, 4.5, 801)
    # send_time_for inverts t_r = t_s + d(t_s)
    for tr in t_r[::40]:
        ts = m.send_time_for(float(tr))
        assert ts + m.nominal(ts) == pytest.approx(tr, abs=1e-12)
    h = 1e-5

    def T(tr: float) -> float:
        return tr - m.send_time_for(tr)

    fd = np.array([(T(tr + h) - T(tr - h)) / (2 * h) for tr in t_r])
    true = np.array([m.tdot_true(float(tr)) for tr in t_r])
    assert np.max(np.abs(true - fd)) < 1e-6
    assert m.delay_at_receiver(2.0) == pytest.approx(T(2.0))
    # The naive readings differ: d'(t_r) (wrong time and no 1/(1+d') factor) by ≈ 0.072,
    # d'(t_s) (no 1/(1+d') factor) by ≈ 0.029 at this mean 0.1, amplitude 0.05, 0.5 Hz.
    naive_tr = np.array([m.nominal_rate(float(tr)) for tr in t_r])
    naive_ts = np.array([m.nominal_rate(m.send_time_for(float(tr))) for tr in t_r])
    assert 0.065 < np.max(np.abs(true - naive_tr)) < 0.08
    assert 0.025 < np.max(np.abs(true - naive_ts)) < 0.032
    # closed form of the worst case of the factor: r - r/(1+r) at r = -2πfA
    r = -0.05 * math.pi
    assert np.max(np.abs(true - naive_ts)) == pytest.approx(abs(r / (1 + r) - r), rel=1e-3)


def test_steps_without_ramp() -> None:
    m = delay_model_from_spec({"model": "steps", "steps": [[0, 0.05], [2, 0.2], [5, 0.1]]}, W)
    assert isinstance(m, StepsDelay)
    assert [m.nominal(t) for t in (0.0, 1.99, 2.0, 4.9, 5.0, 100.0)] == [
        0.05, 0.05, 0.2, 0.2, 0.1, 0.1]
    assert m.upper_bound_s() == 0.2
    assert m.mean_s() == 0.1  # held at the last step
    assert m.mean_over(0.0, 8.0) == pytest.approx((2 * 0.05 + 3 * 0.2 + 3 * 0.1) / 8, abs=1e-3)
    assert m.max_abs_rate() == math.inf
    # jump up at t=2: packets sent just before arrive by 2.05, just after at 2.2: in between
    # nothing arrives, T grows at slope 1, and the latest arrived send time is 2.
    assert m.send_time_for(1.0) == pytest.approx(0.95)
    assert m.send_time_for(2.1) == 2.0 and m.tdot_true(2.1) == 1.0
    assert m.delay_at_receiver(2.1) == pytest.approx(0.1)
    assert m.send_time_for(3.0) == pytest.approx(2.8) and m.tdot_true(3.0) == 0.0
    # jump down at t=5: packets sent after 5 arrive from 5.1, before packets sent at 4.9
    # (arrive 5.1); the latest arrived send time wins, T drops from 0.2 to 0.1.
    assert m.send_time_for(5.05) == pytest.approx(4.85)
    assert m.send_time_for(5.15) == pytest.approx(5.05)
    assert m.delay_at_receiver(5.15) == pytest.approx(0.1)


def test_steps_with_ramp_interpolates_and_gives_piecewise_tdot() -> None:
    m = delay_model_from_spec(
        {"model": "steps", "steps": [[0, 0.05], [1, 0.25], [3, 0.05]], "ramp_s": 0.4}, W
    )
    assert m.nominal(0.99) == 0.05
    assert m.nominal(1.2) == pytest.approx(0.15)
    assert m.nominal(1.4) == pytest.approx(0.25)
    assert m.nominal(3.1) == pytest.approx(0.2)
    assert m.nominal_rate(1.2) == pytest.approx(0.5)
    assert m.nominal_rate(3.1) == pytest.approx(-0.5)
    assert m.max_abs_rate() == pytest.approx(0.5)
    # receiver view: ramp up arrives over [1.05, 1.65], Ṫ = 0.5/1.5; ramp down over [3.25, 3.45]
    # with Ṫ = -0.5/0.5 = -1
    for tr, expect in [(0.5, 0.0), (1.2, 1 / 3), (1.6, 1 / 3), (2.0, 0.0), (3.3, -1.0),
                       (3.5, 0.0)]:
        assert m.tdot_true(tr) == pytest.approx(expect), tr
        ts = m.send_time_for(tr)
        assert ts + m.nominal(ts) == pytest.approx(tr)
    h = 1e-6
    for tr in (1.2, 3.3):
        fd = (m.delay_at_receiver(tr + h) - m.delay_at_receiver(tr - h)) / (2 * h)
        assert fd == pytest.approx(m.tdot_true(tr), rel=1e-6)


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        ({"steps": [[0, 0.05], [1, 0.3]], "ramp_s": 0.2},
         r"ramp_s = 0\.2: .*A4.*need ramp_s > 0\.25"),
        ({"steps": [[0, 0.05], [1, 0.1], [1.2, 0.05]], "ramp_s": 0.3},
         r"ramp_s = 0\.3: .*overlaps"),
        ({"steps": [[0.5, 0.05]]}, r"steps\[0\] = \[0\.5, 0\.05\]: the first step must start"),
        ({"steps": [[0, 0.05], [2, 0.1], [1, 0.2]]}, r"steps\[2\] = .*must increase"),
        ({"steps": [[0, -0.05]]}, r"steps\[0\]\[1\] = -0\.05: must be in \[0, 3600\] \(s\)$"),
        ({"steps": []}, r"steps = \[\]: must have at least 1 entry \(\[t_s, delay_s\] pairs"),
        ({"steps": [[0, "a"]]}, r"steps\[0\]\[1\] = \"a\": must be a number"),
        ({"steps": [[0, 0.1, 3]]},
         r"steps\[0\] = \[0, 0\.1, 3\]: must have 2 entries \(\[t_s, delay_s\]"),
        ({"steps": "0,0.1"}, r"steps = \"0,0\.1\": must be a list"),
        ({}, r"steps: missing"),
    ],
)
def test_steps_rejections(spec: dict, pattern: str) -> None:
    with pytest.raises(ConfigError, match=W.replace(".", r"\.") + r"\." + pattern):
        delay_model_from_spec({"model": "steps", **spec}, W)


def write(tmp_path: Path, text: str, name: str = "d.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_trace_interpolates_and_holds(tmp_path: Path) -> None:
    write(tmp_path, "t_s,delay_s\n# a comment\n1.0,0.10\n2.0,0.20\n\n4.0,0.10\n")
    m = delay_model_from_spec({"model": "trace", "file": "d.csv"}, W, base_dir=tmp_path)
    assert isinstance(m, TraceDelay)
    expect = {0.0: 0.1, 1.0: 0.1, 1.5: 0.15, 2.0: 0.2, 3.0: 0.15, 4.0: 0.1, 9.0: 0.1}
    for t, d in expect.items():
        assert m.nominal(t) == pytest.approx(d), t
    assert m.nominal_rate(1.5) == pytest.approx(0.1)
    assert m.nominal_rate(3.0) == pytest.approx(-0.05)
    assert m.nominal_rate(0.5) == 0.0 and m.nominal_rate(5.0) == 0.0
    assert m.upper_bound_s() == 0.2 and m.mean_s() == 0.1
    assert m.tdot_true(1.6) == pytest.approx(0.1 / 1.1)
    assert m.tdot_true(3.2) == pytest.approx(-0.05 / 0.95)
    # numeric derivative of T at the receiver agrees
    h = 1e-6
    for tr in (1.6, 3.2, 5.0):
        fd = (m.delay_at_receiver(tr + h) - m.delay_at_receiver(tr - h)) / (2 * h)
        assert fd == pytest.approx(m.tdot_true(tr), abs=1e-6)


def test_trace_relative_to_base_dir_and_absolute(tmp_path: Path) -> None:
    sub = tmp_path / "scen"
    sub.mkdir()
    write(sub, "t_s,delay_s\n0,0.05\n")
    m = delay_model_from_spec({"model": "trace", "file": "d.csv"}, W, base_dir=sub)
    assert m.nominal(3.0) == 0.05
    m2 = delay_model_from_spec({"model": "trace", "file": str(sub / "d.csv")}, W, base_dir=None)
    assert m2.nominal(3.0) == 0.05
    with pytest.raises(ConfigError, match=r'\.file = "d\.csv": no such file'):
        delay_model_from_spec({"model": "trace", "file": "d.csv"}, W, base_dir=tmp_path)


def test_shipped_example_trace() -> None:
    times, delays = load_trace(EXAMPLE_TRACE)
    assert times[0] == 0.0 and len(times) >= 10
    assert all(0.0 <= d <= 0.5 for d in delays)
    m = delay_model_from_spec({"model": "trace", "file": "builtin:example-delay.csv"}, W)
    assert m.max_abs_rate() < 1.0
    assert m.nominal(times[3]) == pytest.approx(delays[3])


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("t,d\n0,0.1\n", 1, "header"),
        ("t_s,delay_s\n0,0.1\n1,x\n", 3, "not a number"),
        ("t_s,delay_s\n0,0.1\n1,0.1,5\n", 3, "2 columns"),
        ("t_s,delay_s\n0,0.1\n1,-0.1\n", 3, ">= 0"),
        ("t_s,delay_s\n0,0.1\n\n2,0.1\n1,0.1\n", 5, "greater than the previous"),
        ("t_s,delay_s\n0,0.1\n1,nan\n", 3, "finite"),
        ("t_s,delay_s\n0,0.1\n0.1,0.3\n", 3, "A4"),
        ("t_s,delay_s\n", 1, "no data rows"),
        ("", 1, "empty"),
    ],
)
def test_trace_file_errors_name_path_and_line(tmp_path: Path, text: str, line: int,
                                              what: str) -> None:
    write(tmp_path, text, "bad.csv")
    with pytest.raises(ConfigError) as err:
        delay_model_from_spec({"model": "trace", "file": "bad.csv"}, W, base_dir=tmp_path)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f'{W}.file = "bad.csv": ')
    assert f"bad.csv:{line}:" in msg
    assert what in msg


def test_trace_file_that_is_a_directory(tmp_path: Path) -> None:
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(ConfigError, match=r"file = \"dir\.csv\": cannot read"):
        delay_model_from_spec({"model": "trace", "file": "dir.csv"}, W, base_dir=tmp_path)


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        ({"model": "gamma"}, r'model = "gamma": unknown model; allowed: constant, uniform'),
        ({"delay_s": 0.1}, r"model: missing; set it to one of: constant, uniform, normal"),
        ({"model": 3}, r"model = 3: must be a string"),
        ({"model": "constant"}, r"delay_s: missing"),
        ({"model": "constant", "delay_s": -0.1}, r"delay_s = -0\.1: must be in \[0, 3600\] \(s\)$"),
        ({"model": "constant", "delay_s": "0.1"}, r'delay_s = "0\.1": must be a number'),
        ({"model": "constant", "delay_s": True}, r"delay_s = true: must be a number"),
        ({"model": "constant", "delay_s": float("inf")}, r"delay_s = inf: must be a finite"),
        ({"model": "constant", "delay_s": 10**400}, r"delay_s = .*: must be a finite"),
        ({"model": "constant", "delay_s": 0.1, "jitter_s": 0.0},
         r"jitter_s = 0\.0: unknown key; allowed: delay_s, model$"),
        ({"model": "uniform", "delay_s": 0.1, "jiter_s": 0.01},
         r"jiter_s = 0\.01: unknown key; allowed: delay_s, jitter_s, model$"),
        ({"model": "uniform", "delay_s": 0.1, "jitter_s": -0.1},
         r"jitter_s = -0\.1: must be in \[0, 3600\]"),
        ({"model": "normal", "mean_s": 0.1, "std_s": -1}, r"std_s = -1: must be in \[0, 3600\]"),
        ({"model": "pareto", "delay_s": 0.1, "shape": 1.0, "scale_s": 0.01},
         r"shape = 1\.0: must be > 1"),
        ({"model": "pareto", "delay_s": 0.1, "shape": 2, "scale_s": 0},
         r"scale_s = 0: must be in \(0, 3600\] \(s\)$"),
        ({"model": "pareto", "delay_s": 0.1, "shape": 2, "scale_s": 0.01, "cap_s": 0.05},
         r"cap_s = 0\.05: must be > 0\.1"),
        ({"model": "sinusoid", "mean_s": 0.05, "amplitude_s": 0.1, "freq_hz": 0.1},
         r"amplitude_s = 0\.1: must be in \[0, 0\.05\]"),
        ({"model": "sinusoid", "mean_s": 0.1, "amplitude_s": 0.05, "freq_hz": -1},
         r"freq_hz = -1: must be in \[0, 1e\+06\] \(Hz\)$"),
        ({"model": "trace"}, r"file: missing"),
        ({"model": "trace", "file": 3}, r"file = 3: must be a string"),
        ({"model": "trace", "file": "builtin:../x.csv"}, r"builtin traces are named"),
        ({"model": "trace", "file": "a\x00b"}, r"file = .*: must be the path"),
    ],
)
def test_spec_errors_name_the_field(spec: dict, pattern: str) -> None:
    with pytest.raises(ConfigError) as err:
        delay_model_from_spec(spec, W)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(W + "."), msg
    assert re.search(pattern, msg), msg


def test_spec_must_be_a_table() -> None:
    with pytest.raises(ConfigError, match=rf"^{W} = 0\.1: must be a table"):
        delay_model_from_spec(0.1, W)  # type: ignore[arg-type]


def test_direct_construction_validates_too() -> None:
    with pytest.raises(ConfigError,
                       match=r"^UniformDelay\.jitter_s = -1\.0: must be in \[0, 3600\]"):
        UniformDelay(0.1, -1.0)
    with pytest.raises(ConfigError, match=r"^x\.delay_s = -1\.0"):
        ConstantDelay(-1.0, where="x")


def test_models_are_stateless_and_deterministic() -> None:
    m = delay_model_from_spec(SPECS[9], W)
    a = draws(m, seed=7, t_max=10.0)
    b = draws(m, seed=7, t_max=10.0)
    c = draws(m, seed=8, t_max=10.0)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
