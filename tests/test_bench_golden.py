"""The performance work changes no figure: every metric and trajectory of the golden lockstep runs
(``tests/bench/golden_sim.py``, captured before the optimisations) is reproduced to 1e-12
relative (a trajectory value relative to the largest magnitude of its array)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent / "bench"))
import golden_sim

REL = 1e-12
GOLDEN: dict[str, Any] = json.loads(golden_sim.FIXTURE.read_text(encoding="utf-8"))


def _close(a: Any, b: Any, scale: float = 0.0) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
            return False
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return abs(a - b) <= REL * max(abs(a), abs(b), scale)
    return bool(a == b)


def _diff(path: str, a: Any, b: Any, out: list[str], scale: float = 0.0) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: present on one side only")
            else:
                _diff(f"{path}.{k}", a[k], b[k], out, scale)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(f"{path}[{i}]", x, y, out, scale)
    elif not _close(a, b, scale):
        out.append(f"{path}: {a!r} != golden {b!r}")


def _scale(x: Any) -> float:
    if isinstance(x, list):
        return max((_scale(v) for v in x), default=0.0)
    return abs(float(x)) if isinstance(x, (int, float)) else 0.0


@pytest.mark.parametrize("case", golden_sim.CASES, ids=golden_sim.case_id)
def test_lockstep_run_matches_the_golden_figures(case: Any) -> None:
    want = GOLDEN[golden_sim.case_id(case)]
    got = json.loads(json.dumps(golden_sim.run_case(case)))  # the fixture's JSON types
    problems: list[str] = []
    _diff("metrics", got["metrics"], want["metrics"], problems)
    for name, w in want["trajectory"].items():
        g = got["trajectory"][name]
        scale = _scale(w["samples"])
        _diff(f"{name}.samples", g["samples"], w["samples"], problems, scale)
        _diff(f"{name}.sum", g["sum"], w["sum"], problems, w["sum_abs"])
        _diff(f"{name}.sum_abs", g["sum_abs"], w["sum_abs"], problems)
        _diff(f"{name}.n", g["n"], w["n"], problems)
    assert not problems, "\n".join(problems[:20])
