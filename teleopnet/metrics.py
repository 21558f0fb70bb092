"""Run metrics shared by the simulator's scoring, ``teleop demo``'s analysis and ``teleop report``.

The real-time analyses have two logs on one clock (the sites' ticks interleave): the remote's
arrays are interpolated on the local's ticks where both ran (:func:`align_on_local`), then
:func:`tracking_metrics` computes the ``teleop sim --json`` fields from them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["align_on_local", "finite_or_none", "tracking_metrics"]

FINAL_WINDOW_S = 1.0  # "final" figures: over the last second of the run


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` when finite, else None (JSON has no NaN)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def align_on_local(t_l: np.ndarray, t_r: np.ndarray, **remote: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]] | None:
    """(mask of the local ticks inside the overlap, their times, each remote array linearly
    interpolated at them — column by column for 2-D arrays); None under two common ticks."""
    if t_l.size < 2 or t_r.size < 2:
        return None
    lo, hi = max(t_l[0], t_r[0]), min(t_l[-1], t_r[-1])
    m = (t_l >= lo) & (t_l <= hi)
    if m.sum() < 2:
        return None
    ts = t_l[m]

    def ip(y: np.ndarray) -> np.ndarray:
        if y.ndim == 1:
            return np.interp(ts, t_r, y)
        return np.column_stack([np.interp(ts, t_r, y[:, j]) for j in range(y.shape[1])])

    return m, ts, {k: ip(v) for k, v in remote.items()}


def tracking_metrics(ts: np.ndarray, q_l: np.ndarray, q_r: np.ndarray, *,
                     dq_l: np.ndarray | None = None, dq_r: np.ndarray | None = None,
                     E: np.ndarray | None = None) -> dict[str, float | None]:
    """``final_position_error`` (max |q_l − q_r| over the last second), ``rms_position_error``,
    ``overlap_s``; ``final_velocity_norm`` with velocities; ``channel_energy_min`` with E(t)."""
    err = np.linalg.norm(q_l - q_r, axis=1)
    last = ts >= ts[-1] - FINAL_WINDOW_S
    out: dict[str, float | None] = {
        "final_position_error": finite_or_none(err[last].max()),
        "rms_position_error": finite_or_none(np.sqrt(np.mean(err**2))),
        "overlap_s": float(ts[-1] - ts[0]),
    }
    if dq_l is not None and dq_r is not None:
        sp = np.maximum(np.linalg.norm(dq_l, axis=1), np.linalg.norm(dq_r, axis=1))
        out["final_velocity_norm"] = finite_or_none(sp[last].max())
    if E is not None:
        out["channel_energy_min"] = finite_or_none(E.min())
    return out
