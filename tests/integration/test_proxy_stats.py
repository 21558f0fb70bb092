"""The real ``teleop-netem`` proxy's impairment statistics against their parameters.

A synthetic publisher in this process drives the proxy with well-formed packets
(``wire.encode``) at 3 kHz per direction for ~6 s (~18 000 packets each way), and a
subscriber here receives what it releases. The scenario (a TOML file written here) sets:

- local → remote: uniform delay 20 ms ± 10 ms, Gilbert–Elliott loss (rate 0.1, mean burst 5),
  release in due order (``arrival``);
- remote → local: Pareto delay (5 ms + 2 ms·Lomax(2.5), capped at 45 ms), Bernoulli loss 0.03.

Tolerances: loss rates within 4 σ (Bernoulli σ = √(p(1−p)/n); Gilbert–Elliott σ from the
chain's correlation, ``_analysis.ge_rate_sigma``); mean burst length within 4 standard errors
of 5 (bursts are geometric: sd √20 ≈ 4.5 packets) and the fraction of one-packet bursts within
4 σ of ``p_bg`` = 0.2; the drawn delays' Kolmogorov–Smirnov distance to the model's CDF below
the 99.9 % critical value 1.95/√n; the delays the proxy actually imposed (publication − arrival)
are the drawn ones plus the release error, whose median is ≤ 1 ms and 99th percentile ≤ 10 ms
(measured 0.1 ms and 1–4 ms on this 2-core VM at load 5–9: the proxy runs with the normal
scheduler; `teleop bench rt` measures it), so their mean is the model's within 2 ms; at
most 0.5 % of what the proxy released while this subscriber listened is missing here (its
Zenoh transmit queue can overflow during stalls of this loaded machine).
"""

from __future__ import annotations

import math
import threading
import time
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
import zenoh

from netem.delay import ParetoDelay, UniformDelay
from netem.loss import BernoulliLoss, GilbertElliottLoss
from teleopnet import transport
from teleopnet.packet import Packet
from teleopnet.process import free_tcp_port
from teleopnet.scenario import load_scenario
from teleopnet.wire import encode, peek_header

from ._analysis import ge_rate_sigma, runs_of_true
from ._baseline import LATE_SHARE_MAX
from .conftest import Procs, unique_session

pytestmark = pytest.mark.integration

RATE_HZ = 3000  # per direction
DURATION_S = 6.0
CHANNEL = {
    "local_to_remote": {
        "delay": {"model": "uniform", "delay_s": 0.020, "jitter_s": 0.010},
        "loss": {"model": "gilbert-elliott", "rate": 0.1, "mean_burst": 5.0},
        "order": "arrival",
    },
    "remote_to_local": {
        "delay": {"model": "pareto", "delay_s": 0.005, "shape": 2.5, "scale_s": 0.002},
        "loss": {"model": "bernoulli", "p": 0.03},
        "order": "arrival",
    },
}


def _scenario_file(tmp: Path) -> Path:
    src = resources.files("teleopnet") / "scenarios" / "push-release.toml"
    doc: dict[str, Any] = tomllib.loads(src.read_text(encoding="utf-8"))
    doc["name"] = "proxy-stats"
    doc["channel"] = CHANNEL
    p = tmp / "proxy-stats.toml"
    p.write_bytes(tomli_w.dumps(doc).encode())
    return p


def _ks(x: np.ndarray, cdf: Any) -> float:
    x = np.sort(x)
    n = x.size
    F = np.array([cdf(v) for v in x])
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - F), np.max(F - (i - 1) / n)))


