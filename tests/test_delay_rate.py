"""Tests of ``teleopnet.delay_rate``: Ṫ̂ and γ from the peer's timestamps (Remark 4, eqs. 24-25).

The packet streams are generated here with numpy: the peer sends at 1 kHz, each packet carries
its send time; the channel delays it by ``d(t_s) + U(−1 ms, 1 ms)`` (delay drawn by *send* time),
drops it per a Gilbert–Elliott chain (5 % loss, mean burst 3.5 packets), and the receiver gets the
packets in arrival order. The estimator is read once per 1 ms receiver tick, after the packets that
arrived by then, and scored after a 1 s warm-up against the true rate *at the receiver*:
for ``t_r = t_s + d(t_s)``, ``Ṫ(t_r) = d′(t_s) / (1 + d′(t_s))`` (READING-NOTES, "Delay-rate").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.config import decode
from teleopnet.delay_rate import DelayRateConfig, DelayRateEstimator
from teleopnet.errors import ConfigError

DT = 1e-3  # send period and receiver tick (s)
WARMUP_S = 1.0
RMS_REQUIRED = 0.02
RMS_AIM = 0.012

D0, DA, DF = 0.1, 0.05, 0.5  # the reference profile: d(t_s) = D0 + DA sin(2π DF t_s)


def d_sin(ts: np.ndarray) -> np.ndarray:
    return D0 + DA * np.sin(2 * np.pi * DF * ts)


def d_sin_rate(ts: np.ndarray) -> np.ndarray:
    return DA * 2 * np.pi * DF * np.cos(2 * np.pi * DF * ts)


def true_tdot_sin(t_r: np.ndarray) -> np.ndarray:
    """Ṫ at receiver time t_r for the sinusoidal profile: solve t_s + d(t_s) = t_r (Newton)."""
    ts = t_r - D0
    for _ in range(30):
        ts = ts - (ts + d_sin(ts) - t_r) / (1.0 + d_sin_rate(ts))
    dp = d_sin_rate(ts)
    return dp / (1.0 + dp)


def gilbert_elliott_keep(
    rng: np.random.Generator, n: int, loss: float = 0.05, burst: float = 3.5
) -> np.ndarray:
    """Which of n packets survive a Gilbert chain (bad state: lost) with the given mean loss and
    mean burst length."""
    p_bg = 1.0 / burst
    p_gb = loss * p_bg / (1.0 - loss)
    u = rng.random(n)
    keep = np.empty(n, dtype=bool)
    bad = False
    for i, ui in enumerate(u.tolist()):
        bad = (ui >= p_bg) if bad else (ui < p_gb)
        keep[i] = not bad
    return keep


@dataclass
class Stream:
    t_recv: np.ndarray  # arrival time, receiver clock, in arrival order
    t_send: np.ndarray  # the timestamp the packet carries (sender clock, may be offset)


def make_stream(
    seed: int,
    duration_s: float = 10.0,
    *,
    delay=d_sin,
    jitter_s: float = 1e-3,
    loss: float = 0.05,
    reorder: bool = False,
    dup: float = 0.0,
    late: float = 0.0,
    send_offset_s: float = 0.0,
) -> Stream:
    """The receiver's view of a 1 kHz stream.

    ``reorder=False``: a FIFO channel (a packet never overtakes an earlier one; it waits behind
    it). ``reorder=True``: each packet arrives at its own time, so jitter ≥ the send period
    reorders; ``late`` is the fraction of packets held an extra U(0, 10 ms) (deep reordering);
    ``dup`` the fraction duplicated (the copy arrives U(0, 2 ms) later).
    """
    rng = np.random.default_rng(seed)
    n = round(duration_s / DT)
    ts = np.arange(n) * DT
    tr = ts + delay(ts) + rng.uniform(-jitter_s, jitter_s, n)
    if late > 0:
        tr = tr + np.where(rng.random(n) < late, rng.uniform(0.0, 0.01, n), 0.0)
    keep = gilbert_elliott_keep(rng, n, loss) if loss > 0 else np.ones(n, dtype=bool)
    ts, tr = ts[keep], tr[keep]
    if dup > 0:
        m = rng.random(ts.size) < dup
        ts = np.concatenate([ts, ts[m]])
        tr = np.concatenate([tr, tr[m] + rng.uniform(0.0, 2e-3, int(m.sum()))])
    if reorder:
        order = np.argsort(tr, kind="stable")
        ts, tr = ts[order], tr[order]
    else:
        order = np.argsort(ts, kind="stable")
        ts, tr = ts[order], np.maximum.accumulate(tr[order])
    return Stream(t_recv=tr, t_send=ts + send_offset_s)


@dataclass
class Run:
    ticks: np.ndarray
    tdot: np.ndarray
    gamma: np.ndarray
    newest_send: np.ndarray  # nan before the first packet
    newest_recv: np.ndarray


def run_ticks(est: DelayRateEstimator, s: Stream, duration_s: float, t_send_of=None) -> Run:
    """Feed the stream in arrival order and read the estimator at every receiver tick."""
    ticks = np.arange(1, round(duration_s / DT) + 1) * DT
    tr = s.t_recv.tolist()
    tx = (s.t_send if t_send_of is None else t_send_of).tolist()
    n = len(tr)
    out = np.empty((4, ticks.size))
    j = 0
    for k, t in enumerate(ticks.tolist()):
        while j < n and tr[j] <= t:
            est.update(tr[j], tx[j])
            j += 1
        ns = est.newest_send_s()
        nr = est.newest_recv_s()
        out[0, k] = est.tdot()
        out[1, k] = est.gamma(t)
        out[2, k] = math.nan if ns is None else ns
        out[3, k] = math.nan if nr is None else nr
    return Run(ticks, out[0], out[1], out[2], out[3])


def rms_error(r: Run, truth: np.ndarray, t_from: float = WARMUP_S) -> float:
    m = r.ticks >= t_from
    return float(np.sqrt(np.mean((r.tdot[m] - truth[m]) ** 2)))


# ------------------------------------------------------------------------------------ config


def test_defaults_match_the_api() -> None:
    c = DelayRateConfig()
    assert (c.window_s, c.tdot_max, c.gamma_margin, c.stale_s) == (0.2, 0.9, 0.0, 0.05)
    assert c.gamma_max == 1.0 and c.gamma_min == 0.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("window_s", 0.0),
        ("window_s", -1.0),
        ("window_s", math.nan),
        ("window_s", "0.2"),
        ("tdot_max", 1.0),
        ("tdot_max", 0.0),
        ("gamma_margin", -0.1),
        ("gamma_margin", 1.0),
        ("stale_s", 0.0),
        ("stale_ramp_s", -1.0),
        ("gamma_min", -0.1),
        ("gamma_max", 0.0),
        ("min_span_frac", 1.5),
        ("min_points", 2),
        ("min_points", 10.0),
        ("min_points", True),
        ("quad_span_frac", 0.0),
        ("restart_jump_s", 0.0),
        ("restart_confirm", 0),
    ],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError) as ei:
        decode(DelayRateConfig, {field: value}, "site.delay_rate")
    msg = str(ei.value)
    assert msg.startswith(f"site.delay_rate.{field} = ") and "\n" not in msg


def test_gamma_min_above_gamma_max_rejected() -> None:
    with pytest.raises(ConfigError, match=r"^d\.gamma_max = 0\.5: must be >= gamma_min = 0\.9$"):
        decode(DelayRateConfig, {"gamma_min": 0.9, "gamma_max": 0.5}, "d")
    assert decode(DelayRateConfig, {"gamma_min": 0.5, "gamma_max": 0.5}, "d").gamma_max == 0.5


# ----------------------------------------------------------------------------- basic rules


def test_a_packet_exactly_restart_jump_s_behind_is_out_of_order() -> None:
    """The boundary of the timestamp rules: ``newest − restart_jump_s ≤ t_send_s < newest`` is
    reordered (ignored), one further behind starts a restart candidate."""
    e = DelayRateEstimator(DelayRateConfig(restart_confirm=1))
    e.update(0.0, 10.0)
    e.update(0.001, 9.0)  # exactly 1.0 s (restart_jump_s) behind
    assert (e.n_out_of_order, e.n_restarts, e.newest_send_s()) == (1, 0, 10.0)
    e.update(0.002, 8.5)  # further: a candidate, confirmed at once
    assert (e.n_restarts, e.newest_send_s()) == (1, 8.5)
    e.update(0.003, 8.5)
    assert e.n_duplicates == 1


def test_empty_estimator() -> None:
    e = DelayRateEstimator()
    assert e.tdot() == 0.0
    # before any fit the receiver assumes the delay may grow at warmup_tdot: γ² = 1 − warmup_tdot
    g0 = math.sqrt(1.0 - DelayRateConfig().warmup_tdot)
    assert e.gamma() == pytest.approx(g0)
    assert e.gamma(t_now_s=123.0) == pytest.approx(g0)  # nothing is held yet: nothing stale
    assert DelayRateEstimator(DelayRateConfig(warmup_tdot=0.0)).gamma() == 1.0
    assert e.newest_send_s() is None and e.newest_recv_s() is None


def test_duplicates_and_old_packets_do_not_move_the_estimate() -> None:
    s = make_stream(3, 2.0)
    e = DelayRateEstimator()
    for a, b in zip(s.t_recv.tolist(), s.t_send.tolist(), strict=True):
        e.update(a, b)
    td, g, ns, n = e.tdot(), e.gamma(), e.newest_send_s(), e.n_points
    assert ns is not None
    t_last = float(s.t_recv[-1])
    e.update(t_last + 1e-4, ns)  # duplicate of the newest
    e.update(t_last + 2e-4, ns - 0.003)  # reordered
    e.update(t_last + 3e-4, ns - 0.5)  # very late, still within restart_jump_s
    assert (e.tdot(), e.gamma(), e.newest_send_s(), e.n_points) == (td, g, ns, n)
    assert e.n_duplicates >= 1 and e.n_out_of_order >= 2 and e.n_restarts == 0


def test_non_finite_timestamps_are_rejected() -> None:
    e = DelayRateEstimator()
    e.update(0.0, 0.0)
    e.update(math.nan, 0.001)
    e.update(0.001, math.inf)
    e.update(0.001, 1e300)
    assert e.n_rejected == 3 and e.newest_send_s() == 0.0


def test_reset_forgets_everything() -> None:
    s = make_stream(4, 1.0)
    e = DelayRateEstimator()
    for a, b in zip(s.t_recv.tolist(), s.t_send.tolist(), strict=True):
        e.update(a, b)
    assert e.tdot() != 0.0
    e.reset()
    assert e.tdot() == 0.0 and e.newest_send_s() is None and e.n_points == 0
    assert e.n_accepted == 0


# ---------------------------------------------------------------------------- accuracy


def test_constant_delay_gives_small_tdot_and_unit_gamma() -> None:
    """Constant 0.1 s with ±1 ms jitter, 5 % bursty loss, reordering, 1 % duplicates.

    Bound stated: |Ṫ̂| ≤ 0.02 at every tick after 0.5 s (measured ≈ 0.011 max, 0.0036 RMS), so
    γ ≥ √0.98 ≈ 0.99, and γ ≤ 1 (gamma_max)."""
    for seed in (0, 1):
        s = make_stream(seed, 4.0, delay=lambda ts: np.full_like(ts, 0.1), reorder=True, dup=0.01)
        r = run_ticks(DelayRateEstimator(), s, 4.0)
        m = r.ticks >= 0.5
        print(f"constant delay seed {seed}: max|Ṫ̂|={np.abs(r.tdot[m]).max():.4f} "
              f"rms={np.sqrt(np.mean(r.tdot[m] ** 2)):.4f} min γ={r.gamma[m].min():.4f}")
        assert np.abs(r.tdot[m]).max() <= 0.02
        assert r.gamma[m].min() >= math.sqrt(0.98)
        assert r.gamma.max() <= 1.0


def _sin_rms(**kw: object) -> tuple[float, Run]:
    s = make_stream(**kw)  # type: ignore[arg-type]
    r = run_ticks(DelayRateEstimator(), s, 10.0)
    return rms_error(r, true_tdot_sin(r.ticks)), r


def test_sinusoidal_profile_jitter_and_bursty_loss() -> None:
    """The requirement: RMS ≤ 0.02 (aim 0.012) after 1 s. Measured ≈ 0.0063 (a plain 0.1 s line
    fit gives ≈ 0.021); the peak error (≈ 0.02) sits at the sharp minimum of Ṫ ≈ −0.19, where
    the quadratic's curvature bias makes Ṫ̂ less negative, i.e. γ smaller: the safe side."""
    rms, r = _sin_rms(seed=11, duration_s=10.0)
    print(f"sinusoid, FIFO, ±1 ms jitter, 5 % GE loss: RMS error {rms:.4f}")
    assert rms <= RMS_REQUIRED
    assert rms <= RMS_AIM
    m = r.ticks >= WARMUP_S
    assert np.abs(r.tdot[m] - true_tdot_sin(r.ticks[m])).max() <= 0.04


