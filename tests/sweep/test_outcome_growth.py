"""The outcome classifier against cases with a known answer: the 1-DOF difference mode of P+d,
``m ẍ + B ẋ + K x + K x(t − T) = 0`` (derivation in ``teleopnet.sweep.difference_mode``).

For a grid of (m, B, K, T) the rightmost characteristic root is computed (Padé + Newton on the
exact quasi-polynomial), the DDE is simulated (RK4 with a delay buffer), and its |ẋ| and |x|
series go to the classifier: where the root's real part is clearly away from 0 (more than
:data:`MARGIN`), a growing root must give ``diverged`` and a decaying one ``converged`` or
``decaying`` — including the slowly growing cases (18–45 %/s) that the former rule (last 1-s peak
> 1.5 × the one before) called bounded.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from teleopnet.sweep.difference_mode import char, critical_damping, rightmost_root, roots, simulate
from teleopnet.sweep.outcome import (
    MIN_PERIODS,
    RATE_TOL,
    WINDOW_MIN_S,
    assess,
    classify,
    envelope_rate,
)

K = 10.0
H = 2e-3  # s, the DDE's step (every delay below is a multiple)
DURATION = 48.0  # s: ≥ MIN_PERIODS periods of the slowest case (m = 16.6: 5.8 s)
#: 1/s: the cases whose rightmost root is nearer 0 than this are not asserted (none here)
MARGIN = 2 * RATE_TOL


def _b_for_rate(m: float, T: float, rate: float) -> float:
    """The damping that puts the rightmost root's real part at ``rate`` (> 0)."""
    lo, hi = 0.0, critical_damping(m, K, T)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rightmost_root(m, mid, K, T).real > rate else (lo, mid)
    return 0.5 * (lo + hi)


def _cases() -> list[tuple[float, float, float, float]]:
    out = [(m, f * critical_damping(m, K, T), K, T)
           for m in (0.3, 1.0, 4.0) for T in (0.05, 0.1, 0.2, 0.3) for f in (0.6, 1.4)]
    # growing by 18–45 % per second (the audit's runs that the old rule called bounded)
    for m, T, per_s in [(0.3, 0.05, 1.43), (0.31, 0.2, 1.18), (1.0, 0.3, 1.45), (1.0, 0.2, 1.3),
                        (0.3, 0.3, 1.18)]:
        out.append((m, _b_for_rate(m, T, math.log(per_s)), K, T))
    # a heavy arm (sample6's largest eigen-inertia), T = 0.2: B = 1.0 grows 3 %/s, B = 3.5
    # decays 4.5 %/s (the audit's B = 1.5, inside the printed condition 4B² = 9 > 2T²K² = 8 and
    # unstable, grows only 1.4 %/s in 1-DOF: nearer 0 than MARGIN)
    out += [(16.6, 1.0, K, 0.2), (16.6, 3.5, K, 0.2)]
    return out


CASES = _cases()


@pytest.fixture(scope="module")
def runs() -> list[dict[str, Any]]:
    m, B, KK, T = (np.array(c) for c in zip(*CASES, strict=True))
    _, x, v = simulate(m, B, KK, T, DURATION, h=H)
    out = []
    for i, (mi, bi, ki, ti) in enumerate(CASES):
        root = rightmost_root(mi, bi, ki, ti)
        zero = np.zeros((len(x), 1))
        a = assess(v[:, i:i + 1], zero, x[:, i:i + 1], zero, H,
                   min_window_s=max(WINDOW_MIN_S, 2 * ti))
        out.append({"case": (mi, bi, ki, ti), "root": root, "a": a,
                    "outcome": classify({"diverged": None, "channel_energy_min": None}, a)})
    return out


def test_the_grid_is_what_the_brief_asks() -> None:
    re = [rightmost_root(*c).real for c in CASES]
    assert len(CASES) >= 20 and all(abs(r) > MARGIN for r in re)
    slow = [r for r in re if math.log(1.18) - 1e-3 <= r <= math.log(1.45) + 1e-3]
    assert len(slow) >= 5 and sum(r < 0 for r in re) >= 10


