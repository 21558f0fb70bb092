"""A rogue Zenoh peer on the same network (issue 6, items 3-5): without the key it floods the
remote's incoming key with well-formed but unsigned packets commanding a large motion, and
replays captured genuine (signed) packets. With ``--key-file`` the remote arm moves no more than
the genuine local commands and the rejection counters show the flood; the same flood without a
key takes the arm over (the control case: the test can fail). Sessions of different names on one
network never mix."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet import transport
from teleopnet.packet import Packet
from teleopnet.wire import encode

from ._faults import Hub, key_file, load_log, publisher, site_args, summary_of

pytestmark = pytest.mark.integration

TARGET = np.array([-2.5, 2.5])  # what the rogue commands (push-release starts at [0.3, 0.4])
FLOOD_S = 3.0


def rogue_payload() -> dict[str, np.ndarray]:
    return {"q": TARGET.copy(), "dq": np.zeros(2)}  # pd+d's local payload


def flood(hub: Hub, key: str, duration_s: float, per_ms: int, session: str,
          replays: list[bytes]) -> dict[str, int]:
    """Publish unsigned packets (and the captured ``replays``) on ``key`` for a while."""
    pub = publisher(hub.zs, key)
    epoch = time.time_ns()  # newer than the genuine local's: it would win without a key
    n = r = 0
    t0 = time.monotonic()
    try:
        while (el := time.monotonic() - t0) < duration_s:
            for _ in range(per_ms):
                pub.put(encode(Packet(n, 100.0 + el, rogue_payload()), session, "local", epoch))
                n += 1
            if replays:
                pub.put(replays[r % len(replays)])
                r += 1
            time.sleep(0.001)
    finally:
        transport.close_quietly(pub)
    return {"unsigned": n, "replays": r}


def displacement(q: np.ndarray) -> float:
    return float(np.abs(q - q[0]).max())


@pytest.mark.parametrize("with_key", [True, False])
def test_rogue_flood_cannot_move_the_remote_arm(with_key: bool, procs: Any,
                                                tmp_path: Path) -> None:
    session = f"rogue-{int(with_key)}-{os.getpid()}"
    hub = Hub(session)
    captured: list[bytes] = []
    capturing = threading.Event()
    capturing.set()
    try:
        auth = ["--key-file", key_file(tmp_path)] if with_key else []

        def grab(sample: Any) -> None:
            if capturing.is_set() and len(captured) < 500:
                captured.append(sample.payload.to_bytes())

        hub.ents.append(hub.zs.declare_subscriber(transport.out_key(session, "local"), grab))
        procs.start("remote", "sites.remote", site_args(
            session, hub, "--direct", "--telemetry-hz", "0", "--log",
            str(tmp_path / "remote.npz"), *auth))
        procs.start("local", "sites.local", site_args(
            session, hub, "--direct", "--telemetry-hz", "0", "--wait-peer", "15", "--log",
            str(tmp_path / "local.npz"), *auth))
        t_end = time.monotonic() + 10
        while len(captured) < 500 and time.monotonic() < t_end:
            time.sleep(0.05)
        capturing.clear()
        assert len(captured) >= 100, "no genuine packets seen on the network"
        sent = flood(hub, transport.out_key(session, "local"), FLOOD_S, 4, session,
                     captured if with_key else [])
        time.sleep(0.5)
    finally:
        codes = procs.stop()
        hub.close()
    assert codes == {"remote": 0, "local": 0}
    rs, ls = summary_of(procs.procs[0]), summary_of(procs.procs[1])
    rem, loc = load_log(tmp_path / "remote.npz"), load_log(tmp_path / "local.npz")
    d_r, d_l = displacement(rem["q"]), displacement(loc["q"])
    closest = float(np.abs(rem["q"] - TARGET).max(axis=1).min())
    by = rs["rejected_by_reason"]
    print(f"key={with_key}: flood {sent}, remote rejected {by}, accepted {rs['received']} of "
          f"{ls['sent']} genuine; displacement remote {d_r:.3f} rad, local {d_l:.3f} rad")
    if with_key:
        # the flood reached the decoder and was counted (Zenoh drops part of a flood on the
        # way: congestion control DROP, the 64-sample ring; how much depends on the load)
        assert by.get("bad_tag", 0) >= 0.3 * sent["unsigned"] and by["bad_tag"] >= 1000
        assert by.get("replay", 0) + by.get("old_seq", 0) >= 100
        # (stale_nonce: the local's first packets, before it saw the remote's nonce token)
        assert set(by) <= {"bad_tag", "replay", "old_seq", "stale_nonce"}
        assert by.get("stale_nonce", 0) < 100
        # no replay was accepted (each genuine packet at most once) and the local still drives
        assert 0.8 * ls["sent"] <= rs["received"] <= ls["sent"]
        assert d_r <= d_l + 0.05  # no farther than the local commands
        assert closest > 2.0  # nowhere near the rogue's target
    else:
        assert closest < 1.0  # the rogue took the arm over (and, through it, the local's)
        assert by.get("old_epoch", 0) > 100  # the genuine packets lost to the rogue's epoch


def test_sessions_of_different_names_never_mix(procs: Any, tmp_path: Path) -> None:
    """Two pairs on one Zenoh network (different controllers: a mixed packet would not even
    decode), plus a peer putting packets that name session B on A's key."""
    a, b = f"mixA-{os.getpid()}", f"mixB-{os.getpid()}"
    hub = Hub(a)
    try:
        for name, ctl in ((a, "pd+d"), (b, "scattering")):
            common = ["--direct", "--telemetry-hz", "0", "--controller", ctl]
            procs.start(f"remote-{name}", "sites.remote", site_args(name, hub, *common))
            procs.start(f"local-{name}", "sites.local",
                        site_args(name, hub, *common, "--wait-peer", "15"))
        time.sleep(0.5)
        pub = publisher(hub.zs, transport.out_key(a, "local"))
        try:
            for k in range(300):  # well-formed for A's controller, but of session B
                pub.put(encode(Packet(k, 50.0 + k * 1e-3, rogue_payload()), b, "local"))
                time.sleep(0.001)
        finally:
            transport.close_quietly(pub)
        time.sleep(0.5)
    finally:
        procs.stop()
        hub.close()
    s = {p.name: summary_of(p) for p in procs.procs}
    ra, la, rb, lb = (s[f"{x}-{n}"] for n in (a, b) for x in ("remote", "local"))
    assert set(ra["rejected_by_reason"]) == {"session"} and ra["rejected"] >= 50
    assert rb["rejected"] == 0 and la["rejected"] == 0 and lb["rejected"] == 0
    for r, loc in ((ra, la), (rb, lb)):
        # (the remote starts first: the local hears it for its whole run)
        assert r["received"] >= 0.8 * loc["sent"] and loc["received"] >= 0.8 * loc["sent"]
        assert r["controller"] == loc["controller"]