def test_sinusoidal_profile_with_reordering_and_duplicates() -> None:
    rms, _ = _sin_rms(seed=12, duration_s=10.0, reorder=True, dup=0.01, late=0.01)
    print(f"sinusoid, reordering (+1 % late by ≤10 ms), 1 % duplicates: RMS error {rms:.4f}")
    assert rms <= RMS_REQUIRED
    assert rms <= RMS_AIM


def test_clock_offset_changes_nothing() -> None:
    """The sender's clock 12345.678 s ahead, the receiver's clock 5e4 s in: the same numbers
    to within floating-point noise (the fit runs on re-centred differences)."""
    base, _ = _sin_rms(seed=13, duration_s=10.0)
    s = make_stream(13, 10.0, send_offset_s=12345.678)
    rx_off = 5e4
    s_off = Stream(t_recv=s.t_recv + rx_off, t_send=s.t_send)
    e = DelayRateEstimator()
    r = run_ticks(e, Stream(s_off.t_recv - rx_off, s_off.t_send), 10.0)
    rms_send_off = rms_error(r, true_tdot_sin(r.ticks))
    # Both clocks offset: drive the estimator directly with receiver-clock ticks shifted.
    e2 = DelayRateEstimator()
    tr, tx = s_off.t_recv.tolist(), s_off.t_send.tolist()
    ticks = np.arange(1, 10001) * DT
    est = np.empty(ticks.size)
    j = 0
    for k, t in enumerate((ticks + rx_off).tolist()):
        while j < len(tr) and tr[j] <= t:
            e2.update(tr[j], tx[j])
            j += 1
        est[k] = e2.tdot()
    m = ticks >= WARMUP_S
    rms_both = float(np.sqrt(np.mean((est[m] - true_tdot_sin(ticks[m])) ** 2)))
    print(f"clock offsets: none {base:.6f}, sender +12345.678 s {rms_send_off:.6f}, "
          f"both {rms_both:.6f}")
    assert rms_send_off <= RMS_REQUIRED and rms_both <= RMS_REQUIRED
    assert abs(rms_send_off - base) < 1e-5
    assert abs(rms_both - base) < 1e-4
    assert e.n_restarts == 0 and e2.n_restarts == 0