def _drive(session: str, endpoint: str, n_per_dir: int
           ) -> tuple[dict[str, list[tuple[int, float]]], np.ndarray]:
    """Publish ``n_per_dir`` packets per direction at RATE_HZ; return what came back (per
    receiving side, (seq, arrival monotonic s)) and how late this driver's own sleeps woke
    (s): the machine's timer latency in the same run."""
    cfg = transport.zenoh_config([], [endpoint])
    # bursts of RATE_HZ/1000 puts per ms: the largest real-time queue, as the proxy has
    cfg.insert_json5("transport/link/tx/queue/size/real_time", "16")
    zs = transport.open_session(cfg)
    got: dict[str, list[tuple[int, float]]] = {"local": [], "remote": []}
    woke: list[float] = []  # how late this driver's sleeps to its schedule woke (s)
    lock = threading.Lock()
    ents: list[Any] = []
    try:
        for side in ("local", "remote"):
            def cb(sample: Any, side: str = side) -> None:
                t = time.monotonic()
                _, _, seq, _ = peek_header(sample.payload.to_bytes())
                with lock:
                    got[side].append((seq, t))
            ents.append(zs.declare_subscriber(transport.in_key(session, side),
                                              zenoh.handlers.Callback(cb, indirect=False)))
        # congestion BLOCK: this driver must not lose packets before the proxy on a loaded
        # machine (it is the proxy's statistics that are measured, over what it saw)
        qos = {**transport.CONTROL_QOS, "congestion_control": zenoh.CongestionControl.BLOCK}
        pubs = {side: zs.declare_publisher(transport.out_key(session, side), **qos)
                for side in ("local", "remote")}
        ents += list(pubs.values())
        t_end = time.monotonic() + 15.0
        while not all(p.matching_status.matching for p in pubs.values()):
            assert time.monotonic() < t_end, "the proxy never subscribed"
            time.sleep(0.01)
        time.sleep(0.3)  # the proxy's publishers reach our subscribers (no matching status)
        q = {"q": np.array([0.1, -0.2])}
        per_ms = RATE_HZ // 1000
        t0 = time.monotonic()
        seq = 0
        while seq < n_per_dir:
            for _ in range(per_ms):
                t = time.monotonic() - t0
                for side, pub in pubs.items():
                    pub.put(encode(Packet(seq, t, q), session, side))
                seq += 1
            nxt = t0 + seq / RATE_HZ
            rem = nxt - time.monotonic()
            if rem > 0:
                time.sleep(rem)
                # this machine's timer latency in this run (the baseline of the release error)
                woke.append(time.monotonic() - nxt)
        # the longest delay is 45 ms; wait until the releases have stopped coming (a stall of
        # this machine can hold the last packets in the publisher's queue or the proxy), so
        # that what the proxy is asked to release has been released before it is stopped
        time.sleep(0.2)
        quiet_s, t_end = 0.3, time.monotonic() + 10.0
        last, t_change = -1, time.monotonic()
        while time.monotonic() < t_end:
            with lock:
                count = len(got["local"]) + len(got["remote"])
            if count != last:
                last, t_change = count, time.monotonic()
            elif time.monotonic() - t_change >= quiet_s:
                break
            time.sleep(0.02)
    finally:
        transport.close_quietly(*ents, zs)
    return got, np.array(woke)