def test_roots_are_roots_and_the_boundary_is_where_they_cross() -> None:
    for m, T in [(0.3, 0.05), (1.0, 0.2), (16.6, 0.2), (5.0, 0.5)]:
        Bc = critical_damping(m, K, T)
        assert 0 < Bc < K * T  # B* → K·T from below as m grows
        for f, sign in ((0.95, 1), (1.05, -1)):
            s = rightmost_root(m, f * Bc, K, T)
            assert abs(char(s, m, f * Bc, K, T)) < 1e-8 and sign * s.real > 0, (m, T, f, s)
        assert abs(rightmost_root(m, Bc, K, T).real) < 1e-9
    assert critical_damping(16.6, K, 0.2) > 1.95  # the heavy arm's boundary is near K·T = 2
    # T = 0: m s² + B s + 2K, the damped oscillator
    assert abs(roots(1.0, 2.0, K, 0.0)[0] - complex(-1.0, math.sqrt(19.0))) < 1e-12


@pytest.mark.parametrize("i", range(len(CASES)))
def test_verdict_matches_the_rightmost_root(runs: list[dict[str, Any]], i: int) -> None:
    r = runs[i]
    re = r["root"].real
    label = r["outcome"].label
    assert not r["a"].short, r  # 48 s hold ≥ 8 windows of every case here
    if re > 0:
        assert label == "diverged", (r["case"], r["root"], r["a"])
    else:
        assert label in ("converged", "decaying"), (r["case"], r["root"], r["a"])


def test_fitted_rate_is_the_real_part(runs: list[dict[str, Any]]) -> None:
    """Where the envelope stays above the floor for the whole run, its fitted rate is the
    rightmost root's real part (to 2 %, or 0.005/s)."""
    for r in runs:
        g = r["a"].speed
        if g.windows >= MIN_PERIODS and math.isfinite(g.rate_per_s):
            re = r["root"].real
            assert abs(g.rate_per_s - re) < max(0.02 * abs(re), 5e-3), (r["case"], re, g)


def test_a_short_run_is_flagged_and_a_steady_one_marginal() -> None:
    t = np.arange(0, 6.0, 1e-3)
    slow = 0.5 * np.sin(2 * math.pi * 0.7 * t)[:, None]  # 1.4-s period, steady amplitude
    zero = np.zeros_like(slow)
    a = assess(slow, zero, zero, zero, 1e-3)
    assert a.short and 1.3 < a.period_s < 1.5 and classify({}, a).label == "marginal"
    t = np.arange(0, 20.0, 1e-3)
    steady = 0.5 * np.sin(2 * math.pi * 0.7 * t)[:, None]
    a = assess(steady, np.zeros_like(steady), np.zeros_like(steady), np.zeros_like(steady), 1e-3)
    assert not a.short and a.speed.verdict == "marginal" and classify({}, a).stable is None


def test_a_growing_envelope_is_diverged_whatever_its_size() -> None:
    t = np.arange(0, 20.0, 1e-3)
    tiny = (1e-6 * np.exp(0.1 * t) * np.sin(2 * math.pi * t))[:, None]  # 10 %/s, ≤ 7 µrad/s
    z = np.zeros_like(tiny)
    a = assess(tiny, z, z, z, 1e-3)
    assert a.speed.verdict == "growing" and a.speed.last_peak < 1e-5
    assert classify({}, a).label == "diverged"
    # the error alone growing (a drift between the arms) is diverging too
    drift = (0.01 * np.exp(0.2 * t))[:, None]
    a = assess(np.full_like(drift, 1e-3), z, drift, z, 1e-3)
    assert a.error.verdict == "growing" and classify({}, a).label == "diverged"
    assert envelope_rate(np.zeros(100), 1e-3, 0.01).verdict == "rest"
