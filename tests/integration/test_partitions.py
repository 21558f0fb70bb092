"""Partitions (issue 13, part 1): a signed direct pair in two network namespaces joined by a veth
(tests/integration/test_two_hosts.py's test bed), the link taken down and up with ``ip link``:
outages of 0.5 s and 3 s (CI), 30 s (slow) and a flapping link (down/up every 0.5 s for 10 s).
Each site records (``--record``: the state, torque, port energy and applied packet's sender time
of every tick); measured per outage and side: time from link down to safe hold, from link up to
coupled again, the largest torque step in the second after the resume (beside the largest in
the second before the outage), the recorder's largest queue, the wave law's channel energy
(≥ 0 throughout), and the age of the packets applied after the resume (none sent before the
outage began). Zenoh reconnects by itself: a 0.5 s or 3 s outage is shorter than the lease
(10 s), so the TCP link survives; a 30 s one closes the session and the local's connect retry
(every 1 s → 4 s by default) opens a new one.

Flapping rule: a site enters safe hold only after the watchdog timeout without a packet and
leaves it only on a fresh packet (then ramps over ``resume_ramp_s``), so two hold entries are at
least the watchdog timeout apart, whatever the flapping: the state machine changes at most twice
per timeout. (Over TCP a hold can follow a resume within the same up-phase: after the link
comes back, TCP's retransmission back-off can leave a second gap longer than the watchdog; the
counts per outage are printed.)"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet.metrics import align_on_local
from teleopnet.process import free_tcp_port
from teleopnet.recording.reader import read_recording

from .conftest import Procs, unique_session
from .test_two_hosts import NetnsPair, _ip
from .test_two_hosts import netns_pair as netns_pair  # the two namespaces and their veth

pytestmark = pytest.mark.integration

CONTROLLER = "scattering-tracking"  # a wave law (channel energy) with position tracking
#: the passive reconstruction for a jittery link: after a link-up TCP delivers packets in clumps,
#: and ``zero`` repeats a wave between them within ``wave_hold_s`` (the receiver's sample-and-
#: hold of the delayed wave, as the constant-delay schemes see a varying delay: not passive,
#: tests/test_flapping_energy.py); ``energy-bounded`` repeats it only within the received energy
WAVE_LOSS = "energy-bounded"
LEAD_S = 3.0  # coupled before the first outage
WATCHDOG_S = 0.1  # the scenario's [safety] watchdog_timeout_s
TAIL_S = 6.0  # after the last link-up (the 30-s outage's reconnect takes up to ~4 s)


SCENARIO = """name = "partition"
duration_s = 60.0
controller = "scattering-tracking"
[human]
profile = "sine"
amplitude_rad = [0.4, 0.3]
freq_hz = 0.4
[channel.local_to_remote]
delay = { model = "constant", delay_s = 0.0 }
[channel.remote_to_local]
delay = { model = "constant", delay_s = 0.0 }
[safety]
watchdog_timeout_s = 0.1
"""


def _side(path: Path) -> dict[str, Any]:
    rec = read_recording(path)
    side = rec.run["side"]
    msgs = rec.topic(f"/{side}/tick")
    t0 = rec.run["t0_mono_ns"] / 1e9
    return {
        "t0": t0,
        "t": t0 + np.array([m["t_s"] for m in msgs]),
        "state": np.array([m["state"] for m in msgs]),
        "tau": np.array([m["tau"] for m in msgs]),
        "dq": np.array([m["dq"] for m in msgs]),
        "E_port": np.array([m["E_port_J"] for m in msgs]),
        "peer_t": np.array([np.nan if m["peer_t_send_s"] is None else m["peer_t_send_s"]
                            for m in msgs]),
        "summary": rec.summary,
    }


def run_outages(pair: NetnsPair, procs: Procs, tmp: Path, outages: list[tuple[float, float]]
                ) -> dict[str, Any]:
    """Run the pair; ``outages``: (down, up) seconds after the coupling began. Returns both
    sides' recordings and the outages on CLOCK_MONOTONIC (s)."""
    session = unique_session("part")
    port = free_tcp_port()
    key = tmp / "teleop.key"
    key.write_text("8d6f0c5b1e2a4f7a9c3b5d7e9f1a2b3c4d5e6f708192a3b4c5d6e7f8091a2b3c\n")
    key.chmod(0o600)
    scenario = tmp / "partition.toml"  # a sine-moving human: torques change all the time
    scenario.write_text(SCENARIO)
    site = ["--session", session, "--scenario", str(scenario), "--controller", CONTROLLER,
            "--telemetry-hz", "0", "--direct", "--key-file", str(key), "--wave-loss", WAVE_LOSS]
    procs.start("teleop-remote", "sites.remote",
                [*site, "--listen", f"tcp/0.0.0.0:{port}", "--record", str(tmp / "remote.mcap")],
                prefix=pair.exec_prefix(0))
    procs.start("teleop-local", "sites.local",
                [*site, "--connect", f"tcp/{pair.addr[0]}:{port}", "--wait-peer", "15",
                 "--record", str(tmp / "local.mcap")], prefix=pair.exec_prefix(1))
    t0 = time.monotonic()
    events: list[tuple[float, float]] = []
    dev = pair.dev[1]
    try:
        for down, up in outages:
            time.sleep(max(0.0, t0 + LEAD_S + down - time.monotonic()))
            d = time.monotonic()
            assert _ip("-n", pair.ns[1], "link", "set", dev, "down").returncode == 0
            time.sleep(max(0.0, t0 + LEAD_S + up - time.monotonic()))
            u = time.monotonic()
            assert _ip("-n", pair.ns[1], "link", "set", dev, "up").returncode == 0
            events.append((d, u))
        time.sleep(TAIL_S)
    finally:
        _ip("-n", pair.ns[1], "link", "set", dev, "up")
        codes = procs.stop()
    assert set(codes.values()) == {0}, codes
    out = {"local": _side(tmp / "local.mcap"), "remote": _side(tmp / "remote.mcap"),
           "events": events}
    for p in procs.procs:  # the exit summaries (with the recorder's statistics)
        out[p.name.removeprefix("teleop-")]["summary"] = p.summary
    return out


