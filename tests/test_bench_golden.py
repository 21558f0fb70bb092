"""The performance work changes no figure: every metric and trajectory of the golden lockstep runs
(``tests/bench/golden_sim.py``, captured before the optimisations) is reproduced to 1e-12 of its
scale: a trajectory value relative to the largest magnitude of its array, a metric relative to
the larger of its own magnitude and the scale of the quantity it measures (``METRIC_SCALE``).

Why a metric needs its quantity's scale: several metrics are round-off-sized by construction
(``channel_energy_beyond_flight_min`` is 0 up to round-off on a lossless constant delay;
``dissipation_excess_max`` is a difference of energies of ~1 J). Their last bits follow the
BLAS kernel that NumPy's OpenBLAS picks for the CPU (``np.dot`` of the wave and port vectors):
the SkylakeX kernel and the Haswell/Zen ones (``OPENBLAS_CORETYPE=Haswell``, or a CPU without
AVX-512) give -2.30e-15 J against -2.53e-15 J on scattering/push-release, a 2e-16 J difference
that is 1e-11 of the value itself but 1e-16 of the run's energy. Compared against the energy's
scale they are reproduced on either kernel, while a real change (the RK4 step × (1 + 1e-11))
still moves the trajectories and the energy metrics past the floor."""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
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


#: metric → the trajectory arrays whose magnitude is the scale of what it measures (J, rad,
#: rad/s, N·m); a metric not named here is compared relative to its own magnitude
METRIC_SCALE: dict[str, tuple[str, ...]] = {
    "channel_energy_min": ("E", "E_flight", "dV"),
    "channel_energy_beyond_flight_min": ("E", "E_flight", "dV"),
    "lyapunov_increase_max": ("E", "E_flight", "dV"),
    "lyapunov_rise_max": ("E", "E_flight", "dV"),
    "dissipation_excess_max": ("E", "E_flight", "dV"),
    "final_position_error": ("q_l", "q_r"),
    "rms_position_error": ("q_l", "q_r"),
    "final_velocity_norm": ("dq_l", "dq_r"),
    "max_abs_torque": ("tau_l", "tau_r"),
    "tdot_rms_error": ("tdot_l_true", "tdot_r_true", "tdot_l_est", "tdot_r_est"),
}


def metric_problems(got: dict[str, Any], want: dict[str, Any]) -> list[str]:
    """Each metric of ``got`` against the golden ``want`` (a case's whole record), to 1e-12 of
    the larger of its magnitude and its quantity's scale in the golden trajectory."""
    problems: list[str] = []
    for key in sorted(set(got["metrics"]) | set(want["metrics"])):
        if key not in got["metrics"] or key not in want["metrics"]:
            problems.append(f"metrics.{key}: present on one side only")
            continue
        scale = max((_scale(want["trajectory"][name]["samples"])
                     for name in METRIC_SCALE.get(key, ())), default=0.0)
        _diff(f"metrics.{key}", got["metrics"][key], want["metrics"][key], problems, scale)
    return problems


@pytest.mark.parametrize("case", golden_sim.CASES, ids=golden_sim.case_id)
def test_lockstep_run_matches_the_golden_figures(case: Any) -> None:
    want = GOLDEN[golden_sim.case_id(case)]
    got = json.loads(json.dumps(golden_sim.run_case(case)))  # the fixture's JSON types
    problems = metric_problems(got, want)
    for name, w in want["trajectory"].items():
        g = got["trajectory"][name]
        scale = _scale(w["samples"])
        _diff(f"{name}.samples", g["samples"], w["samples"], problems, scale)
        _diff(f"{name}.sum", g["sum"], w["sum"], problems, w["sum_abs"])
        _diff(f"{name}.sum_abs", g["sum_abs"], w["sum_abs"], problems)
        _diff(f"{name}.n", g["n"], w["n"], problems)
    assert not problems, "\n".join(problems[:20])


_OTHER_KERNEL = """
import json, sys
sys.path.insert(0, sys.argv[1])
import golden_sim, test_bench_golden as t
bad = []
for case in golden_sim.CASES:
    if case[0].startswith("scattering") and case[1] == "push-release":
        got = json.loads(json.dumps(golden_sim.run_case(case)))
        bad += t.metric_problems(got, t.GOLDEN[golden_sim.case_id(case)])
print(json.dumps(bad))
"""


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="an x86 BLAS kernel")
def test_golden_metrics_hold_on_the_other_blas_kernel() -> None:
    """The cases whose metrics are round-off-sized, under OpenBLAS's Haswell kernel (what a CPU
    without AVX-512, or ``OPENBLAS_CORETYPE=Haswell``, runs): the same figures to the floor."""
    here = Path(__file__).parent
    env = {**os.environ, "OPENBLAS_CORETYPE": "Haswell"}
    out = subprocess.run([sys.executable, "-c", _OTHER_KERNEL, str(here / "bench")],
                         capture_output=True, text=True, env=env, cwd=here, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.splitlines()[-1]) == []
