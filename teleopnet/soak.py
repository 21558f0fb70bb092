"""``teleop bench soak --minutes M``: a long run of the demo pair, watched for slow failures.

It runs ``teleop demo``'s three processes (remote, proxy, local; the push-release scenario, so
100 ms each way) with ``--record`` on and a ``teleop dash`` connected, without the demo's
in-memory analysis logs (the sites' ``--log`` and the proxy's ``--ground-truth`` keep every
packet until exit: ~90 MB/h per site, ~360 MB/h in the proxy, which the first 60-minute soak
measured instead of a leak) (its screen goes nowhere:
it subscribes and renders like a user's), for ``M`` minutes, and every ``sample_s`` seconds reads
each process's resident memory (``VmRSS`` of ``/proc/<pid>/status``) and open file descriptors
(``/proc/<pid>/fd``), and the size of each recording. At the end it reports:

- **memory**: per process the RSS growth rate after the first minute (least-squares slope over
  the samples after ``warmup_s``, MB per hour) and the growth from the end of the warm-up to
  the end (MB); target ≤ 5 MB/h;
- **file descriptors**: per process the count at the end of the warm-up and the largest after
  it; target: no growth;
- **tick grid vs CLOCK_MONOTONIC**: per site, ``ticks + skipped_ticks`` against the grid
  points from the first to the last deadline (``(d_last − d_0) / P + 1`` on CLOCK_MONOTONIC:
  every grid point either ran or was counted as skipped, none lost or counted twice however long
  the run) and where the last deadline lies against the monotonic time the stop was requested
  (a drifting grid would end away from it by an amount growing with the run);
- **counters** per direction, exactly. The sender numbers its packets ``0 .. sent − 1`` (+1 per
  packet, one per tick run: a skipped tick sends nothing and uses no number; its summary's
  ``seq_next`` = ``sent``); the receiver's decoder records per epoch the lowest (``first``) and
  highest (``newest``) number it received and the numbers between them that never arrived
  (``missing``; ``wire.Decoder``, module doc). So every packet sent is in exactly one place:

      sent = first (before the receiver's first: sent before it or the proxy subscribed, or lost
             then) + delivered + rejected (by the receiver) − uncounted + missing
             + (sent − 1 − newest) (after its newest: in flight at the stop, or sent after it)

  asserted as an equality (``exact``), where ``uncounted`` are the receiver's packets that
  carry no number of their own (duplicates, packets older than its 256-number window, foreign or
  malformed ones: none from a genuine sender through this scenario's proxy, which neither
  duplicates nor reorders). The losses between the receiver's first and newest are then
  ``missing − dropped − proxy rejected``: the receive ring's (a site stalled longer than its
  64-sample Zenoh ring loses the oldest samples silently) and the network's (Zenoh's congestion
  control *drop*), reported as ``lost_on_the_way``. The edge this leaves: the proxy's impairment
  drops and rejections are counted over the whole run, not only between the receiver's first and
  newest, so a drop before the receiver's first packet or after its newest makes
  ``lost_on_the_way`` undercount the ring's losses by one (the soak's scenario, push-release,
  drops nothing, so there it is exact). It holds for one sender epoch (no restart in a soak).
  The proxy's own relations are kept as before: ``sent`` = received by the proxy + rejected by
  it + not reaching it (sent before it subscribed or after it stopped); ``received = dropped +
  released + queued at stop`` (in flight); ``released = delivered + rejected (receiver) +
  released before the receiver started, after it stopped or lost in its ring``; every residual
  ≥ 0 (``consistent``);
- **recording size** per file against a prediction: the bytes per second of the warm-up's end
  (from the size samples) extrapolated to the end; the ratio actual / predicted.

The figures are relations within one run; no absolute timing is asserted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.process import connectable, die_with_parent

__all__ = ["analyse", "channel_accounting", "run_soak"]

SCENARIO = "push-release"
TARGET_RSS_MB_PER_H = 5.0


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


class _Sampler:
    """The on_tick hook of ``run_demo``: samples every ``sample_s``; stops at ``duration_s``."""

    def __init__(self, duration_s: float, sample_s: float, rec_dir: Path, session: str,
                 endpoint: list[str]) -> None:
        self.duration_s = duration_s
        self.sample_s = sample_s
        self.rec_dir = rec_dir
        self.session = session
        self.endpoint = endpoint
        self.samples: list[dict[str, Any]] = []
        self.next_s = 0.0
        self.dash: subprocess.Popen[bytes] | None = None
        self.mono_stop_ns = 0

    def start_dash(self) -> None:
        self.dash = subprocess.Popen(
            [sys.executable, "-m", "teleopnet.dash", "--session", self.session, "--connect",
             connectable(self.endpoint[0]), "--no-screen", "--refresh-hz", "4"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=die_with_parent)

    def __call__(self, el: float, procs: list[Any]) -> bool:
        if self.dash is None and self.endpoint:
            self.start_dash()
        if el >= self.next_s:
            self.next_s += self.sample_s
            pids = {p.name: p.popen.pid for p in procs}
            if self.dash is not None:
                pids["teleop-dash"] = self.dash.pid
            self.samples.append({
                "t_s": el,
                "rss_mb": {n: _rss_mb(pid) for n, pid in pids.items()},
                "fds": {n: _fds(pid) for n, pid in pids.items()},
                "record_bytes": {f.name: f.stat().st_size
                                 for f in sorted(self.rec_dir.glob("*.mcap"))},
            })
        if el >= self.duration_s:
            self.mono_stop_ns = time.monotonic_ns()
            return False
        return True

    def stop_dash(self) -> None:
        if self.dash is not None and self.dash.poll() is None:
            self.dash.terminate()
            try:
                self.dash.wait(5)
            except subprocess.TimeoutExpired:
                self.dash.kill()
                self.dash.wait(5)


def _slope_per_h(t: np.ndarray, y: np.ndarray) -> float | None:
    ok = np.isfinite(y)
    if ok.sum() < 3 or np.ptp(t[ok]) <= 0:
        return None
    return float(np.polyfit(t[ok], y[ok], 1)[0] * 3600.0)


def analyse(samples: list[dict[str, Any]], summary: dict[str, Any], mono_stop_ns: int,
            warmup_s: float) -> dict[str, Any]:
    """The soak's figures (see the module docstring) from the samples and the demo's
    summary."""
    out: dict[str, Any] = {"warmup_s": warmup_s, "samples": len(samples), "processes": {},
                           "sites": {}, "channel": {}, "recording": {}}
    t = np.array([s["t_s"] for s in samples])
    after = t >= warmup_s
    names = sorted({n for s in samples for n in s["rss_mb"]})
    for n in names:
        rss = np.array([np.nan if s["rss_mb"].get(n) is None else s["rss_mb"][n]
                        for s in samples])
        fds = np.array([np.nan if s["fds"].get(n) is None else s["fds"][n] for s in samples])
        i0 = int(np.argmax(after)) if after.any() else len(t) - 1
        out["processes"][n] = {
            "rss_mb_start": float(rss[0]), "rss_mb_at_warmup": float(rss[i0]),
            "rss_mb_end": float(rss[-1]),
            "rss_growth_after_warmup_mb": float(np.nanmax(rss[after]) - rss[i0])
            if after.any() else None,
            "rss_slope_mb_per_h": _slope_per_h(t[after], rss[after]),
            "fds_at_warmup": float(fds[i0]), "fds_max_after_warmup":
                float(np.nanmax(fds[after])) if after.any() else None,
        }
    for side in ("local", "remote"):
        s = summary["sites"].get(side) or {}
        if not s.get("last_deadline_ns") or not s.get("rate_hz"):
            continue
        period_ns = round(1e9 / float(s["rate_hz"]))
        grid = (s["last_deadline_ns"] - s["t0_mono_ns"]) // period_ns + 1
        out["sites"][side] = {
            "ticks": s.get("ticks"), "skipped_ticks": s.get("skipped_ticks"),
            "late_ticks": s.get("late_ticks"), "grid_points": int(grid),
            "ticks_plus_skipped": (s.get("ticks") or 0) + (s.get("skipped_ticks") or 0),
            "last_tick_after_stop_ms": (s["last_deadline_ns"] - mono_stop_ns) / 1e6,
        }
    for d, ch in summary["channel"].items():
        src, dst = d.split("_to_")
        out["channel"][d] = channel_accounting(ch, summary["sites"].get(src) or {},
                                               summary["sites"].get(dst) or {})
    if samples:
        files = sorted(samples[-1]["record_bytes"])
        for f in files:
            size = np.array([s["record_bytes"].get(f, 0) for s in samples], dtype=float)
            i0 = int(np.argmax(after)) if after.any() else 0
            j0 = max(0, i0 - max(1, i0 // 2))  # the second half of the warm-up: the rate
            rate_b = (size[i0] - size[j0]) / max(t[i0] - t[j0], 1e-9)
            pred = size[i0] + rate_b * (t[-1] - t[i0])
            out["recording"][f] = {"bytes": int(size[-1]), "predicted_bytes": float(pred),
                                   "ratio": float(size[-1] / pred) if pred > 0 else None,
                                   "bytes_per_s": float(rate_b)}
    return out


def channel_accounting(ch: dict[str, Any], sender: dict[str, Any],
                       receiver: dict[str, Any]) -> dict[str, Any]:
    """One direction's counters (module doc): the demo summary's ``channel.<direction>`` and
    the two sites' entries of its ``sites``."""
    sent, prx = ch.get("sent") or 0, ch.get("proxy_received") or 0
    dropped, rel = ch.get("dropped") or 0, ch.get("proxy_released") or 0
    deliv = ch.get("delivered") or 0
    rx_rej = receiver.get("rejected") or 0
    proxy_rej = (ch.get("rejected") or 0) - rx_rej  # the demo sums the proxy's and receiver's
    # (the proxy's rejections are neither in its received nor in its released)
    res = {"not_reaching_proxy": sent - prx - proxy_rej,
           "queued_at_proxy_stop": prx - dropped - rel,
           "released_not_delivered": rel - deliv - rx_rej}
    acc = receiver.get("rx_seq") or {}
    first, newest = acc.get("first"), acc.get("newest")
    missing, uncounted = acc.get("missing") or 0, acc.get("uncounted") or 0
    out: dict[str, Any] = {
        "sent": sent, "seq_next": sender.get("seq_next"), "proxy_received": prx,
        "dropped": dropped, "proxy_rejected": proxy_rej, "released": rel, "delivered": deliv,
        "rejected": rx_rej, **res,
        # no packet counted twice or made up: every residual >= 0
        "consistent": all(0 <= v for v in res.values()),
        "first": first, "newest": newest, "missing": missing, "uncounted": uncounted,
        "earlier_epochs_recorded": acc.get("earlier_epochs_recorded"),
    }
    if first is None or newest is None:  # nothing received: every packet is "before"
        out.update(before_first=sent, after_newest=0, lost_on_the_way=None,
                   exact=deliv == 0 and rx_rej == uncounted)
        return out
    before, after = first, sent - 1 - newest
    total = before + deliv + rx_rej - uncounted + missing + after
    out.update(before_first=before, after_newest=after, accounted=total,
               lost_on_the_way=missing - dropped - proxy_rej,
               exact=(total == sent and sender.get("seq_next") == sent and after >= 0
                      and not acc.get("earlier_epochs_recorded")))
    return out


