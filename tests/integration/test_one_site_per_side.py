"""One site per side per session (issue 22, item 2). A second ``teleop-local`` (or
``teleop-remote``) on a session that already has a live one is refused at start: exit status 3
and one line on stderr naming the other's host and start time, while the first one runs on and
exits 0 on SIGINT. Of two that both passed that check (they started at the same moment), the
newer start keeps the session (``transport.keeps_session``: the peer's decoder follows the
newest epoch); the other one stops, says so in one line and exits 3. The rule and the
``SideGuard`` monitor are also tested in-process with real Zenoh sessions."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from teleopnet import transport
from teleopnet.process import free_tcp_port
from teleopnet.transport import SideGuard, SiteConflict, SiteId, holder, keeps_session

from ._faults import Hub, site_args, summary_of

pytestmark = pytest.mark.integration

SIDES = ("local", "remote")
EXIT_SESSION_TAKEN = 3  # sites.runner.EXIT_SESSION_TAKEN
REFUSED_WITHIN_S = 30.0  # start-up (Pinocchio, Zenoh) of a loaded 2-core machine + the check


def _sid(start_ns: int, zid: str = "a" * 32, host: str = "h") -> SiteId:
    return SiteId(host, start_ns, 4242, zid)


# -- the rule ---------------------------------------------------------------------------------

def test_newer_start_keeps_the_session() -> None:
    old, new = _sid(1_000), _sid(2_000)
    assert keeps_session(new, old) and not keeps_session(old, new)
    assert holder([old, new]) == new and holder([new, old]) == new


def test_a_tie_goes_to_the_greater_zid() -> None:
    a, b = _sid(5, "0" * 31 + "1"), _sid(5, "0" * 31 + "2")
    assert keeps_session(b, a) and not keeps_session(a, b)
    assert holder([b, a]) == b
    assert not keeps_session(a, a)  # never both: exactly one of two keeps it


@pytest.mark.parametrize("host", ["vm", "robot-1.lab.example", "a/b*c$d?e#f", "@admin", "",
                                  "höst mit leer"])
def test_token_key_is_a_valid_key_expression_and_round_trips(host: str) -> None:
    me = SiteId(host, 1_766_000_000_123_456_789, 77, "c0ffee" * 4)
    key = transport.alive_key("s-1", "local", me)
    zenoh.KeyExpr(key)  # raises on a key a token cannot have
    assert key.startswith("teleop/s-1/local/alive/") and key.count("/") == 7
    assert SiteId.from_key(key) == me
    assert zenoh.KeyExpr(transport.alive_key("s-1", "*")).intersects(zenoh.KeyExpr(key))
    assert SiteId.from_key("teleop/s-1/local/alive") is None  # an older teleopnet's token


def test_start_time_is_utc_to_the_millisecond() -> None:
    assert _sid(1_766_318_951_005_999_999).started() == "2025-12-21T12:09:11.005Z"


# -- the monitor, in-process, over real Zenoh sessions ----------------------------------------

@pytest.fixture
def two_sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    a = transport.open_session(transport.zenoh_config(listen=[ep]))
    b = transport.open_session(transport.zenoh_config(connect=[ep]))
    try:
        yield a, b
    finally:
        transport.close_quietly(b, a)


def _until(cond: Any, timeout_s: float = 10.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.01)
    return bool(cond())


def test_guard_refuses_a_second_site_and_displaces_the_older_one(
        two_sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    za, zb = two_sessions
    name = f"guard-{time.time_ns()}"
    now = time.time_ns()
    a_id = SiteId.this_process(za, now - 10**9)
    b_id = SiteId.this_process(zb, now)  # started later
    ga = SideGuard(za, name, "local", a_id)
    ga.check_start()  # alone on the session
    ta = transport.Liveliness(za, name, "local", site=a_id)
    ga.arm()
    gb = SideGuard(zb, name, "local", b_id)
    try:
        with pytest.raises(SiteConflict) as e:
            gb.check_start()
        msg = str(e.value)
        assert "\n" not in msg and a_id.host in msg and a_id.started() in msg, msg
        assert ga.displaced_by is None
        # b started at the same moment and passed the check: its token displaces a (older)
        tb = transport.Liveliness(zb, name, "local", site=b_id)
        gb.arm()
        assert _until(lambda: ga.displaced_by is not None), "a never saw b"
        assert ga.displaced_by == b_id
        assert gb.displaced_by is None and b_id not in gb.others.values()
        assert a_id in gb.others.values()
        ta.close()  # a stops: b's view of its side empties, b stays
        assert _until(lambda: not gb.others)
        assert gb.displaced_by is None
        tb.close()
    finally:
        gb.close()
        ga.close()
        ta.close()


def test_peer_monitor_counts_gone_only_when_its_last_token_went(
        two_sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    za, zb = two_sessions
    name = f"mon-{time.time_ns()}"
    mon = transport.Liveliness(za, name, "local", watch="remote")
    r1 = transport.Liveliness(zb, name, "remote", site=_sid(1, "1" * 32))
    r2 = transport.Liveliness(zb, name, "remote", site=_sid(2, "2" * 32))
    try:
        assert _until(lambda: (mon.poll_gone(time.monotonic()), mon.puts)[1] >= 2)
        r1.close()  # e.g. a restarted peer's old token going after the new one came
        assert _until(lambda: (mon.poll_gone(time.monotonic()), mon.deletes)[1] >= 1)
        t = time.monotonic()
        assert not mon.poll_gone(t) and not mon.poll_gone(t + 1.0) and mon.peer_alive
        r2.close()
        assert _until(lambda: mon.poll_gone(time.monotonic()))
        assert mon.peer_alive is False
    finally:
        r1.close()
        r2.close()
        mon.close()


# -- the processes ------------------------------------------------------------------------------

@pytest.fixture
def hub(request: pytest.FixtureRequest) -> Iterator[Hub]:
    h = Hub(f"one-{request.node.callspec.id}-{time.time_ns()}")
    try:
        yield h
    finally:
        h.close()


def _token_of(hub: Hub, side: str) -> SiteId:
    """The site of the one live token of ``side`` on the hub's session."""
    key = transport.alive_key(hub.session_name, side)

    def query() -> list[SiteId]:
        keys = [str(r.ok.key_expr) for r in hub.zs.liveliness().get(key, timeout=2.0)
                if r.ok is not None]
        return [s for k in keys if (s := SiteId.from_key(k)) is not None]

    sites: list[SiteId] = []
    assert _until(lambda: bool(sites.extend(query()) or sites)), f"no {side} token"
    assert len(sites) == 1, sites
    return sites[0]


