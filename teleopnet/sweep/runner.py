"""One point → one row: the lockstep run with ``teleop sim`` semantics, scored and classified.

Runs in a worker process (local or Dask): it imports only what a run needs and returns plain
dicts. A point that cannot run (a value out of range, an arm that does not load, anything the
run raises) gets a row with its one-line ``error`` and outcome ``error``; it is finished like
any other (a rerun does not retry it: the same arguments give the same error).

Row columns: ``point`` (index), ``key``, one column per axis, ``seed``, ``outcome``, ``stable``,
``passive``, ``error``; per basis ``printed.*`` (conditions with basis printed or both) and
``supported.*`` (proof or both, :func:`teleopnet.laws.base.supported`): ``holds`` (all hold;
None when the law has none), ``margin`` (the smallest relative margin, see
:func:`combined_margin`) and ``text``; ``conditions`` (JSON: every condition with its basis,
lhs, rhs, margin); every ``teleop sim --json`` metric (nested objects flattened with ``.``,
e.g. ``packets.local_to_remote.dropped``); ``growth.*`` (the outcome's inputs: the fitted
envelope rates of the speed and the error, their standard errors and verdicts, the window, the
free-motion span and ``growth.short``, :mod:`teleopnet.sweep.outcome`); ``speed_peak_last_s`` /
``speed_peak_prev_s`` (the last two seconds' peak speeds) and ``run_wall_s`` (the whole point in
the worker).
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

from teleopnet.errors import TeleopError
from teleopnet.laws.base import Condition, supported
from teleopnet.scenario import Scenario
from teleopnet.sweep.plan import PointJob

__all__ = ["combined_margin", "condition_columns", "flatten", "free_from_s", "run_batch",
           "run_point"]


def run_batch(sc: Scenario, jobs: list[PointJob]) -> list[dict[str, Any]]:
    """The rows of a batch of points (the task a worker runs)."""
    return [run_point(sc, j) for j in jobs]


def run_point(sc: Scenario, job: PointJob) -> dict[str, Any]:
    from teleopnet import lockstep
    from teleopnet.sweep.apply import apply_point
    from teleopnet.sweep.outcome import WINDOW_MIN_S, assess, classify, speed_peaks

    t0 = time.perf_counter()
    row: dict[str, Any] = {"point": job.index, "key": job.key, **job.point, "seed": job.seed}
    try:
        psc, law = apply_point(sc, job.point)
        psc = psc.with_overrides(seed=job.seed)
        res = lockstep.run(psc, law)
        tr = res.trace
        last, prev = speed_peaks(tr.dq_l, tr.dq_r, psc.dt_s)
        b = lockstep.delay_bounds(psc)
        a = assess(tr.dq_l, tr.dq_r, tr.q_l, tr.q_r, psc.dt_s, t_from_s=free_from_s(psc),
                   min_window_s=max(WINDOW_MIN_S, 2.0 * max(b.T_l, b.T_r)))
        out = classify(res.metrics, a)
        row.update(outcome=out.label, stable=out.stable, passive=out.passive, error=None)
        row.update(a.columns())
        row.update(condition_columns(res.conditions))
        row.update(flatten(res.metrics))
        row["seed"] = job.seed
        if "controller" in job.point:  # the axis value as given (module:Class, not law.name)
            row["controller"] = job.point["controller"]
        row.update(speed_peak_last_s=_finite(last), speed_peak_prev_s=_finite(prev))
    except TeleopError as e:
        row.update(outcome="error", stable=None, passive=None, error=_one_line(str(e)))
    except Exception as e:  # a bug or a library error: still one line in the row, never a crash
        row.update(outcome="error", stable=None, passive=None,
                   error=_one_line(f"{type(e).__name__}: {e}"))
    row["run_wall_s"] = time.perf_counter() - t0
    return row


def free_from_s(sc: Scenario) -> float:
    """When the scenario's last scheduled external action ends (the hand's release), or 0:
    the outcome's envelope is fitted from there."""
    h = sc.human
    if h.profile not in ("none", "operator") and math.isfinite(h.release_s):
        return float(h.release_s)
    return 0.0


def _one_line(s: str) -> str:
    return " ".join(s.split()) or "error"


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metric objects as ``a.b`` columns; lists as JSON text; non-finite floats None."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and k != "gain_conditions":
            out.update(flatten(v, name + "."))
        elif isinstance(v, (dict, list, tuple)):
            out[name] = json.dumps(v, sort_keys=True)
        else:
            out[name] = _finite(v)
    return out


def combined_margin(cs: list[Condition]) -> float | None:
    """The smallest relative margin ``(lhs − rhs) / max(|lhs|, |rhs|)`` of the conditions (in
    [−1, 1]; > 0 where all hold). A non-strict condition met with equality (``B_r ≥ B_l`` with
    ``B_l = B_r``) counts +1: it holds and does not bound the region. The 0-contour of this
    over a grid is the condition's boundary on the maps."""
    if not cs:
        return None
    ms = []
    for c in cs:
        scale = max(abs(c.lhs), abs(c.rhs))
        r = (c.lhs - c.rhs) / scale if scale > 0 and math.isfinite(scale) else 0.0
        if r == 0.0:
            r = 1.0 if c.holds else -1.0
        elif (r > 0) != c.holds:  # rounding at the boundary: the verdict wins
            r = abs(r) if c.holds else -abs(r)
        ms.append(r)
    return min(ms)


def condition_columns(conds: list[Condition]) -> dict[str, Any]:
    sup = supported(conds)
    printed = [c for c in conds if c.basis != "proof"]
    row: dict[str, Any] = {}
    for name, cs in (("printed", printed), ("supported", sup)):
        row[f"{name}.holds"] = all(c.holds for c in cs) if cs else None
        row[f"{name}.margin"] = combined_margin(cs)
        row[f"{name}.text"] = "; ".join(c.text for c in cs) if cs else None
    row["conditions"] = json.dumps(
        [{"name": c.name, "text": c.text, "basis": c.basis, "holds": c.holds,
          "lhs": _finite(c.lhs), "rhs": _finite(c.rhs), "margin": _finite(c.margin),
          "gain": c.gain} for c in conds], sort_keys=True)
    return row
