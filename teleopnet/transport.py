"""Zenoh plumbing of the runtime: configuration, key expressions, control-channel QoS.

Sessions
--------
:func:`zenoh_config` builds a peer-mode configuration with multicast scouting off; peers find
each other through ``--listen``/``--connect`` endpoints (``tcp/HOST:PORT``, ``udp/HOST:PORT``,
``tls/...``, ``quic/...``; IPv6 hosts in brackets) and Zenoh's gossip, which meshes the peers
that know one common endpoint. Anything else (routers, client mode, TLS certificates,
authentication, ACL) goes in a JSON5 file (``--zenoh-config``): its values are kept and the flags
are applied on top (their endpoints are added to the file's; the mode and multicast scouting are
set only where the file leaves them unset: peer, off). Without a file, ``--listen`` replaces
Zenoh's default listener (``tcp/[::]:0``, an ephemeral port on every interface, which is what
lets the peers that connect to one endpoint mesh with each other).

Keys
----
``teleop/<session>/<side>/out`` is what a site publishes; ``teleop/<session>/<side>/in`` is what
it subscribes to. The proxy bridges ``local/out → remote/in`` and ``remote/out → local/in``.
With ``--direct`` (no proxy) a site subscribes to the peer's ``out`` instead. Sessions are
key-expression-safe names (letters, digits, ``_``, ``-``, ``.``; ≤ 64 characters), so several
teleoperation pairs share one Zenoh network.

QoS
---
Control data is published ``express`` (no batching), at ``Priority.REAL_TIME``, with
``CongestionControl.DROP`` and best-effort reliability: stale control data is dropped, never
queued behind newer data. A site receives through a ``handlers.RingChannel`` drained with
``try_recv`` at the start of each tick: no work runs in a Zenoh thread, and when the ring is full
the oldest samples go first.

Operator messages (``teleopnet.operator.messages``) use ``teleop/<session>/operator/setpoint``
(operators → the local site) and ``teleop/<session>/operator/feedback`` (the local site →
operators), with :data:`OPERATOR_QOS`: express, ``Priority.INTERACTIVE_HIGH``, dropped rather
than queued, best effort.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import zenoh

from teleopnet.errors import ConfigError, TeleopError

__all__ = [
    "CONTROL_QOS",
    "OPERATOR_QOS",
    "Liveliness",
    "SiteLink",
    "TransportError",
    "alive_key",
    "check_endpoint",
    "check_session_name",
    "close_quietly",
    "feedback_key",
    "in_key",
    "nonce_key",
    "open_session",
    "out_key",
    "peer_of",
    "setpoint_key",
    "telemetry_key",
    "zenoh_config",
]

SESSION_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_ENDPOINT_RE = re.compile(r"^(?P<proto>[a-z][a-z0-9-]*)/(?P<addr>[^?#]+)(?P<meta>[?#].*)?$")
_HOSTPORT_PROTOS = ("tcp", "udp", "tls", "quic", "ws")
_KNOWN_PROTOS = (*_HOSTPORT_PROTOS, "unixsock-stream", "unixpipe", "vsock", "serial")
_MODES = ("peer", "client", "router")

CONTROL_QOS: dict[str, Any] = {
    "express": True,
    "priority": zenoh.Priority.REAL_TIME,
    "congestion_control": zenoh.CongestionControl.DROP,
    "reliability": zenoh.Reliability.BEST_EFFORT,
}

#: operator set-points and feedback (``teleopnet.operator``): a late one is useless, so never
#: queued and never blocking either side; just below the control channel's priority
OPERATOR_QOS: dict[str, Any] = {
    "express": True,
    "priority": zenoh.Priority.INTERACTIVE_HIGH,
    "congestion_control": zenoh.CongestionControl.DROP,
    "reliability": zenoh.Reliability.BEST_EFFORT,
}


class TransportError(TeleopError, OSError):
    """A Zenoh session cannot be opened or an entity declared (address in use, bad TLS ...)."""


def _zerr(e: BaseException) -> str:
    """A Zenoh error on one short line, without the Rust source locations."""
    text = " ".join(str(e).split())
    text = re.sub(r" at /\S+\.rs:\d+\.?", "", text)
    return text if len(text) <= 240 else text[:237] + "..."


def check_session_name(name: str) -> str:
    if not isinstance(name, str) or not SESSION_RE.match(name):
        raise ConfigError(
            f"session name {name!r}: use 1 to 64 letters, digits, '_', '-' or '.' (it becomes "
            "part of the Zenoh key teleop/<session>/...)"
        )
    return name


def peer_of(side: str) -> str:
    return "remote" if side == "local" else "local"


def out_key(session: str, side: str) -> str:
    """What ``side`` publishes."""
    return f"teleop/{check_session_name(session)}/{side}/out"


def in_key(session: str, side: str) -> str:
    """What ``side`` subscribes to when a proxy sits in between."""
    return f"teleop/{check_session_name(session)}/{side}/in"


def telemetry_key(session: str, side: str) -> str:
    """Where ``side`` (local, remote or proxy) publishes its decimated telemetry."""
    return f"teleop/{check_session_name(session)}/{side}/telemetry"


def alive_key(session: str, side: str) -> str:
    """The liveliness token of ``side`` (local, remote or proxy) while it runs."""
    return f"teleop/{check_session_name(session)}/{side}/alive"


def setpoint_key(session: str) -> str:
    """Where operators publish set-points for the local site (``teleopnet.operator``)."""
    return f"teleop/{check_session_name(session)}/operator/setpoint"


def feedback_key(session: str) -> str:
    """Where the local site publishes what the operator's hand feels."""
    return f"teleop/{check_session_name(session)}/operator/feedback"