def first(t: np.ndarray, mask: np.ndarray, after: float) -> float | None:
    idx = np.nonzero(mask & (t >= after))[0]
    return float(t[idx[0]]) if idx.size else None


def _step(tau: np.ndarray, m: np.ndarray) -> float:
    """The largest per-tick torque change over the ticks in ``m`` (N·m)."""
    return float(np.abs(np.diff(tau[m], axis=0)).max()) if m.sum() > 1 else float("nan")


def measure(r: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for i, (d, u) in enumerate(r["events"]):
        for side, peer in (("local", "remote"), ("remote", "local")):
            s = r[side]
            t, st = s["t"], s["state"]
            hold = first(t, st == 2, d)
            back = first(t, st == 1, max(u, hold or u))
            sent_abs = r[peer]["t0"] + s["peer_t"]  # the applied packet, on CLOCK_MONOTONIC
            after = t >= (back if back is not None else np.inf)
            win = after & (t < (back or np.inf) + 1.0)
            before = (t >= d - 1.0) & (t < d)
            rows.append({
                "outage": i, "side": side, "length_s": u - d,
                "to_hold_s": None if hold is None else hold - d,
                "up_to_coupled_s": None if back is None else back - u,
                "torque_step_resume_Nm": _step(s["tau"], win),
                "torque_step_before_Nm": _step(s["tau"], before),
                "oldest_applied_after_resume_sent_after_down_s":
                    float(np.nanmin(sent_abs[after]) - d) if after.any() else None,
            })
    return rows


def check_common(r: dict[str, Any], passive: bool = True) -> dict[str, Any]:
    loc, rem = r["local"], r["remote"]
    al = align_on_local(loc["t"], rem["t"], E_port=rem["E_port"])
    assert al is not None
    m, _, ra = al
    E = (loc["E_port"][m] - loc["E_port"][m][0]) - (ra["E_port"] - ra["E_port"][0])
    qmax = {s: int(r[s]["summary"]["recorder"]["max_queue"]) for s in ("local", "remote")}
    vmax = max(float(np.abs(r[s]["dq"]).max()) for s in ("local", "remote"))
    if passive:  # the channel stayed passive (to the 1e-4 J of lining up two sites' logs by
        assert E.min() >= -1e-4, E.min()  # linear interpolation: -3.5e-6 J seen at a start)
    assert vmax < 10.0  # bounded
    assert all(v < 1000 for v in qmax.values()), qmax  # the recorder queue never grew
    return {"channel_energy_min_J": float(E.min()), "recorder_max_queue": qmax,
            "max_abs_dq": vmax}


def report(name: str, rows: list[dict[str, Any]], common: dict[str, Any]) -> None:
    print(f"\n{name} (load {os.getloadavg()[0]:.1f}): {common}")
    for x in rows:
        f = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in x.items()}
        print(f"  {f}")