# ------------------------------------------------------------------------------- energy


def _wave_energy(cfg: DelayRateConfig, seed: int) -> tuple[float, float]:
    """A constant unit wave sent at 1 kHz over the sinusoidal profile.

    Output: Σ over receiver ticks of γ̂²·|s|²·dt. Input: the energy of the samples the receiver
    consumed over the same ticks, ``σ(t_end) − σ(t_start)`` (σ = newest sender time; each 1 ms
    sample carries |s|²·1 ms). Returns (output/input, the lowest channel storage in − out seen at a
    tick where a fresh packet had just arrived, in units of |s|²·s)."""
    s = make_stream(seed, 10.0)
    r = run_ticks(DelayRateEstimator(cfg), s, 10.0)
    m = r.ticks >= WARMUP_S
    out = np.cumsum(r.gamma[m] ** 2) * DT
    inp = r.newest_send[m] - r.newest_send[m][0]
    fresh = (r.ticks[m] - r.newest_recv[m]) <= 2 * DT  # holds are paid back when packets resume
    return float(out[-1] / inp[-1]), float(np.min((inp - out)[fresh]))


def test_energy_default_config_creates_none() -> None:
    """Default (γ ≤ 1): output/input ≤ 1 + 0.002 (measured ≈ 0.946: the shrinking-delay phases
    are dissipated), and the running storage never drops below −3 ms·|s|² (σ's own ±1 ms jitter)."""
    ratio, worst = _wave_energy(DelayRateConfig(), seed=21)
    print(f"energy, default: out/in = {ratio:.4f}, min storage = {worst:+.5f} |s|²·s")
    assert ratio <= 1.002
    assert worst >= -0.003