def nonce_key(session: str, side: str, epoch: int | None = None, nonce: bytes | None = None
              ) -> str:
    """The liveliness token announcing ``side``'s receiver nonce (``teleopnet.auth``):
    ``teleop/<session>/<side>/nonce/<epoch>/<hex>``; without ``epoch`` the key expression of
    all of them."""
    base = f"teleop/{check_session_name(session)}/{side}/nonce"
    if epoch is None or nonce is None:
        return f"{base}/*/*"
    return f"{base}/{epoch}/{nonce.hex()}"


def check_endpoint(endpoint: str, flag: str = "endpoint") -> str:
    """Validate ``proto/HOST:PORT`` (or another Zenoh locator) with a one-line error."""
    m = _ENDPOINT_RE.match(endpoint) if isinstance(endpoint, str) else None
    hint = "expected PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447 or tcp/[::1]:7447"
    if m is None:
        raise ConfigError(f"{flag} {endpoint!r}: {hint}")
    proto, addr = m["proto"], m["addr"]
    if proto not in _KNOWN_PROTOS:
        raise ConfigError(f"{flag} {endpoint!r}: unknown protocol {proto!r}; use one of "
                          f"{', '.join(_KNOWN_PROTOS)}")
    if proto in _HOSTPORT_PROTOS:
        host, sep, port = addr.rpartition(":")
        if not sep or not host or (host.startswith("[") != host.endswith("]")):
            raise ConfigError(f"{flag} {endpoint!r}: {hint}")
        if not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ConfigError(f"{flag} {endpoint!r}: port {port!r} must be an integer in "
                              "[0, 65535]")
    return endpoint


