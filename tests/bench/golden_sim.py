"""Golden lockstep runs: metrics and trajectory fingerprints of a few (law, scenario, arm,
policy) cases, captured from the code before the performance work, so that
``tests/test_bench_golden.py`` can show every optimisation leaves every figure unchanged (to
1e-12 relative).

Regenerate (only when a change is *meant* to alter the simulation, e.g. a law's semantics):
``python tests/bench/golden_sim.py --write``; the commit must then say why the figures moved.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

FIXTURE = Path(__file__).with_name("golden_sim.json")
DURATION_S = 3.0
EVERY = 250  # trajectory samples kept per array (plus sums over every tick)

#: (controller, scenario, arm, wave_loss, tdpa, safety)
CASES: list[tuple[str, str, str, str | None, bool, bool]] = [
    ("pd+d", "push-release-vtd", "planar2", None, False, False),
    ("scattering-tracking-vtd", "push-release-vtd", "planar2", None, False, False),
    ("pd+d", "push-release-vtd", "sample6", None, False, False),
    ("scattering-tracking-vtd", "push-release-vtd", "sample6", None, False, False),
    ("p+d", "push-release", "planar2", None, False, False),
    ("scattering", "push-release", "planar2", None, False, False),
    ("scattering-vtd", "push-release-vtd", "planar2", None, False, False),
    ("scattering-matched", "push-release", "planar2", None, False, False),
    ("scattering-tracking", "push-release", "planar2", None, False, False),
    ("scattering-symmetric-tracking", "push-release", "planar2", None, False, False),
    ("r-sync", "push-release", "planar2", None, False, False),
    ("output-sync", "push-release", "planar2", None, False, False),
    ("adaptive", "push-release-wrong-model", "planar2", None, False, False),
    ("adaptive-r-sync", "push-release-wrong-model-vtd", "planar2", None, False, False),
    ("adaptive-scattering", "push-release-wrong-model", "sample6", None, False, False),
    ("pd+d", "contact", "planar2", None, False, True),
    ("scattering-tracking-vtd", "lossy", "planar2", "energy-bounded", False, True),
    ("scattering-tracking-vtd", "lossy", "sample6", "zero", True, True),
    ("scattering", "lossy", "planar2", "hold", False, False),
]

#: metrics that depend on the wall clock
VOLATILE = {"wall_s", "realtime_factor"}


def case_id(case: tuple[str, str, str, str | None, bool, bool]) -> str:
    ctrl, scen, arm, wl, tdpa, safety = case
    return "/".join([ctrl, scen, arm, wl or "-", "tdpa" if tdpa else "-",
                     "safety" if safety else "-"])


def _run(case: tuple[str, str, str, str | None, bool, bool]) -> tuple[Any, dict[str, Any]]:
    """The case's lockstep run and its metrics without the wall-clock ones."""
    from dataclasses import replace

    from teleopnet import lockstep
    from teleopnet.safety import SafetyConfig
    from teleopnet.scenario import load_scenario

    ctrl, scen, arm, wl, tdpa, safety = case
    sc = load_scenario(scen).with_overrides(arm_local=arm, arm_remote=arm, duration_s=DURATION_S)
    sc = sc.with_site_policy(tdpa=tdpa, wave_loss=wl)
    if safety and sc.safety is None:
        sc = replace(sc, safety=SafetyConfig())
    res = lockstep.run(sc, ctrl)
    return res, {k: v for k, v in res.metrics.items() if k not in VOLATILE}


def fingerprint(case: tuple[str, str, str, str | None, bool, bool]) -> dict[str, Any]:
    """Every metric and the sha256 of every trace array's bytes: the run bit for bit (for
    ``tests/test_compiled.py``: compiled against Python)."""
    import hashlib

    res, metrics = _run(case)
    arrays = {name: hashlib.sha256(np.ascontiguousarray(getattr(res.trace, name)).tobytes())
              .hexdigest() for name in res.trace.__dataclass_fields__}
    out: dict[str, Any] = json.loads(json.dumps({"metrics": metrics, "arrays": arrays}))
    return out


def run_case(case: tuple[str, str, str, str | None, bool, bool]) -> dict[str, Any]:
    res, metrics = _run(case)
    traj: dict[str, Any] = {}
    for name in res.trace.__dataclass_fields__:
        a = np.asarray(getattr(res.trace, name), dtype=np.float64)
        fin = np.where(np.isfinite(a), a, 0.0)
        traj[name] = {"samples": fin[::EVERY].tolist(), "sum": float(fin.sum()),
                      "sum_abs": float(np.abs(fin).sum()), "n": int(a.shape[0])}
    return {"metrics": metrics, "trajectory": traj}


def main(argv: list[str]) -> int:
    if argv != ["--write"]:
        print("usage: python tests/bench/golden_sim.py --write", file=sys.stderr)
        return 2
    out = {case_id(c): run_case(c) for c in CASES}
    FIXTURE.write_text(json.dumps(out, indent=0, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {FIXTURE} ({len(out)} cases)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
