"""Replay right after the *receiver* restarts (issue 13, part 5): a rogue replays a recording of
the genuine, signed local while the remote is killed and restarted. Before the receiver nonce the
restarted remote had no epoch to compare with and accepted the replay until the local's next
genuine packet; now every packet is signed over the receiver's current nonce (a liveliness
token per run), so the replay (signed over the previous run's nonce) is ``stale_nonce`` and
never applied, and the genuine local is accepted again as soon as it has seen the new token.

To make the window certain the genuine local is paused (SIGSTOP) while the remote restarts and
the rogue replays, and resumed (SIGCONT) once the replay has demonstrably reached the new
remote: without the nonce check the restarted remote accepts the replay (the test fails)."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet import transport

from ._faults import Hub, key_file, load_log, publisher, site_args, summary_of

pytestmark = pytest.mark.integration

CAPTURE = 1500  # genuine packets recorded by the rogue (1.5 s of the local)


def test_replay_during_a_receiver_restart_is_never_applied(procs: Any, tmp_path: Path) -> None:
    session = f"replay-{os.getpid()}"
    hub = Hub(session)
    hub.watch_telemetry()
    captured: list[bytes] = []
    key = key_file(tmp_path)
    lkey = transport.out_key(session, "local")
    stop_replay = threading.Event()
    replayed = [0]

    def grab(sample: Any) -> None:
        if len(captured) < CAPTURE:
            captured.append(sample.payload.to_bytes())

    def replay() -> None:
        pub = publisher(hub.zs, lkey)
        try:
            while not stop_replay.is_set():
                pub.put(captured[replayed[0] % len(captured)])
                replayed[0] += 1
                time.sleep(0.001)
        finally:
            transport.close_quietly(pub)

    remote_args = site_args(session, hub, "--direct", "--telemetry-hz", "20", "--key-file", key,
                            "--listen", "tcp/127.0.0.1:0")
    thread = threading.Thread(target=replay, daemon=True)
    local = None
    t_cont = 0.0
    try:
        hub.ents.append(hub.zs.declare_subscriber(lkey, grab))
        procs.start("remote1", "sites.remote",
                    [*remote_args, "--log", str(tmp_path / "remote1.npz")])
        local = procs.start("local", "sites.local", site_args(
            session, hub, "--direct", "--telemetry-hz", "0", "--wait-peer", "15", "--key-file",
            key, "--log", str(tmp_path / "local.npz")))
        t_end = time.monotonic() + 20
        while len(captured) < CAPTURE and time.monotonic() < t_end:
            time.sleep(0.05)
        assert len(captured) == CAPTURE, "no genuine packets seen on the network"
        # the receiver restarts while the genuine sender is silent and the rogue replays
        os.kill(local.popen.pid, signal.SIGSTOP)
        procs.procs[0].popen.kill()
        procs.procs[0].popen.wait(10)
        thread.start()
        remote2 = procs.start("remote2", "sites.remote",
                              [*remote_args, "--log", str(tmp_path / "remote2.npz")])
        after = time.time()
        # wait until the new remote has demonstrably received (and refused) the replay
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            with hub.lock:
                rej = [m.get("rejected", 0) for m in hub.telemetry
                       if m.get("side") == "remote" and m.get("wall_unix_s", 0) >= after]
            if rej and max(rej) >= 500:
                break
            time.sleep(0.05)
        os.kill(local.popen.pid, signal.SIGCONT)
        t_cont = time.monotonic()
        t_cont_unix = time.time()
        # the genuine local is accepted again: the remote leaves safe hold / waiting
        got = hub.wait_state("remote", "running", t_cont_unix, 20.0)
        assert got is not None, "the genuine local was not accepted after the restart"
        time.sleep(0.5)
    finally:
        stop_replay.set()
        if local is not None and local.alive():
            os.kill(local.popen.pid, signal.SIGCONT)
        if thread.is_alive():
            thread.join(5)
        codes = procs.stop()
        hub.close()
    assert codes["remote2"] == 0 and codes["local"] == 0, codes
    rs = summary_of(remote2)
    by = rs["rejected_by_reason"]
    log = load_log(tmp_path / "remote2.npz")
    from teleopnet.wire import TRAILER_BYTES

    cap_seqs = {int.from_bytes(c[-TRAILER_BYTES + 24:-32], "big") for c in captured}
    acc = log["rx_seq"]
    t0 = log["meta"]["t0_mono_ns"] / 1e9
    first_ok = float(t0 + log["rx_t_recv"][0] - t_cont) if acc.size else float("nan")
    print(f"replayed {replayed[0]} packets; restarted remote rejected {by}, accepted "
          f"{acc.size} (seq {acc.min() if acc.size else None}..); first genuine packet accepted "
          f"{first_ok * 1e3:.0f} ms after SIGCONT of the local; captured seq "
          f"{min(cap_seqs)}..{max(cap_seqs)}")
    assert not set(acc.tolist()) & cap_seqs  # no replayed packet was ever applied
    assert by.get("stale_nonce", 0) >= 500  # the replay reached the decoder and was refused
    assert acc.size > 0
    assert acc.min() > max(cap_seqs)
    assert np.all(np.isfinite(log["q"]))