def _get(cfg: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(cfg.get_json(key))
    except zenoh.ZError:
        return None


def _insert(cfg: zenoh.Config, key: str, value: Any, what: str) -> None:
    try:
        cfg.insert_json5(key, json.dumps(value))
    except zenoh.ZError as e:
        raise ConfigError(f"{what}: {_zerr(e)}") from None


def zenoh_config(listen: list[str] | None = None, connect: list[str] | None = None,
                 config_file: str | None = None, mode: str | None = None) -> zenoh.Config:
    """A Zenoh configuration: peer mode and no multicast scouting unless ``config_file`` says
    otherwise (``mode`` forces a mode), plus the ``listen`` and ``connect`` endpoints."""
    listen = [check_endpoint(e, "--listen") for e in (listen or [])]
    connect = [check_endpoint(e, "--connect") for e in (connect or [])]
    if mode is not None and mode not in _MODES:
        raise ConfigError(f"zenoh mode {mode!r}: choose one of {', '.join(_MODES)}")
    if config_file is not None:
        p = Path(config_file)
        if not p.is_file():
            raise ConfigError(f"--zenoh-config {config_file!r}: no such file (a Zenoh JSON5 "
                              "configuration)")
        try:
            cfg = zenoh.Config.from_file(str(p))
        except zenoh.ZError as e:
            raise ConfigError(f"--zenoh-config {config_file!r}: {_zerr(e)}") from None
    else:
        cfg = zenoh.Config()
    if mode is not None or _get(cfg, "mode") is None:
        _insert(cfg, "mode", mode or "peer", "zenoh mode")
    if _get(cfg, "scouting/multicast/enabled") is None:
        _insert(cfg, "scouting/multicast/enabled", False, "scouting")
    if config_file is None:
        # CongestionControl.DROP waits up to wait_before_drop (default 1 ms) for room in a full
        # transmit queue, blocking the caller: a control loop must never block on the
        # network, so drop at once (measured, loaded 2-core VM: loop p99 jitter 237 → 181 µs,
        # wake→put p99 374 → 301 µs, medians of three 8-s runs under SCHED_FIFO)
        _insert(cfg, "transport/link/tx/queue/congestion_control/drop/wait_before_drop", 0,
                "congestion control")
    for key, eps, flag in (("listen/endpoints", listen, "--listen"),
                           ("connect/endpoints", connect, "--connect")):
        if not eps:
            continue
        have = _get(cfg, key) if config_file is not None else None
        if isinstance(have, dict):  # per-mode endpoints: add ours to every mode
            merged: Any = {m: list(v or []) + eps for m, v in have.items()}
        else:
            merged = list(have or []) + eps
        _insert(cfg, key, merged, flag)
    return cfg


def open_session(cfg: zenoh.Config) -> zenoh.Session:
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as e:
        raise TransportError(f"cannot open the Zenoh session: {_zerr(e)}") from None


def close_quietly(*objs: Any) -> None:
    """Undeclare publishers/subscribers and close sessions, in the order given, ignoring errors
    (a session left open can hang the interpreter at exit)."""
    for o in objs:
        if o is None:
            continue
        try:
            if isinstance(o, zenoh.Session):
                if not o.is_closed():
                    o.close()
            else:
                o.undeclare()
        except Exception:
            pass


class Liveliness:
    """This process's liveliness token at ``alive_key(session, side)`` and, with ``watch``, a
    subscriber (with history) to the peer's token. Zenoh drops a token when its session closes
    or its transport to us fails (a killed process: at once on loopback, else after the lease),
    so ``poll_gone(t)`` — cheap, non-blocking, called by the loop — tells when the peer process
    is gone. A drop counts once the token stayed away for ``grace_s`` (Zenoh may withdraw and
    re-announce a token while the peers re-mesh, e.g. when one of them restarts).
    ``peer_alive``: True while the token is present, False after it went, None unknown.

    With ``nonce`` (signed packets, ``teleopnet.auth``) it also declares the token
    ``nonce_key(session, side, epoch, nonce)`` and, with ``watch``, follows the peer's: a Zenoh
    callback keeps ``peer_nonce`` (what our packets are signed over) at the nonce of the peer's
    newest live run (the highest epoch; a killed run's token may linger until its lease ends).
    The loop only reads the attribute."""

    def __init__(self, session: zenoh.Session, name: str, side: str, *,
                 watch: str | None = None, grace_s: float = 0.03,
                 nonce: bytes | None = None, epoch: int = 0) -> None:
        from teleopnet.auth import NO_NONCE

        self.key = alive_key(name, side)
        self.peer_key = alive_key(name, watch) if watch else None
        self.grace_s = grace_s
        self.peer_alive: bool | None = None
        self.puts = 0
        self.deletes = 0
        self._gone_since: float | None = None
        self.token: Any = None
        self.sub: Any = None
        self.nonce_token: Any = None
        self.nonce_sub: Any = None
        self.peer_nonce: bytes = NO_NONCE  #: the peer's current receiver nonce (read by send)
        self.peer_nonces_seen = 0  #: nonce announcements of the peer (one per run)
        self._peer_nonces: dict[int, bytes] = {}  # live tokens: epoch → nonce
        try:
            self.token = session.liveliness().declare_token(self.key)
            if nonce is not None:
                self.nonce_token = session.liveliness().declare_token(
                    nonce_key(name, side, epoch, nonce))
                if watch:
                    self.nonce_sub = session.liveliness().declare_subscriber(
                        nonce_key(name, watch), self._on_nonce, history=True)
            if self.peer_key is not None:
                self.sub = session.liveliness().declare_subscriber(
                    self.peer_key, zenoh.handlers.RingChannel(16), history=True)
        except zenoh.ZError as e:
            self.close()
            raise TransportError(f"cannot declare the liveliness token {self.key}: {_zerr(e)}"
                                 ) from None

    def _on_nonce(self, sample: Any) -> None:
        """(Zenoh thread) a peer nonce token appeared or went."""
        try:
            *_, ep_text, hex_text = str(sample.key_expr).split("/")
            ep, nonce = int(ep_text), bytes.fromhex(hex_text)
        except ValueError:
            return  # not one of ours
        if sample.kind == zenoh.SampleKind.PUT:
            if len(nonce) != len(self.peer_nonce):
                return
            if ep not in self._peer_nonces:
                self.peer_nonces_seen += 1
            self._peer_nonces[ep] = nonce
        else:
            self._peer_nonces.pop(ep, None)
        if self._peer_nonces:  # the newest live run; when none is live, keep the last one
            self.peer_nonce = self._peer_nonces[max(self._peer_nonces)]

    def poll_gone(self, t_s: float) -> bool:
        """Drain the peer-token events (``t_s``: the caller's clock); True once, when the token
        has been away for ``grace_s``."""
        sub = self.sub
        if sub is None:
            return False
        s = sub.try_recv()
        while s is not None:
            if s.kind == zenoh.SampleKind.PUT:
                self.puts += 1
                self.peer_alive = True
                self._gone_since = None
            else:
                self.deletes += 1
                if self.peer_alive is not False:
                    self._gone_since = t_s
                self.peer_alive = False
            s = sub.try_recv()
        since = self._gone_since
        if since is not None and t_s - since >= self.grace_s:
            self._gone_since = None
            return True
        return False

    def close(self) -> None:
        close_quietly(self.nonce_sub, self.sub, self.nonce_token, self.token)
        self.sub = self.token = self.nonce_sub = self.nonce_token = None


class SiteLink:
    """One site's control channel: a publisher on its ``out`` key and a ring-buffered
    subscriber on its ``in`` key (or, ``direct``, on the peer's ``out``)."""

    def __init__(self, session: zenoh.Session, name: str, side: str, *, direct: bool = False,
                 ring_capacity: int = 64) -> None:
        self.session = session
        self.pub_key = out_key(name, side)
        self.sub_key = out_key(name, peer_of(side)) if direct else in_key(name, side)
        self.pub: zenoh.Publisher | None = None
        self.sub: Any = None
        try:
            self.pub = session.declare_publisher(self.pub_key, **CONTROL_QOS)
            self.sub = session.declare_subscriber(self.sub_key,
                                                  zenoh.handlers.RingChannel(ring_capacity))
        except zenoh.ZError as e:
            self.close()
            raise TransportError(f"cannot declare {self.pub_key} / {self.sub_key}: {_zerr(e)}"
                                 ) from None

    def close(self) -> None:
        close_quietly(self.sub, self.pub)
        self.sub = self.pub = None