def run_soak(minutes: float, *, sample_s: float | None = None, warmup_s: float | None = None,
             keep_dir: str | None = None) -> dict[str, Any]:
    """Run the soak; returns the figures (also ``loadavg`` before and after)."""
    from teleopnet.demo import run_demo
    from teleopnet.demo_supervise import DemoOptions

    duration_s = minutes * 60.0
    warm = warmup_s if warmup_s is not None else min(60.0, duration_s / 3)
    every = sample_s if sample_s is not None else max(1.0, min(10.0, duration_s / 60))
    session = f"soak-{os.getpid()}"
    tmp = tempfile.TemporaryDirectory(prefix="teleop-soak-") if keep_dir is None else None
    base = Path(keep_dir) if keep_dir is not None else Path(tmp.name) if tmp else Path(".")
    rec_dir, log_dir = base / "record", base / "logs"
    rec_dir.mkdir(parents=True, exist_ok=True)
    log_dir.mkdir(parents=True, exist_ok=True)
    endpoint: list[str] = []
    sampler = _Sampler(duration_s, every, rec_dir, session, endpoint)
    load0 = os.getloadavg()
    try:
        o = DemoOptions(scenario=SCENARIO, duration_s=None, session=session,
                        record_dir=str(rec_dir), log_dir=str(log_dir), analysis_logs=False)
        res = run_demo(o, on_tick=sampler, on_endpoint=endpoint.append)
        sampler.stop_dash()
        out = analyse(sampler.samples, res.summary, sampler.mono_stop_ns, warm)
        out.update(minutes=minutes, exit_codes=res.exit_codes, fault=res.fault,
                   dash_exit=sampler.dash.returncode if sampler.dash else None,
                   loadavg_before=load0[0], loadavg_after=os.getloadavg()[0])
        for p in ("local", "remote", "proxy"):
            rec = rec_dir / f"{p}.mcap"
            out["recording"].setdefault(f"{p}.mcap", {})["exists"] = rec.is_file()
        return out
    finally:
        sampler.stop_dash()
        if tmp is not None:
            tmp.cleanup()