def test_energy_unclipped_is_balanced_on_average() -> None:
    """With gamma_max = 1.5 (γ > 1 allowed when confident) the estimator itself is unbiased on
    average: |out/in − 1| ≤ 0.005 (measured ≈ 1e-3); storage ≥ −0.015 |s|²·s (≈ the integral of the
    curvature bias over a half period). A margin of 0.01 makes it strictly dissipative."""
    ratio, worst = _wave_energy(DelayRateConfig(gamma_max=1.5), seed=22)
    print(f"energy, gamma_max=1.5: out/in = {ratio:.4f}, min storage = {worst:+.5f}")
    assert abs(ratio - 1.0) <= 0.005
    assert worst >= -0.015
    ratio_m, _ = _wave_energy(DelayRateConfig(gamma_max=1.5, gamma_margin=0.01), seed=22)
    print(f"energy, gamma_max=1.5, margin 0.01: out/in = {ratio_m:.4f}")
    assert ratio_m <= 1.0 - 0.005


@st.composite
def _streams(draw: st.DrawFn) -> tuple[DelayRateConfig, list[tuple[float, float, float]]]:
    cfg = DelayRateConfig(
        window_s=draw(st.sampled_from([0.01, 0.05, 0.2, 1.0])),
        gamma_margin=draw(st.sampled_from([0.0, 0.05])),
        gamma_min=draw(st.sampled_from([0.0, 0.1])),
        gamma_max=draw(st.sampled_from([1.0, 1.2])),
        min_span_frac=0.0,
        min_points=draw(st.sampled_from([3, 10])),
        restart_confirm=draw(st.sampled_from([1, 3])),
    )
    t_r = draw(st.floats(-1e6, 1e6))
    t_s = draw(st.floats(-1e6, 1e6))
    steps = []
    for _ in range(draw(st.integers(1, 300))):
        kind = draw(st.integers(0, 19))
        if kind == 0:  # restart / wild timestamp
            dr, ds = draw(st.floats(0, 10)), draw(st.floats(-1e5, 1e5))
        elif kind == 1:  # same receive instant
            dr, ds = 0.0, draw(st.floats(-0.01, 0.01))
        elif kind == 2:  # gap
            dr = draw(st.floats(0.0, 2.0))
            ds = dr + draw(st.floats(-0.5, 0.5))
        else:  # monotone-ish 1 kHz with jitter
            dr = draw(st.floats(0.0, 0.003))
            ds = 1e-3 + draw(st.floats(-2e-3, 2e-3))
        t_r += dr
        t_s += ds
        steps.append((t_r, t_s, draw(st.floats(0.0, 0.2))))
    return cfg, steps


