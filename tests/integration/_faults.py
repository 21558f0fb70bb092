"""Helpers of the fault-injection integration tests (restarts, rogue publisher, Zenoh security):
a *hub* — the test's own Zenoh session, listening on a free loopback port that every process
connects to (Zenoh's gossip meshes the rest, so killing any process leaves the others
connected) — which watches the sites' telemetry (state, safe-hold reason) and can publish as a
rogue peer; and small log readers."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from teleopnet import transport
from teleopnet.process import free_tcp_port


class Hub:
    """A Zenoh peer of the test on ``tcp/127.0.0.1:<port>``; records telemetry of a session."""

    def __init__(self, session_name: str) -> None:
        self.session_name = session_name
        self.port = free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.zs = transport.open_session(transport.zenoh_config(listen=[self.endpoint]))
        self.lock = threading.Lock()
        self.telemetry: list[dict[str, Any]] = []
        self.ents: list[Any] = []

    def watch_telemetry(self) -> None:
        def cb(sample: Any) -> None:
            try:
                msg = json.loads(sample.payload.to_bytes())
            except ValueError:
                return
            with self.lock:
                self.telemetry.append(msg)

        self.ents.append(self.zs.declare_subscriber(
            transport.telemetry_key(self.session_name, "*"), cb))

    def telemetry_of(self, side: str, after_unix_s: float = 0.0) -> list[dict[str, Any]]:
        """``side``'s telemetry samples so far (since a wall time at the site)."""
        with self.lock:
            msgs = list(self.telemetry)
        return [m for m in msgs
                if m.get("side") == side and m.get("wall_unix_s", 0.0) >= after_unix_s]

    def wait_running(self, side: str, t_s: float, timeout_s: float = 30.0,
                     after_unix_s: float = 0.0) -> list[dict[str, Any]]:
        """``side``'s telemetry once its newest sample is ``running`` at ``t_s`` or later (or
        what came when ``timeout_s`` ran out: the caller asserts on it)."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            tel = self.telemetry_of(side, after_unix_s)
            if tel and tel[-1]["state"] == "running" and tel[-1]["t_s"] >= t_s:
                return tel
            time.sleep(0.05)
        return self.telemetry_of(side, after_unix_s)

    def states(self, side: str, after_unix_s: float = 0.0) -> list[tuple[float, str, str]]:
        """(wall time at the site, state, reason) of ``side``'s telemetry since a time."""
        with self.lock:
            msgs = list(self.telemetry)
        return [(m["wall_unix_s"], m["state"], m.get("state_reason", "")) for m in msgs
                if m.get("side") == side and m.get("wall_unix_s", 0.0) >= after_unix_s]

    def wait_state(self, side: str, state: str, after_unix_s: float, timeout_s: float
                   ) -> tuple[float, str] | None:
        """The first (wall time, reason) with ``state`` after ``after_unix_s``, or None."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for w, s, reason in self.states(side, after_unix_s):
                if s == state:
                    return w, reason
            time.sleep(0.02)
        return None

    def close(self) -> None:
        transport.close_quietly(*self.ents, self.zs)


def site_args(session: str, hub: Hub, *extra: str) -> list[str]:
    return ["--session", session, "--connect", hub.endpoint, *extra]


def load_log(path: Path) -> dict[str, Any]:
    with np.load(path) as f:
        d = {k: f[k] for k in f.files}
    d["meta"] = json.loads(str(d["meta"]))
    return d


def key_file(tmp: Path) -> str:
    p = tmp / "teleop.key"
    p.write_text("8d6f0c5b1e2a4f7a9c3b5d7e9f1a2b3c4d5e6f708192a3b4c5d6e7f8091a2b3c\n")
    p.chmod(0o600)
    return str(p)


def summary_of(proc: Any) -> dict[str, Any]:
    assert proc.summary is not None, f"{proc.name} printed no summary: {proc.stderr_tail()}"
    return dict(proc.summary)


def publisher(zs: zenoh.Session, key: str) -> zenoh.Publisher:
    return zs.declare_publisher(key, **transport.CONTROL_QOS)
