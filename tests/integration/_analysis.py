"""Shared analysis of the integration tests: real-time logs against the lockstep simulator and
against the proxy's per-packet ground truth."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from netem.loss import GilbertElliottLoss
from teleopnet.scenario import Scenario


def rt_scenario(name: str) -> Scenario:
    """The scenario as a real-time site runs it (``teleopnet.rt_site.build_site``: e.g. the safety
    layer it turns on when the scenario has no [safety]), for the lockstep simulator."""
    from teleopnet.rt_site import build_site

    return build_site("local", name, None, None, None)[0]  # type: ignore[no-any-return]


def ge_rate_sigma(model: GilbertElliottLoss, n: int) -> float:
    """Standard deviation of the loss *rate* over ``n`` packets of a Gilbert–Elliott chain
    (loss_good = 0, loss_bad = 1): the loss indicator is the chain's state, whose lag-k
    correlation is ``λ^k`` with ``λ = 1 − p_gb − p_bg``, so
    ``Var(Σ) ≈ n·π(1 − π)·(1 + λ)/(1 − λ)``."""
    pi = model.stationary_bad()
    lam = 1.0 - model.p_gb - model.p_bg
    return math.sqrt(pi * (1.0 - pi) * (1.0 + lam) / (1.0 - lam) / n)


def runs_of_true(x: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True values of a boolean array."""
    d = np.diff(np.concatenate(([0], x.astype(np.int8), [0])))
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return ends - starts


def windowed_slope(x: np.ndarray, y: np.ndarray, xq: np.ndarray, half_s: float
                   ) -> np.ndarray:
    """Least-squares slope of ``y(x)`` over ``[xq − half_s, xq + half_s]`` for each query
    (``x`` sorted); nan where a window holds fewer than 10 points."""
    x0 = x[0]
    xs = x - x0
    c = [np.concatenate(([0.0], np.cumsum(v))) for v in (np.ones_like(xs), xs, y, xs * xs,
                                                          xs * y)]
    lo = np.searchsorted(x, xq - half_s)
    hi = np.searchsorted(x, xq + half_s)
    n, sx, sy, sxx, sxy = (ci[hi] - ci[lo] for ci in c)
    den = n * sxx - sx * sx
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (n * sxy - sx * sy) / den
    return np.where(n >= 10, s, np.nan)


#: a stall of the receiver's loop this long moved the receive times of the packets it held by
#: more than the estimator's noise allows (a 10 ms step over its 0.2 s window: Ṫ ± 0.05)
STALL_GAP_S = 0.010
#: what a stall corrupts: the estimator's window (DelayRateEstimator.window_s, 0.2 s) holds the
#: stalled receive times until they leave it
STALL_SHADOW_S = 0.25


def scored_rows(rx_log: dict[str, Any], warmup_s: float = 1.0) -> np.ndarray:
    """Indices of the receiver's log rows a Ṫ estimate is scored on: after the first packet +
    ``warmup_s`` (the estimator's warm-up), and not within ``STALL_SHADOW_S`` after a stall of
    the receiver's loop of ≥ ``STALL_GAP_S`` (the VM or other processes took the CPU: what its
    loop sees really was delayed then, and the estimate's transient is the estimator doing its
    job until the stalled points leave its window)."""
    got = np.isfinite(rx_log["peer_t"])
    t = rx_log["t"]
    t_first = t[np.argmax(got)]
    keep = t >= t_first + warmup_s
    gap = np.diff(t) - rx_log["meta"]["log_every"] * rx_log["meta"]["dt_s"]
    for ts in t[1:][gap >= STALL_GAP_S]:
        keep &= ~((t >= ts) & (t < ts + STALL_SHADOW_S))
    return np.nonzero(keep)[0]


def tdot_vs_model(rx_log: dict[str, Any], delay: Any, t0_src: float,
                  warmup_s: float = 1.0) -> tuple[float, int]:
    """RMS error of the receiver's Ṫ estimate against the delay model's Ṫ (``tdot_true`` at
    the receiver time in the sender's clock), on the rows of :func:`scored_rows`."""
    rows = scored_rows(rx_log, warmup_s)
    t0_dst = rx_log["meta"]["t0_mono_ns"] / 1e9
    t_in_sender = t0_dst + rx_log["t"][rows] - t0_src
    truth = np.array([delay.tdot_true(float(t)) for t in t_in_sender])
    err = rx_log["tdot"][rows] - truth
    return float(np.sqrt(np.mean(err**2))), int(rows.size)


def tdot_as_received(rx_log: dict[str, Any], warmup_s: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(rows, Ṫ) of the delays as the receiver's loop saw them: for every accepted packet
    ``T = t_recv − t_send`` with ``t_recv`` the grid time of the tick that read it (what the
    estimator is given), Ṫ its least-squares slope over ±100 ms, at the rows of
    :func:`scored_rows` (nan where a window is too thin). Against the proxy's ground truth this
    is the machine's share of the error: a tick that woke late (under the 3 periods RtClock
    counts as a stall) stamps what it reads with its grid time, early by its lateness."""
    tr, ts = rx_log["rx_t_recv"], rx_log["rx_t_send"]
    order = np.argsort(tr, kind="stable")
    tr, T = tr[order], (tr - ts)[order]
    rows = scored_rows(rx_log, warmup_s)
    return rows, windowed_slope(tr, T, rx_log["t"][rows], 0.1)


def tdot_error_split(rx_log: dict[str, Any], gt: dict[str, Any], direction: str,
                     t0_src: float, warmup_s: float = 1.0) -> dict[str, float]:
    """The receiver's Ṫ error split in two, on the same rows: ``estimator`` (its estimate
    against the Ṫ of what it was given, :func:`tdot_as_received`: the estimator's own error)
    and ``machine`` (that Ṫ against the proxy's ground truth: the receiver's loop timing);
    ``total`` is the estimate against the ground truth (≤ their sum, the triangle inequality),
    ``n`` the rows compared."""
    rel = gt[f"{direction}_release_actual"]
    ok = ~gt[f"{direction}_dropped"] & np.isfinite(rel)
    t_rel = rel[ok]
    T = t_rel - (t0_src + gt[f"{direction}_t_send"][ok])
    order = np.argsort(t_rel)
    rows, seen = tdot_as_received(rx_log, warmup_s)
    tq = rx_log["meta"]["t0_mono_ns"] / 1e9 + rx_log["t"][rows]
    truth = windowed_slope(t_rel[order], T[order], tq, 0.1)
    m = np.isfinite(truth) & np.isfinite(seen)
    est = rx_log["tdot"][rows][m]

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2))) if x.size else math.nan

    return {"total": rms(est - truth[m]), "estimator": rms(est - seen[m]),
            "machine": rms(seen[m] - truth[m]), "n": float(m.sum())}


def aligned_positions(local: dict[str, Any], remote: dict[str, Any]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q_l, q_r) on the local's clock (its log rows), the remote's log interpolated to
    them through CLOCK_MONOTONIC (shared by the processes of one host)."""
    dt0 = (remote["meta"]["t0_mono_ns"] - local["meta"]["t0_mono_ns"]) / 1e9
    t = local["t"]
    tr = remote["t"] + dt0
    m = (t >= tr[0]) & (t <= tr[-1])
    t = t[m]
    q_r = np.column_stack([np.interp(t, tr, remote["q"][:, j])
                           for j in range(remote["q"].shape[1])])
    return t, local["q"][m], q_r