def print_soak(out: dict[str, Any]) -> None:
    """The figures as a few plain lines (``--json`` prints the object)."""
    print(f"teleop bench soak: {out['minutes']:g} min, load average {out['loadavg_before']:.1f} "
          f"→ {out['loadavg_after']:.1f}, warm-up {out['warmup_s']:g} s, {out['samples']} "
          "samples")
    for n, p in out["processes"].items():
        sl = p["rss_slope_mb_per_h"]
        print(f"  {n:<14} RSS {p['rss_mb_at_warmup']:.1f} → {p['rss_mb_end']:.1f} MB "
              f"(slope {'—' if sl is None else f'{sl:+.2f}'} MB/h, target ≤ "
              f"{TARGET_RSS_MB_PER_H:g}); fds {p['fds_at_warmup']:.0f} → max "
              f"{p['fds_max_after_warmup']}")
    for side, s in out["sites"].items():
        print(f"  {side:<14} ticks + skipped {s['ticks_plus_skipped']} = grid points "
              f"{s['grid_points']} to the last deadline (on CLOCK_MONOTONIC; last tick "
              f"{s['last_tick_after_stop_ms']:.1f} ms after the stop request); late "
              f"{s['late_ticks']}")
    for d, c in out["channel"].items():
        print(f"  {d:<14} sent {c['sent']} = before the first {c['before_first']} + delivered "
              f"{c['delivered']} + rejected {c['rejected']} − uncounted {c['uncounted']} + "
              f"missing {c['missing']} + after the newest {c['after_newest']}: "
              f"{'exact' if c['exact'] else 'NOT EXACT'}; missing = dropped {c['dropped']} + "
              f"proxy rejected {c['proxy_rejected']} + lost on the way (receive ring, network) "
              f"{c['lost_on_the_way']}; proxy: received {c['proxy_received']} = dropped + "
              f"released {c['released']} + queued {c['queued_at_proxy_stop']}, "
              f"{c['not_reaching_proxy']} sent before it subscribed or after it stopped: "
              f"{'consistent' if c['consistent'] else 'INCONSISTENT'}")
    for f, r in out["recording"].items():
        if "bytes" in r:
            print(f"  {f:<14} {r['bytes'] / 1e6:.1f} MB, predicted {r['predicted_bytes'] / 1e6:.1f}"
                  f" MB (ratio {r['ratio']:.3f})")


def cmd_soak(minutes: float, json_out: bool) -> int:
    out = run_soak(minutes)
    if json_out:
        print(json.dumps(out))
    else:
        print_soak(out)
    bad = {k: v for k, v in out["exit_codes"].items() if v != 0}
    if out["fault"] or bad:
        print(f"teleop bench soak: warning: not every process exited cleanly: {bad} "
              f"{out['fault'] or ''}", file=sys.stderr)
        return 1
    return 0