def _start(procs: Any, name: str, side: str, hub: Hub, wait: bool = True) -> Any:
    return procs.start(name, f"sites.{side}",
                       site_args(hub.session_name, hub, "--telemetry-hz", "0"), wait=wait)


def _stderr(p: Any) -> str:
    return Path(p.stderr_path).read_text(encoding="utf-8", errors="replace")


@pytest.mark.parametrize("side", SIDES)
def test_a_second_site_of_a_side_is_refused_at_start(side: str, procs: Any, hub: Hub) -> None:
    first = _start(procs, "first", side, hub)
    them = _token_of(hub, side)
    assert them.host == socket.gethostname() and them.pid == first.popen.pid
    second = _start(procs, "second", side, hub, wait=False)
    code = second.popen.wait(REFUSED_WITHIN_S)
    assert code == EXIT_SESSION_TAKEN, (code, second.stderr_tail())
    errors = [ln for ln in _stderr(second).splitlines() if ln.strip()]
    assert len(errors) == 1, errors
    line = errors[0]
    assert line.startswith(f"teleop-{side}: error: session {hub.session_name!r} already has a "
                           f"{side} site"), line
    assert f"host {them.host} (pid {them.pid})" in line and them.started() in line, line
    assert not any(x.startswith("READY") for x in second.lines)  # it never ran
    assert first.alive()
    codes = procs.stop()
    assert codes["first"] == 0, (codes, first.stderr_tail())
    assert summary_of(first)["fault"] is None


@pytest.mark.parametrize("side", SIDES)
def test_a_newer_site_of_the_side_displaces_a_running_one(side: str, procs: Any,
                                                          hub: Hub) -> None:
    """As if a second site had started at the same moment and passed the start check: its
    token (declared by the test's Zenoh peer) names a newer start. An older token first: that
    one must not displace the running site (the message names the newer one)."""
    first = _start(procs, "first", side, hub)
    me = _token_of(hub, side)
    older = SiteId("older-host", me.start_ns - 1, 1, "1" * 32)
    newer = SiteId("newer-host", time.time_ns(), 2, "2" * 32)
    toks = [hub.zs.liveliness().declare_token(transport.alive_key(hub.session_name, side, s))
            for s in (older, newer)]
    try:
        code = first.popen.wait(REFUSED_WITHIN_S)
    finally:
        transport.close_quietly(*toks)
    assert code == EXIT_SESSION_TAKEN, (code, first.stderr_tail())
    lines = [ln for ln in _stderr(first).splitlines() if "displaced" in ln]
    assert len(lines) == 1, _stderr(first)
    line = lines[0]
    assert line.startswith(f"teleop-{side}: error: displaced at t="), line
    assert newer.describe() in line and "older-host" not in line, line
    s = summary_of(first)
    assert s["displaced_by"] == newer.describe() and s["stop_signal"] is None
    assert "displaced" in s["fault"]
    procs.stop()