@settings(max_examples=150, deadline=None)
@given(_streams())
def test_property_never_nan_and_gamma_bounded(
    case: tuple[DelayRateConfig, list[tuple[float, float, float]]],
) -> None:
    cfg, steps = case
    e = DelayRateEstimator(cfg)
    for t_r, t_s, lag in steps:
        e.update(t_r, t_s)
        td = e.tdot()
        assert math.isfinite(td) and abs(td) <= cfg.tdot_max
        for g in (e.gamma(), e.gamma(t_r + lag)):
            assert math.isfinite(g)
            assert cfg.gamma_min - 1e-12 <= g <= cfg.gamma_max + 1e-12
        if not e.confident:
            assert e.gamma() <= 1.0


# ------------------------------------------------------------------ gaps, staleness, restart


def test_stale_hold_ramps_gamma_down() -> None:
    """No packet for stale_s: γ² ramps linearly to gamma_min² over stale_ramp_s; Ṫ̂ is held."""
    cfg = DelayRateConfig(stale_s=0.05, stale_ramp_s=0.05)
    s = make_stream(5, 2.0)
    e = DelayRateEstimator(cfg)
    for a, b in zip(s.t_recv.tolist(), s.t_send.tolist(), strict=True):
        e.update(a, b)
    t_last = e.newest_recv_s()
    assert t_last is not None
    g_fit, td = e.gamma(), e.tdot()
    assert e.gamma(t_last + 0.049) == g_fit
    assert e.gamma(t_last + 0.075) == pytest.approx(math.sqrt(0.5 * g_fit**2), rel=1e-9)
    assert e.gamma(t_last + 0.1) == 0.0 and e.gamma(t_last + 10.0) == 0.0
    assert e.tdot() == td
    e.update(t_last + 0.2, float(s.t_send[-1]) + 0.2)  # a packet resumes the stream
    # one point in the window: warm-up again, γ back up to the warm-up cap √(1 − warmup_tdot)
    assert e.gamma(t_last + 0.2) == pytest.approx(math.sqrt(1.0 - cfg.warmup_tdot))


