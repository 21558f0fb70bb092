"""Loss models: rates, Gilbert–Elliott bursts, spec parsing.

Tolerances (all seeded): Bernoulli rate over 100 000 packets within ±0.005 (≈ 5 binomial
standard errors at p = 0.1). Gilbert–Elliott over 200 000 packets: stationary loss rate within
±0.006 absolute (≈ 5 standard errors once the chain's correlation is accounted for) and mean
burst length within 10 % relative.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from netem.loss import (
    BernoulliLoss,
    GilbertElliottLoss,
    LossModel,
    NoLoss,
    loss_model_from_spec,
)
from teleopnet.errors import ConfigError

W = "channel.remote_to_local.loss"


def run(model: LossModel, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([model.lost(rng) for _ in range(n)], dtype=bool)


def bursts(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive losses."""
    x = np.concatenate([[0], lost.astype(np.int8), [0]])
    d = np.diff(x)
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


def test_none() -> None:
    m = loss_model_from_spec({"model": "none"}, W)
    assert isinstance(m, NoLoss)
    assert not run(m, 1000).any()
    assert m.mean_loss_rate() == 0.0 and m.mean_burst_length() == 0.0


def test_bernoulli_rate() -> None:
    m = loss_model_from_spec({"model": "bernoulli", "p": 0.1}, W)
    assert isinstance(m, BernoulliLoss)
    lost = run(m, 100_000)
    assert lost.mean() == pytest.approx(0.1, abs=0.005)
    assert m.mean_loss_rate() == 0.1
    assert m.mean_burst_length() == pytest.approx(1 / 0.9)
    assert bursts(lost).mean() == pytest.approx(1 / 0.9, rel=0.03)


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_bernoulli_extremes(p: float) -> None:
    assert np.all(run(BernoulliLoss(p), 1000) == bool(p))


def test_gilbert_elliott_classic() -> None:
    m = loss_model_from_spec({"model": "gilbert-elliott", "p_gb": 0.02, "p_bg": 0.25}, W)
    assert isinstance(m, GilbertElliottLoss)
    pi_b = 0.02 / 0.27
    assert m.mean_loss_rate() == pytest.approx(pi_b)
    assert m.mean_burst_length() == pytest.approx(4.0)
    lost = run(m, 200_000)
    assert lost.mean() == pytest.approx(pi_b, abs=0.006)
    assert bursts(lost).mean() == pytest.approx(4.0, rel=0.10)


def test_gilbert_elliott_rate_form() -> None:
    m = loss_model_from_spec({"model": "gilbert-elliott", "rate": 0.05, "mean_burst": 4}, W)
    assert isinstance(m, GilbertElliottLoss)
    assert (m.loss_good, m.loss_bad) == (0.0, 1.0)
    assert m.p_bg == pytest.approx(0.25)
    assert m.p_gb == pytest.approx(0.05 * 0.25 / 0.95)
    assert m.mean_loss_rate() == pytest.approx(0.05)
    assert m.mean_burst_length() == pytest.approx(4.0)
    lost = run(m, 200_000, seed=5)
    assert lost.mean() == pytest.approx(0.05, abs=0.006)
    assert bursts(lost).mean() == pytest.approx(4.0, rel=0.10)


def test_gilbert_elliott_partial_losses() -> None:
    m = GilbertElliottLoss(0.05, 0.2, loss_good=0.01, loss_bad=0.6)
    pi_b = 0.05 / 0.25
    assert m.mean_loss_rate() == pytest.approx(pi_b * 0.6 + (1 - pi_b) * 0.01)
    lost = run(m, 200_000, seed=2)
    assert lost.mean() == pytest.approx(m.mean_loss_rate(), abs=0.006)
    assert bursts(lost).mean() == pytest.approx(m.mean_burst_length(), rel=0.10)


def test_gilbert_elliott_state_and_clone() -> None:
    m = GilbertElliottLoss.from_rate(0.2, 10.0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        m.lost(rng)
    twin = m.clone()
    assert twin is not m and twin == m and twin.bad is False
    a = run(twin, 5000, seed=9)
    b = run(m.clone(), 5000, seed=9)
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        ({"model": "random"}, r'model = "random": unknown model; allowed: none, bernoulli'),
        ({}, r"model: missing"),
        ({"model": "none", "p": 0.1}, r"p = 0\.1: unknown key; allowed: model$"),
        ({"model": "bernoulli"}, r"p: missing"),
        ({"model": "bernoulli", "p": 1.5}, r"p = 1\.5: must be in \[0, 1\]"),
        ({"model": "bernoulli", "p": -0.1}, r"p = -0\.1: must be in \[0, 1\]"),
        ({"model": "bernoulli", "p": "0.1"}, r'p = "0\.1": must be a number'),
        ({"model": "bernoulli", "q": 0.1}, r"q = 0\.1: unknown key; allowed: model, p$"),
        ({"model": "gilbert-elliott", "p_gb": 0.1}, r"p_bg: missing"),
        ({"model": "gilbert-elliott", "p_gb": 0.1, "p_bg": 0}, r"p_bg = 0: must be in \(0, 1\]"),
        ({"model": "gilbert-elliott", "p_gb": 0.1, "p_bg": 0.5, "loss_bad": 2},
         r"loss_bad = 2: must be in \[0, 1\]"),
        ({"model": "gilbert-elliott", "rate": 0.1}, r"mean_burst: missing"),
        ({"model": "gilbert-elliott", "rate": 1.0, "mean_burst": 3},
         r"rate = 1\.0: must be in \[0, 1\)"),
        ({"model": "gilbert-elliott", "rate": 0.1, "mean_burst": 0.5},
         r"mean_burst = 0\.5: must be >= 1"),
        ({"model": "gilbert-elliott", "rate": 0.9, "mean_burst": 1},
         r"rate = 0\.9: with mean_burst = 1 it needs p_gb = 9 > 1"),
        ({"model": "gilbert-elliott", "rate": 0.1, "mean_burst": 3, "p_gb": 0.1},
         r"p_gb = 0\.1: not a key of the rate/mean_burst form"),
    ],
)
def test_spec_errors_name_the_field(spec: dict, pattern: str) -> None:
    with pytest.raises(ConfigError) as err:
        loss_model_from_spec(spec, W)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(W + "."), msg
    assert re.search(pattern, msg), msg


def test_spec_must_be_a_table() -> None:
    with pytest.raises(ConfigError, match="must be a table"):
        loss_model_from_spec(["bernoulli"], W)  # type: ignore[arg-type]
