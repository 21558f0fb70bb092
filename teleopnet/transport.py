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

Liveliness
----------
Each process declares the token ``teleop/<session>/<side>/alive/<host>/<start-ns>/<pid>/<zid>``
(:func:`alive_key`, :class:`SiteId`: the host name percent-encoded, the process's start on the
wall clock in ns since 1970 — a site's wire epoch —, its pid and its Zenoh session id); watchers
subscribe to ``teleop/<session>/<side or *>/alive/**``. A site allows one site of its side per
session (:class:`SideGuard`): it refuses to start where another one's token is live, and of two
that started at the same moment (both passed that check) the newer start keeps the session
(:func:`keeps_session`).

Operator messages (``teleopnet.operator.messages``) use ``teleop/<session>/operator/setpoint``
(operators → the local site) and ``teleop/<session>/operator/feedback`` (the local site →
operators), with :data:`OPERATOR_QOS`: express, ``Priority.INTERACTIVE_HIGH``, dropped rather
than queued, best effort.

An external arm (``teleopnet.plant``) uses ``teleop/<session>/<side>/plant/state`` (the plant →
its site) and ``teleop/<session>/<side>/plant/command`` (the site → its plant), with
:data:`CONTROL_QOS`.
"""

from __future__ import annotations

import json
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote

import zenoh

from teleopnet.errors import ConfigError, TeleopError

__all__ = [
    "CONTROL_QOS",
    "OPERATOR_QOS",
    "Liveliness",
    "NonceFollower",
    "NonceWatch",
    "SideGuard",
    "SiteConflict",
    "SiteId",
    "SiteLink",
    "TransportError",
    "alive_key",
    "check_endpoint",
    "check_session_name",
    "close_quietly",
    "feedback_key",
    "holder",
    "in_key",
    "keeps_session",
    "nonce_key",
    "open_session",
    "out_key",
    "peer_of",
    "plant_command_key",
    "plant_state_key",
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


def alive_key(session: str, side: str, site: SiteId | None = None) -> str:
    """The liveliness token of one process of ``side`` (local, remote or proxy) while it runs:
    ``teleop/<session>/<side>/alive/<host>/<start-ns>/<pid>/<zid>``; without ``site`` the key
    expression of every such token of ``side`` (which may be ``*``)."""
    base = f"teleop/{check_session_name(session)}/{side}/alive"
    return f"{base}/**" if site is None else f"{base}/{site.key_chunks()}"


def setpoint_key(session: str) -> str:
    """Where operators publish set-points for the local site (``teleopnet.operator``)."""
    return f"teleop/{check_session_name(session)}/operator/setpoint"


def feedback_key(session: str) -> str:
    """Where the local site publishes what the operator's hand feels."""
    return f"teleop/{check_session_name(session)}/operator/feedback"


def plant_state_key(session: str, side: str) -> str:
    """Where the plant of ``side``'s arm publishes the arm's state (``teleopnet.plant``)."""
    return f"teleop/{check_session_name(session)}/{side}/plant/state"


def plant_command_key(session: str, side: str) -> str:
    """Where ``side``'s site publishes its commands for its plant (``teleopnet.plant``)."""
    return f"teleop/{check_session_name(session)}/{side}/plant/command"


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


def _host_chunk(host: str) -> str:
    """``host`` as one key-expression chunk: every character but letters, digits and ``_.-~``
    percent-encoded (``/``, ``*``, ``$``, ``?``, ``#`` and a leading ``@`` cannot stand in a
    chunk); an empty name becomes ``%00``."""
    return quote(host, safe="") or "%00"


@dataclass(frozen=True)
class SiteId:
    """Who declares a liveliness token (:func:`alive_key`): ``host`` (``socket.gethostname()``),
    ``start_ns`` (the process's start on the wall clock, ns since 1970: for a site its wire
    epoch, ``wire.PROCESS_EPOCH``), ``pid`` and ``zid`` (its Zenoh session id: unique, the
    tie-break of :func:`keeps_session`)."""

    host: str
    start_ns: int
    pid: int
    zid: str

    @classmethod
    def this_process(cls, session: zenoh.Session, start_ns: int | None = None) -> SiteId:
        return cls(socket.gethostname(), time.time_ns() if start_ns is None else start_ns,
                   os.getpid(), str(session.info.zid()))

    @property
    def rank(self) -> tuple[int, str]:
        """The order of :func:`keeps_session`: the newer start first, then the greater id."""
        return (self.start_ns, self.zid)

    def key_chunks(self) -> str:
        return f"{_host_chunk(self.host)}/{self.start_ns}/{self.pid}/{self.zid}"

    @classmethod
    def from_key(cls, key: str) -> SiteId | None:
        """The site of a token key ``teleop/<session>/<side>/alive/<host>/<ns>/<pid>/<zid>``,
        or None when the key is not one (e.g. a token of an older teleopnet)."""
        parts = str(key).split("/")
        if len(parts) != 8 or parts[0] != "teleop" or parts[3] != "alive":
            return None
        host, ns, pid, zid = parts[4:]
        if not (ns.isdigit() and pid.isdigit() and zid):
            return None
        return cls("" if host == "%00" else unquote(host), int(ns), int(pid), zid)

    def started(self) -> str:
        """The start time, UTC to the millisecond (ISO 8601), e.g. 2025-01-31T12:34:56.789Z."""
        t = datetime.fromtimestamp(self.start_ns // 10**9, tz=UTC)
        return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{self.start_ns // 10**6 % 1000:03d}Z"

    def describe(self) -> str:
        return f"host {self.host} (pid {self.pid}), started {self.started()}"


def keeps_session(me: SiteId, other: SiteId) -> bool:
    """The run-time rule between two sites of one side on one session that both passed the
    start check (they started at the same moment, or could not see each other then): the newer
    start keeps the session, a tie goes to the greater Zenoh id. Newer, not older: the peer's
    ``wire.Decoder`` follows the newest epoch (and, signed, the peer signs over the newest run's
    nonce), so the newer site is the one the robot already listens to; the older one's packets
    are ``old_epoch`` there from then on. A token that lingers after its process died (a Zenoh
    lease) is older than any live site, so it never displaces one."""
    return me.rank > other.rank


def holder(sites: Iterable[SiteId]) -> SiteId:
    """Which of several sites of one side keeps the session (:func:`keeps_session`)."""
    return max(sites, key=lambda s: s.rank)


class SiteConflict(TeleopError):
    """Another site of this side is live on the session (see :class:`SideGuard`)."""


class SideGuard:
    """One site per side per session. Declared right after the Zenoh session opens and before
    any token of this process: a liveliness subscriber (with history) to the tokens of ``side``
    whose Zenoh callback keeps ``others`` (key → :class:`SiteId`, this process's token left out).

    At start (:meth:`check_start`) a site waits for the peer mesh to settle, queries the tokens
    of its side and refuses to run where one is live. Once its own token is declared,
    :meth:`arm` turns on the run-time rule: when another site of the side appears that
    :func:`keeps_session` over this one (both passed the check), the callback sets
    ``displaced_by`` once (latched); the loop only reads that attribute."""

    def __init__(self, session: zenoh.Session, name: str, side: str, me: SiteId) -> None:
        self.session = session
        self.name = name
        self.side = side
        self.me = me
        self.key = alive_key(name, side)
        self.own_key = alive_key(name, side, me)
        self.others: dict[str, SiteId] = {}
        self.displaced_by: SiteId | None = None  #: set (once) from the Zenoh callback
        self._armed = False
        self._lock = threading.Lock()
        try:
            self.sub: Any = session.liveliness().declare_subscriber(
                self.key, self._on_token, history=True)
        except zenoh.ZError as e:
            raise TransportError(f"cannot subscribe to the liveliness tokens {self.key}: "
                                 f"{_zerr(e)}") from None

    def _on_token(self, sample: Any) -> None:
        """(Zenoh thread) a token of this side appeared or went."""
        key = str(sample.key_expr)
        if key == self.own_key:
            return
        other = SiteId.from_key(key)
        if other is None or other.zid == self.me.zid:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.others[key] = other
                self._judge(other)
            else:
                self.others.pop(key, None)

    def _judge(self, other: SiteId) -> None:
        if self._armed and self.displaced_by is None and not keeps_session(self.me, other):
            self.displaced_by = other

    def wait_mesh(self, quiet_s: float = 0.25, max_s: float = 2.0,
                  stop: Callable[[], bool] | None = None) -> None:
        """Wait until the set of connected Zenoh peers stayed the same for ``quiet_s`` (at most
        ``max_s``). ``zenoh.open`` returns once the ``--connect`` endpoints are connected, but
        the peers behind them (where another site of this side runs) are reached through
        Zenoh's gossip some milliseconds later, and a peer does not forward another peer's
        tokens: a query sent at once would miss them."""
        info = self.session.info
        t0 = time.monotonic()
        seen = set(map(str, info.peers_zid()))
        changed = t0
        while True:
            now = time.monotonic()
            if now - changed >= quiet_s or now - t0 >= max_s or (stop is not None and stop()):
                return
            time.sleep(0.01)
            peers = set(map(str, info.peers_zid()))
            if peers != seen:
                seen, changed = peers, time.monotonic()

    def live_others(self, timeout_s: float = 1.0) -> list[SiteId]:
        """The other sites of this side now: a liveliness query plus the subscriber's view,
        oldest first."""
        found: dict[str, SiteId] = {}
        try:
            for reply in self.session.liveliness().get(self.key, timeout=timeout_s):
                ok = reply.ok
                if ok is None:
                    continue
                key = str(ok.key_expr)
                site = SiteId.from_key(key)
                if site is not None and key != self.own_key and site.zid != self.me.zid:
                    found[key] = site
        except zenoh.ZError as e:
            raise TransportError(f"cannot query the liveliness tokens {self.key}: {_zerr(e)}"
                                 ) from None
        with self._lock:
            found.update(self.others)
        return sorted(found.values(), key=lambda s: s.rank)

    def check_start(self, stop: Callable[[], bool] | None = None, *, quiet_s: float = 0.25,
                    max_s: float = 2.0) -> None:
        """Before this process declares its token: :class:`SiteConflict` if another site of
        this side is live on the session (after :meth:`wait_mesh`)."""
        self.wait_mesh(quiet_s, max_s, stop)
        if stop is not None and stop():
            return
        others = self.live_others()
        if others:
            o = others[-1]
            more = f" (and {len(others) - 1} more)" if len(others) > 1 else ""
            raise SiteConflict(
                f"session {self.name!r} already has a {self.side} site: {o.describe()}{more}; "
                f"stop that one first, or choose another --session")

    def arm(self) -> None:
        """This process's token is declared: apply the run-time rule from now on (also to the
        sites that appeared since :meth:`check_start`)."""
        with self._lock:
            self._armed = True
            for other in self.others.values():
                self._judge(other)

    def close(self) -> None:
        close_quietly(self.sub)
        self.sub = None


class NonceFollower:
    """The receiver nonce of a site's newest live run, from its nonce tokens
    (``nonce_key(session, side, epoch, nonce)``): ``nonce`` is that of the live token with the
    highest epoch (a killed run's token may linger until its lease ends); when none is live the
    last one is kept; :data:`~teleopnet.auth.NO_NONCE` before any. ``seen``: runs announced."""

    def __init__(self) -> None:
        from teleopnet.auth import NO_NONCE

        self.nonce: bytes = NO_NONCE
        self.seen = 0
        self._live: dict[int, bytes] = {}  # live tokens: epoch → nonce

    def on_sample(self, sample: Any) -> None:
        """(Zenoh thread) a nonce token appeared or went."""
        try:
            *_, ep_text, hex_text = str(sample.key_expr).split("/")
            ep, nonce = int(ep_text), bytes.fromhex(hex_text)
        except ValueError:
            return  # not one of ours
        if sample.kind == zenoh.SampleKind.PUT:
            if len(nonce) != len(self.nonce):
                return
            if ep not in self._live:
                self.seen += 1
            self._live[ep] = nonce
        else:
            self._live.pop(ep, None)
        if self._live:
            self.nonce = self._live[max(self._live)]


class NonceWatch:
    """An operator's view of the local site's receiver nonce, which it signs its set-points
    over (``teleopnet.operator.messages.encode_setpoint``): a liveliness subscriber (with
    history) to ``teleop/<session>/<side>/nonce/*/*``; ``nonce`` is read when a set-point is
    encoded. Close it with :meth:`close`."""

    def __init__(self, session: zenoh.Session, name: str, side: str = "local") -> None:
        self._follower = NonceFollower()
        try:
            self.sub: Any = session.liveliness().declare_subscriber(
                nonce_key(name, side), self._follower.on_sample, history=True)
        except zenoh.ZError as e:
            raise TransportError(f"cannot follow the {side} site's nonce tokens: {_zerr(e)}"
                                 ) from None

    @property
    def nonce(self) -> bytes:
        return self._follower.nonce

    def close(self) -> None:
        close_quietly(self.sub)
        self.sub = None


class Liveliness:
    """This process's liveliness token at ``alive_key(session, side, site)`` (``site``: by
    default this process, started now) and, with ``watch``, a subscriber (with history) to the
    peer's tokens. Zenoh drops a token when its session closes or its transport to us fails (a
    killed process: at once on loopback, else after the lease), so ``poll_gone(t)`` — cheap,
    non-blocking, called by the loop — tells when the peer process is gone: when none of the
    peer's tokens is left (a restarted peer's new token may come before the old one goes). A
    drop counts once the tokens stayed away for ``grace_s`` (Zenoh may withdraw and re-announce
    a token while the peers re-mesh, e.g. when one of them restarts).
    ``peer_alive``: True while a token is present, False after the last one went, None unknown.

    With ``nonce`` (signed packets, ``teleopnet.auth``) it also declares the token
    ``nonce_key(session, side, epoch, nonce)`` and, with ``watch``, follows the peer's: a Zenoh
    callback keeps ``peer_nonce`` (what our packets are signed over) at the nonce of the peer's
    newest live run (the highest epoch; a killed run's token may linger until its lease ends).
    The loop only reads the attribute."""

    def __init__(self, session: zenoh.Session, name: str, side: str, *,
                 watch: str | None = None, grace_s: float = 0.03,
                 nonce: bytes | None = None, epoch: int = 0, site: SiteId | None = None
                 ) -> None:
        from teleopnet.auth import NO_NONCE

        self.site = site if site is not None else SiteId.this_process(session)
        self.key = alive_key(name, side, self.site)
        self.peer_key = alive_key(name, watch) if watch else None
        self._present: set[str] = set()  # the peer's live token keys (drained by poll_gone)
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
        self._follower = NonceFollower()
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
        self._follower.on_sample(sample)
        self.peer_nonce = self._follower.nonce  # one attribute, read by the loop's send
        self.peer_nonces_seen = self._follower.seen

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
                self._present.add(str(s.key_expr))
                self.peer_alive = True
                self._gone_since = None
            else:
                self.deletes += 1
                self._present.discard(str(s.key_expr))
                if not self._present:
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
