"""A run's outcome from the fitted growth rate of its envelope.

Outcomes, best to worst: ``converged``, ``decaying``, ``marginal``, ``active channel``,
``diverged`` (and ``error``: the point could not run).

The envelope's rate. Two signals per run: the joint speed ``max(‖q̇_l‖, ‖q̇_r‖)`` and the
coordination error ``‖q_l − q_r‖``, from ``t_from`` (the end of the last external action the
scenario schedules, e.g. the hand's release; the free motion) to the end. That span is cut into
windows of length ``W`` laid back from the end; each window's peak ``p_i`` at its time ``t_i``
is one sample of the envelope (windows whose peak is below :data:`FLOOR`, numerical rest, are
left out). A least-squares line ``log p_i = a + r t_i`` gives the rate r (1/s; ``e^r − 1`` per
second) and its standard error ``σ_r`` from the residuals. Verdict, with the stated confidence
of :data:`K_SE` standard errors:

- *growing*: ``r > K_SE·σ_r`` and ``r > RATE_TOL``;
- *decaying*: ``r < −K_SE·σ_r`` and ``r < −RATE_TOL``;
- *marginal*: otherwise (a sustained oscillation, or a fit that cannot tell), and whenever
  fewer than :data:`MIN_WINDOWS` windows are above the floor (*rest* when none is).

The window. ``W = max(min_window_s, P)`` with ``P`` the period of the slowest oscillation the
run shows: twice the mean spacing of the zero crossings of the joint-velocity component that
crosses least often (among those with at least 3 crossings while moving; none: no oscillation,
``P`` = 0). ``min_window_s`` is :data:`WINDOW_MIN_S` or, from the sweep, the longest half
period a delay-driven oscillation can have at its onset, ``2·T̄`` (at ``s = iω`` on the
boundary ``ωT̄ < π``, :mod:`teleopnet.sweep.difference_mode`). One window then holds at least
one peak of |q̇| of every oscillating joint (two per period), so the peaks sample the envelope.

The run length rule: the free-motion span must hold at least :data:`MIN_PERIODS` = 8 windows
(8 periods of the slowest oscillation), else the row is flagged ``growth.short`` (the fit still
runs when at least :data:`MIN_WINDOWS` windows fit; a 6-s run of a 1-s oscillation is short).
With 8 windows the standard error of r is ≈ ``σ_log / (W·√(8·(8²−1)/12))``.

The outcome, first match:

- ``diverged``: the simulator stopped the run (a joint speed above
  ``lockstep.DIVERGED_SPEED_RAD_S`` = 100 rad/s, or not finite), or the envelope of the speed
  or of the error is *growing*, whatever its size;
- ``active channel``: a wave scheme whose channel energy E(t) of (25) went below
  −:data:`E_TOL_J` (the channel created energy: not passive), while the run did not diverge;
- ``converged``: the speed's last window peaks below :data:`CONVERGED_RAD_S` (as
  ``teleop table1``'s settling threshold). Position tracking is a separate metric: the pure
  scattering schemes do not track, yet come to rest;
- ``decaying``: the speed's envelope is *decaying* but the arms still move at the end;
- ``marginal``: neither (a limit cycle, or a rate within the confidence of 0).

``stable``: False for ``diverged``, True for ``converged`` / ``decaying`` / ``active channel``,
None for ``marginal`` (not decided). ``passive``: "the channel energy stayed ≥ −E_TOL_J" (None
for the laws without a wave channel). The rule is checked against the characteristic roots of
the 1-DOF difference mode in ``tests/sweep/test_outcome_growth.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["OUTCOMES", "Assessment", "Growth", "Outcome", "assess", "classify", "envelope_rate",
           "slowest_period", "speed_peaks"]

CONVERGED_RAD_S = 0.01
E_TOL_J = 1e-6
#: confidence: a rate counts as ≠ 0 when it is this many standard errors away from 0
K_SE = 3.0
#: 1/s: and at least this far (1 %/s): rates closer to 0 are marginal however clean the fit
RATE_TOL = 0.01
#: windows whose peak is below this (rad/s or rad) are numerical rest, not envelope samples
FLOOR = 1e-9
WINDOW_MIN_S = 0.5
MIN_WINDOWS = 4
MIN_PERIODS = 8
#: the outcomes from best to worst (maps colour them in this order); ``error``: the point
#: could not run (its row has the one-line error)
OUTCOMES = ("converged", "decaying", "marginal", "active channel", "diverged", "error")
VERDICTS = ("growing", "decaying", "marginal", "rest")


@dataclass(frozen=True)
class Outcome:
    label: str
    stable: bool | None
    passive: bool | None


@dataclass(frozen=True)
class Growth:
    """The envelope's fitted rate (see module): ``rate_per_s`` r, ``se_per_s`` σ_r (NaN when
    not fitted), the ``windows`` used, the ``window_s`` W and the ``verdict``."""

    rate_per_s: float
    se_per_s: float
    windows: int
    window_s: float
    verdict: str
    last_peak: float


@dataclass(frozen=True)
class Assessment:
    speed: Growth
    error: Growth
    period_s: float
    span_s: float
    short: bool

    def columns(self) -> dict[str, Any]:
        """The row columns ``growth.*`` (non-finite floats as None)."""
        def f(x: float) -> float | None:
            return x if math.isfinite(x) else None
        return {"growth.speed_rate_per_s": f(self.speed.rate_per_s),
                "growth.speed_rate_se": f(self.speed.se_per_s),
                "growth.speed_verdict": self.speed.verdict,
                "growth.error_rate_per_s": f(self.error.rate_per_s),
                "growth.error_rate_se": f(self.error.se_per_s),
                "growth.error_verdict": self.error.verdict,
                "growth.window_s": self.speed.window_s, "growth.windows": self.speed.windows,
                "growth.period_s": self.period_s, "growth.span_s": self.span_s,
                "growth.short": self.short}


def speed_peaks(dq_l: np.ndarray, dq_r: np.ndarray, dt_s: float) -> tuple[float, float]:
    """(peak joint speed over the last second, over the second before) of a trace."""
    n = len(dq_l)
    w = max(1, round(1.0 / dt_s))
    if n == 0:
        return math.nan, math.nan
    speed = np.maximum(np.linalg.norm(dq_l, axis=1), np.linalg.norm(dq_r, axis=1))
    last = float(speed[max(0, n - w):].max())
    prev = float(speed[max(0, n - 2 * w):max(0, n - w)].max()) if n > w else math.nan
    return last, prev


def slowest_period(components: np.ndarray, dt_s: float) -> float:
    """The period (s) of the slowest oscillation among the columns of ``components`` (joint
    velocities): twice the mean spacing of a column's zero crossings (sign changes between its
    samples above :data:`FLOOR`), over the columns with ≥ 3 crossings; 0 if none."""
    comp = _cols(components)
    best = 0.0
    for y in comp.T:
        at = np.flatnonzero(np.abs(y) > FLOOR)  # the samples where it moves
        s = np.sign(y[at])
        idx = at[np.flatnonzero(s[1:] * s[:-1] < 0)]  # sign changes between them
        if idx.size < 3:
            continue
        best = max(best, 2.0 * float(idx[-1] - idx[0]) * dt_s / (idx.size - 1))
    return best


def envelope_rate(signal: np.ndarray, dt_s: float, window_s: float) -> Growth:
    """The fitted exponential rate of the windowed peaks of ``signal`` (≥ 0), see module."""
    x = np.asarray(signal, dtype=float)
    w = max(1, round(window_s / dt_s))
    nw = len(x) // w
    last_peak = float(np.max(x[len(x) - w:])) if len(x) else math.nan
    if nw == 0:
        return Growth(math.nan, math.nan, 0, window_s, "marginal", last_peak)
    blocks = x[len(x) - nw * w:].reshape(nw, w)
    arg = np.argmax(blocks, axis=1)
    peaks = blocks[np.arange(nw), arg]
    times = (len(x) - nw * w + np.arange(nw) * w + arg) * dt_s
    keep = peaks > FLOOR
    n = int(keep.sum())
    if n == 0:
        return Growth(math.nan, math.nan, 0, window_s, "rest", last_peak)
    if n < MIN_WINDOWS:
        return Growth(math.nan, math.nan, n, window_s, "marginal", last_peak)
    t, y = times[keep], np.log(peaks[keep])
    tc = t - t.mean()
    sxx = float(tc @ tc)
    r = float(tc @ (y - y.mean())) / sxx
    resid = y - y.mean() - r * tc
    se = math.sqrt(float(resid @ resid) / (n - 2) / sxx)
    if r > K_SE * se and r > RATE_TOL:
        verdict = "growing"
    elif r < -K_SE * se and r < -RATE_TOL:
        verdict = "decaying"
    else:
        verdict = "marginal"
    return Growth(r, se, n, window_s, verdict, last_peak)


def assess(dq_l: np.ndarray, dq_r: np.ndarray, q_l: np.ndarray, q_r: np.ndarray, dt_s: float,
           t_from_s: float = 0.0, min_window_s: float = WINDOW_MIN_S) -> Assessment:
    """The speed's and the error's growth from ``t_from_s`` to the end of a trace (per-tick
    arrays, one row a tick; the whole trace if it ends before ``t_from_s``: flagged short)."""
    k0 = max(0, math.ceil(t_from_s / dt_s - 1e-9))
    if k0 >= len(dq_l):  # the run ended before the free motion: judge what there is
        k0 = 0
    dq_l, dq_r, q_l, q_r = (_cols(a)[k0:] for a in (dq_l, dq_r, q_l, q_r))
    speed = np.maximum(np.linalg.norm(dq_l, axis=1), np.linalg.norm(dq_r, axis=1))
    err = np.linalg.norm(q_l - q_r, axis=1)
    period = slowest_period(np.hstack([dq_l, dq_r]), dt_s) if len(speed) else 0.0
    window = max(min_window_s, period)
    span = len(speed) * dt_s
    return Assessment(envelope_rate(speed, dt_s, window), envelope_rate(err, dt_s, window),
                      period, span, span < MIN_PERIODS * window)


def _cols(a: np.ndarray) -> np.ndarray:
    x = np.asarray(a, dtype=float)
    return x[:, None] if x.ndim == 1 else x


def classify(metrics: dict[str, Any], a: Assessment) -> Outcome:
    """The outcome of a run from its ``teleop sim`` metrics and its assessment (see module)."""
    e_min = metrics.get("channel_energy_min")
    passive = None if e_min is None else bool(e_min >= -E_TOL_J)
    last = a.speed.last_peak
    growing = "growing" in (a.speed.verdict, a.error.verdict)
    if metrics.get("diverged") or not math.isfinite(last) or growing:
        return Outcome("diverged", False, passive)
    if passive is False:
        return Outcome("active channel", True, passive)
    if last < CONVERGED_RAD_S:
        return Outcome("converged", True, passive)
    if a.speed.verdict == "decaying":
        return Outcome("decaying", True, passive)
    return Outcome("marginal", None, passive)