def test_long_loss_burst_no_blow_up() -> None:
    """A 0.5 s outage (all packets sent in [4, 4.5) s lost) on the sinusoidal profile: the estimate
    never leaves |Ṫ̂| ≤ 0.25 (|Ṫ| ≤ 0.19), and within one window after the stream resumes the
    error is back under 0.03."""
    s = make_stream(6, 8.0)
    t_s = s.t_send
    out = (t_s >= 4.0) & (t_s < 4.5)
    s = Stream(s.t_recv[~out], t_s[~out])
    r = run_ticks(DelayRateEstimator(), s, 8.0)
    truth = true_tdot_sin(r.ticks)
    assert np.all(np.isfinite(r.tdot)) and np.abs(r.tdot).max() <= 0.25
    t_resume = float(s.t_recv[np.searchsorted(s.t_send, 4.5)])
    after = r.ticks >= t_resume + DelayRateConfig().window_s
    err = np.abs(r.tdot - truth)
    print(f"0.5 s outage: resume at {t_resume:.3f} s, max err one window later "
          f"{err[after].max():.4f}, RMS {np.sqrt(np.mean(err[after] ** 2)):.4f}")
    assert err[after].max() <= 0.03
    hold = (r.ticks > t_resume - 0.4) & (r.ticks < t_resume)
    assert np.all(r.gamma[hold] == 0.0)  # stale during the outage


@pytest.mark.parametrize("t_restart", [3.0, 3.5])
def test_restart_backwards_resets_and_relearns(t_restart: float) -> None:
    """The peer restarts: packets sent from t_restart on carry t_send − t_restart (back to 0).

    The estimator resets after restart_confirm packets of the new timeline and relearns: within
    window_s·1 (k = 1) of the reset, error ≤ 0.03 at every tick and RMS ≤ 0.012 after that."""
    cfg = DelayRateConfig()
    s = make_stream(7, 7.0, reorder=True)
    carried = np.where(s.t_send >= t_restart, s.t_send - t_restart, s.t_send)
    e = DelayRateEstimator(cfg)
    r = run_ticks(e, s, 7.0, t_send_of=carried)
    assert e.n_restarts == 1
    reset_at = float(r.ticks[np.argmax((r.ticks > t_restart) & (r.newest_send < 1.0))])
    assert t_restart + D0 - DA - 0.01 < reset_at < t_restart + D0 + DA + 0.01
    truth = true_tdot_sin(r.ticks)
    err = np.abs(r.tdot - truth)
    after = r.ticks >= reset_at + cfg.window_s
    rms = float(np.sqrt(np.mean(err[after] ** 2)))
    print(f"restart at send {t_restart}: reset at {reset_at:.3f} s, max err after one window "
          f"{err[after].max():.4f}, RMS {rms:.4f}")
    assert err[after].max() <= 0.03 and rms <= RMS_AIM
    relearn = (r.ticks >= reset_at) & ~after
    assert np.abs(r.tdot[relearn]).max() <= 0.25


def test_restart_forward_jump_resets() -> None:
    s = make_stream(8, 3.0)
    carried = np.where(s.t_send >= 1.5, s.t_send + 100.0, s.t_send)
    e = DelayRateEstimator()
    r = run_ticks(e, s, 3.0, t_send_of=carried)
    assert e.n_restarts == 1
    assert np.abs(r.tdot).max() <= 0.25
    ns = e.newest_send_s()
    assert ns is not None and ns > 100.0


def test_single_stray_packet_does_not_reset() -> None:
    s = make_stream(9, 2.0)
    tr, tx = s.t_recv.tolist(), s.t_send.tolist()
    ref = DelayRateEstimator()
    e = DelayRateEstimator()
    for i, (a, b) in enumerate(zip(tr, tx, strict=True)):
        ref.update(a, b)
        e.update(a, b)
        if i == 1000:
            e.update(a, b - 50.0)  # one stray from the distant past
            e.update(a, b + 50.0)  # and one from the far future
    assert e.n_restarts == 0
    assert e.tdot() == ref.tdot() and e.newest_send_s() == ref.newest_send_s()
