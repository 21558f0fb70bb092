"""Benchmark of ``teleopnet.delay_rate``: µs per update and the RMS errors on the test profiles.

Run: ``python tests/bench/bench_delay_rate.py`` (not collected by pytest). The packet streams are
the ones ``tests/test_delay_rate.py`` generates (1 kHz, ±1 ms jitter, 5 % Gilbert–Elliott loss,
delay ``0.1 + 0.05 sin(2π·0.5·t_s)`` by send time), scored every 1 ms after a 1 s warm-up.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from teleopnet.delay_rate import DelayRateConfig, DelayRateEstimator

_TESTS = Path(__file__).resolve().parents[1] / "test_delay_rate.py"
_spec = importlib.util.spec_from_file_location("_delay_rate_streams", _TESTS)
assert _spec is not None and _spec.loader is not None
T = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = T
_spec.loader.exec_module(T)


def us_per_call(n_rounds: int = 5) -> tuple[float, float]:
    s = T.make_stream(1, 10.0)
    tr, tx = s.t_recv.tolist(), s.t_send.tolist()
    pairs = list(zip(tr, tx, strict=True))
    best_u = best_ug = float("inf")
    for _ in range(n_rounds):
        e = DelayRateEstimator()
        upd = e.update
        t0 = time.perf_counter()
        for a, b in pairs:
            upd(a, b)
        best_u = min(best_u, time.perf_counter() - t0)
        e = DelayRateEstimator()
        upd, gam = e.update, e.gamma
        t0 = time.perf_counter()
        for a, b in pairs:
            upd(a, b)
            gam(a)
        best_ug = min(best_ug, time.perf_counter() - t0)
    return best_u / len(pairs) * 1e6, best_ug / len(pairs) * 1e6


def rms(cfg: DelayRateConfig, seeds: range, **kw: object) -> tuple[float, float]:
    """Mean RMS and worst peak error over the seeds."""
    rs, peaks = [], []
    for seed in seeds:
        s = T.make_stream(seed, 10.0, **kw)
        r = T.run_ticks(DelayRateEstimator(cfg), s, 10.0)
        truth = T.true_tdot_sin(r.ticks)
        m = r.ticks >= T.WARMUP_S
        rs.append(T.rms_error(r, truth))
        peaks.append(float(np.abs(r.tdot[m] - truth[m]).max()))
    return float(np.mean(rs)), float(np.max(peaks))


def main() -> None:
    u, ug = us_per_call()
    print(f"update: {u:.2f} µs/call; update + gamma(t): {ug:.2f} µs/call (CPython "
          f"{sys.version.split()[0]})")
    seeds = range(5)
    profiles: list[tuple[str, dict[str, object]]] = [
        ("FIFO, jitter ±1 ms, 5 % GE loss", {}),
        ("+ reordering, 1 % late ≤10 ms, 1 % dup", {"reorder": True, "dup": 0.01, "late": 0.01}),
        ("+ sender clock offset 12345.678 s", {"send_offset_s": 12345.678}),
    ]
    configs = [
        ("default (quadratic, 0.2 s)", DelayRateConfig()),
        ("quadratic, 0.15 s", DelayRateConfig(window_s=0.15)),
        ("line fit, 0.1 s (baseline)", DelayRateConfig(window_s=0.1, quad_span_frac=1.0)),
    ]
    for pname, kw in profiles:
        for cname, cfg in configs:
            m, p = rms(cfg, seeds, **kw)
            print(f"{pname:42s} {cname:28s} RMS {m:.4f}  peak {p:.4f}")
    for cname, cfg in [("default (γ ≤ 1)", DelayRateConfig()),
                       ("gamma_max = 1.5", DelayRateConfig(gamma_max=1.5))]:
        ratio, worst = T._wave_energy(cfg, seed=21)
        print(f"energy {cname:18s}: out/in {ratio:.4f}, lowest storage {worst:+.4f} |s|²·s")


if __name__ == "__main__":
    main()
