"""A run's outcome: ``converged``, ``bounded``, ``active channel`` or ``diverged`` (or ``error``).

Thresholds (joint speed = max(|q̇_l|, |q̇_r|), the metrics of ``teleop sim``):

- ``diverged``: the simulator stopped the run (a joint speed above
  ``lockstep.DIVERGED_SPEED_RAD_S`` = 100 rad/s or not finite), or the motion is still growing
  at the end: the peak speed of the last second is above :data:`GROWING_MIN_RAD_S` and more than
  :data:`GROWING_RATIO` times the peak of the second before (an unstable loop that has not yet
  reached 100 rad/s in a short run);
- ``active channel``: a wave scheme whose channel energy E(t) of (25) went below
  −:data:`E_TOL_J` (the channel created energy: not passive), while the run stayed bounded;
- ``converged``: the peak speed of the last second is below :data:`CONVERGED_RAD_S` (as
  ``teleop table1``'s settling threshold). Position tracking is a separate metric: the pure
  scattering schemes do not track, yet come to rest;
- ``bounded``: neither (still moving at the end, not growing: a slow decay or a limit cycle).

``stable`` is "not diverged"; ``passive`` is "the channel energy stayed ≥ −E_TOL_J" (None for
the laws without a wave channel). A run can converge with an active channel: the outcome
reports the channel, ``stable`` the motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["OUTCOMES", "Outcome", "classify", "speed_peaks"]

CONVERGED_RAD_S = 0.01
GROWING_RATIO = 1.5
GROWING_MIN_RAD_S = 0.1
E_TOL_J = 1e-6
#: the outcomes from best to worst (maps colour them in this order); ``error``: the point
#: could not run (its row has the one-line error)
OUTCOMES = ("converged", "bounded", "active channel", "diverged", "error")


@dataclass(frozen=True)
class Outcome:
    label: str
    stable: bool | None
    passive: bool | None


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


def classify(metrics: dict[str, Any], peak_last: float, peak_prev: float) -> Outcome:
    """The outcome of a run from its ``teleop sim`` metrics and its last two seconds' peaks."""
    e_min = metrics.get("channel_energy_min")
    passive = None if e_min is None else bool(e_min >= -E_TOL_J)
    growing = (math.isfinite(peak_last) and math.isfinite(peak_prev)
               and peak_last > GROWING_MIN_RAD_S and peak_last > GROWING_RATIO * peak_prev)
    if metrics.get("diverged") or not math.isfinite(peak_last) or growing:
        return Outcome("diverged", False, passive)
    if passive is False:
        return Outcome("active channel", True, passive)
    if peak_last < CONVERGED_RAD_S:
        return Outcome("converged", True, passive)
    return Outcome("bounded", True, passive)
