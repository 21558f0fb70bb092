"""A sweep's findings against the conditions, per panel (``summary.json`` and the maps' notes).

A panel is one combination of the listed axes (controller, arm, wave_loss ...). Per panel and
per basis (``printed``: what the tutorial prints; ``supported``: what its proofs support):

- *conservatism*: the fraction of the panel's points that are stable (not diverged) but outside
  the condition: how much of the stable region the sufficient condition gives away;
- *violation*: a point inside a condition (all its conditions of that basis hold) that diverged.
  The conditions are claimed sufficient for stability, so that contradicts the proposition (or
  the implementation): the map's panel says so and marks the point.
"""

from __future__ import annotations

import itertools
from typing import Any

from teleopnet.sweep.axes import Axis
from teleopnet.sweep.outcome import OUTCOMES

__all__ = ["BASES", "facets", "summarize"]

BASES = ("printed", "supported")


def facets(rows: list[dict[str, Any]], listed: list[Axis]
           ) -> list[tuple[str, dict[str, Any], list[dict[str, Any]]]]:
    """(label, the listed axes' values, rows) per combination of the listed axes."""
    out = []
    for combo in itertools.product(*(a.values for a in listed)):
        fixed = dict(zip((a.name for a in listed), combo, strict=True))
        sel = [r for r in rows if all(r.get(k) == v for k, v in fixed.items())]
        label = ", ".join(f"{k}={v}" if k != "controller" else str(v) for k, v in fixed.items())
        if not label:
            names = sorted({str(r.get("controller")) for r in sel})
            label = ", ".join(names) if names else "all points"
        out.append((label, fixed, sel))
    return out


def summarize(rows: list[dict[str, Any]], axes: list[Axis]) -> dict[str, Any]:
    """Per panel: outcome counts, conservatism of each condition, violations (see module)."""
    listed = [a for a in axes if not a.numeric]
    panels: dict[str, Any] = {}
    for label, _, sel in facets(rows, listed):
        ok = [r for r in sel if r.get("outcome") != "error"]
        counts = {o: sum(r.get("outcome") == o for r in sel) for o in OUTCOMES}
        p: dict[str, Any] = {"points": len(sel), "outcomes": {k: v for k, v in counts.items()
                                                                if v},
                             # runs shorter than the outcome's length rule (outcome.MIN_PERIODS)
                             # whose outcome rests on it: a diverged run is stopped early
                             "short_runs": sum(bool(r.get("growth.short")) for r in ok
                                               if r.get("outcome") != "diverged")}
        for basis in BASES:
            p[basis] = _basis(ok, basis)
        panels[label] = p
    return {"panels": panels,
            "violations": sum(len(p[b]["violations"]) for p in panels.values()
                              for b in BASES if p.get(b))}


def _basis(ok: list[dict[str, Any]], basis: str) -> dict[str, Any] | None:
    with_cond = [r for r in ok if r.get(f"{basis}.holds") is not None]
    if not with_cond:
        return None
    inside = [r for r in with_cond if r[f"{basis}.holds"]]
    stable_out = [r for r in with_cond if r.get("stable") and not r[f"{basis}.holds"]]
    stable = [r for r in with_cond if r.get("stable")]
    return {
        "text": with_cond[0].get(f"{basis}.text"),
        "inside": len(inside),
        "stable_outside_fraction": len(stable_out) / len(with_cond),
        "stable_outside_of_stable": (len(stable_out) / len(stable)) if stable else None,
        "violations": [r["key"] for r in inside if r.get("outcome") == "diverged"],
        "inside_not_converged": sum(r.get("outcome") != "converged" for r in inside),
    }