def test_proxy_impairment_statistics(procs: Procs, tmp_path: Path) -> None:
    session = unique_session("stats")
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    gt_path = tmp_path / "gt.npz"
    proxy = procs.start("teleop-netem", "netem.proxy", [
        "--scenario", str(_scenario_file(tmp_path)), "--session", session,
        "--listen", endpoint, "--seed", "7", "--ground-truth", str(gt_path)])
    n = round(RATE_HZ * DURATION_S)
    got, late = _drive(session, endpoint, n)
    t_stop = time.monotonic()  # CLOCK_MONOTONIC: the proxy's ground-truth clock too
    codes = procs.stop()
    assert codes == {"teleop-netem": 0}, proxy.stderr_tail()
    with np.load(gt_path) as f:
        gt = {k: f[k] for k in f.files}
    sc = load_scenario(str(tmp_path / "proxy-stats.toml"))
    specs = {"local_to_remote": sc.local_to_remote, "remote_to_local": sc.remote_to_local}

    for name, spec in specs.items():
        dropped = gt[f"{name}_dropped"]
        m = dropped.size
        # the proxy saw most of what we sent (our best-effort, drop-on-congestion publisher
        # may lose some on this loaded machine; the statistics are over what it saw)
        # (on a loaded 2-core machine the proxy, CPU-starved, also overwrites the oldest of
        # its receive ring: 56 % seen at load 2 beside this 6 000 packets/s driver)
        assert m >= 0.5 * n, (name, m)
        rate = float(dropped.mean())
        loss = spec.loss
        if isinstance(loss, GilbertElliottLoss):
            sigma = ge_rate_sigma(loss, m)
            bursts = runs_of_true(dropped)
            assert bursts.size > 150
            sd = math.sqrt((1 - loss.p_bg) / loss.p_bg**2)
            assert abs(bursts.mean() - 1 / loss.p_bg) <= 4 * sd / math.sqrt(bursts.size), (
                name, bursts.mean())
            ones = float((bursts == 1).mean())
            s1 = math.sqrt(loss.p_bg * (1 - loss.p_bg) / bursts.size)
            assert abs(ones - loss.p_bg) <= 4 * s1, (name, ones)
            print(f"{name}: {bursts.size} bursts, mean length {bursts.mean():.2f} (want "
                  f"{1 / loss.p_bg:g}), one-packet bursts {ones:.3f} (want {loss.p_bg:g})")
        else:
            assert isinstance(loss, BernoulliLoss)
            sigma = math.sqrt(loss.p * (1 - loss.p) / m)
        assert abs(rate - loss.mean_loss_rate()) <= 4 * sigma, (name, rate, sigma)

        ok = ~dropped
        drawn = gt[f"{name}_delay"][ok]
        d = spec.delay
        if isinstance(d, UniformDelay):
            lo, hi = d.delay_s - d.jitter_s, d.delay_s + d.jitter_s

            def cdf(x: float, lo: float = lo, hi: float = hi) -> float:
                return min(max((x - lo) / (hi - lo), 0.0), 1.0)
        else:
            assert isinstance(d, ParetoDelay)

            def cdf(x: float, d: ParetoDelay = d) -> float:
                return 1.0 - d.tail_probability(x)
        D = _ks(drawn, cdf)
        assert D <= 1.95 / math.sqrt(drawn.size), (name, D)
        assert abs(drawn.mean() - d.mean_s()) <= 4 * drawn.std() / math.sqrt(drawn.size)

        actual = gt[f"{name}_release_actual"][ok]
        imposed = actual - gt[f"{name}_arrival"][ok]
        err = actual - gt[f"{name}_release_scheduled"][ok]
        # everything due before the proxy was stopped was released (with 0.1 s for a stall)
        due = gt[f"{name}_release_scheduled"][ok] < t_stop - 0.1
        assert due.sum() >= 0.99 * ok.sum(), (name, int(due.sum()), int(ok.sum()))
        assert np.isfinite(actual[due]).all(), (name, int((~np.isfinite(actual[due])).sum()))
        actual, imposed, err = actual[due], imposed[due], err[due]
        # release error ≤ 1 ms p50 and 10 ms p99, plus what a sleep of this machine overran
        # by in the same run (the driver's own wake-ups: the proxy's release thread sleeps too),
        # where the machine keeps a 1 kHz schedule at all (_baseline.py)
        assert err.min() >= -1e-6, name  # never early
        late_share = float((late > 1e-3).mean()) if late.size else 0.0
        if late_share > LATE_SHARE_MAX:
            print(f"{name}: release timing not judged: this driver's sleeps woke > 1 ms late on "
                  f"{100 * late_share:.1f} % of its ticks")
            continue
        base50, base99 = (float(np.percentile(late, q)) if late.size else 0.0 for q in (50, 99))
        assert (np.median(err) <= 1e-3 + base50
                and np.percentile(err, 99) <= 10e-3 + base99), (
            name, np.median(err), np.percentile(err, 99), base50, base99)
        assert abs(imposed.mean() - d.mean_s()) <= 2e-3, name

        # what the proxy released while we listened reached us: no loss added after the proxy
        dst = name.split("_to_")[1]
        rx = got[dst]
        assert rx, name
        t_first = min(t for _, t in rx)
        seqs = gt[f"{name}_seq"][ok][due][actual > t_first + 0.01]
        missing = set(seqs.tolist()) - {s for s, _ in rx}
        # at 6 000 packets/s the proxy's transmit queue (16 batches: ~3 ms of traffic) can
        # overflow while this loaded machine stalls its Zenoh thread (measured: 0–27 packets
        # of ~16 000; 37–48 with Zenoh's default 2 batches); test_loopback checks the 1 kHz
        # case tightly
        assert len(missing) <= 0.005 * seqs.size, (name, len(missing), seqs.size)
        print(f"{name}: {m} packets, loss {rate:.4f} (want {loss.mean_loss_rate():.4f} ± "
              f"{4 * sigma:.4f}), KS {D:.4f} (limit {1.95 / math.sqrt(drawn.size):.4f}), imposed "
              f"mean {imposed.mean() * 1e3:.3f} ms (model {d.mean_s() * 1e3:.3f} ms), release "
              f"error p50 {np.median(err) * 1e6:.0f} µs p99 {np.percentile(err, 99) * 1e6:.0f} µs, "
              f"missing at receiver {len(missing)}")