@pytest.mark.parametrize("lengths", [
    pytest.param((0.5, 3.0), id="0.5s-3s"),
    pytest.param((30.0,), id="30s", marks=pytest.mark.slow),
])
def test_outages(netns_pair: NetnsPair, procs: Procs, tmp_path: Path,
                 lengths: tuple[float, ...]) -> None:
    outages, at = [], 0.0
    for n in lengths:
        outages.append((at, at + n))
        at += n + 4.0
    r = run_outages(netns_pair, procs, tmp_path, outages)
    rows = measure(r)
    report(f"outages {lengths}", rows, {})
    common = check_common(r)
    report(f"outages {lengths}", [], common)
    for x in rows:
        assert x["to_hold_s"] is not None, x  # each site held ...
        assert x["up_to_coupled_s"] is not None, x  # ... and coupled again by itself
        # nothing sent before the link went down is applied after the resume
        assert x["oldest_applied_after_resume_sent_after_down_s"] >= 0.0, x


def test_flapping_link(netns_pair: NetnsPair, procs: Procs, tmp_path: Path) -> None:
    outages = [(k * 1.0, k * 1.0 + 0.5) for k in range(10)]  # down 0.5 s, up 0.5 s, 10 s
    r = run_outages(netns_pair, procs, tmp_path, outages)
    # the channel stays passive through the holds and resumes too: they change the torque, not
    # the waves (25) is made of (with ``zero`` a wave repeated between the clumped arrivals after
    # a link-up drove it to -0.15 J at load 23-30: see WAVE_LOSS)
    common = check_common(r)
    t_end = r["events"][-1][1]
    counts = {}
    for side in ("local", "remote"):
        s = r[side]
        w = (s["t"] >= r["events"][0][0]) & (s["t"] <= t_end + 1.0)
        st, tt = s["state"][w], s["t"][w]
        entries = tt[1:][(st[1:] == 2) & (st[:-1] != 2)]
        resumes = int(np.sum((st[1:] == 1) & (st[:-1] == 2)))
        gap = float(np.diff(entries).min()) if entries.size > 1 else None
        counts[side] = {"holds": int(entries.size), "resumes": resumes,
                        "outages": len(outages), "closest_hold_entries_s": gap}
        assert entries.size >= 1 and entries.size - resumes in (0, 1), (side, counts[side])
        assert gap is None or gap >= WATCHDOG_S - 0.002, (side, counts[side])
        assert s["state"][-1] == 1  # coupled at the end
    report("flapping (10 × 0.5 s down / 0.5 s up)", [counts], common)
