"""The station's port (issue 22): a ``--port`` / ``--view-port`` that is asked for and in use is a
one-line error naming it and the fix; a free port is picked only when none was asked for (viser
by itself silently serves on the next one)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from teleopnet.errors import ConfigError
from teleopnet.station import live


@pytest.fixture
def taken() -> Iterator[int]:
    """A port something else listens on (127.0.0.1)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield int(s.getsockname()[1])


def test_an_asked_port_in_use_is_a_one_line_error(taken: int) -> None:
    with pytest.raises(ConfigError) as e:
        live.open_server("127.0.0.1", taken)
    msg = str(e.value)
    assert "\n" not in msg
    assert f"--port {taken}: port {taken} is in use on 127.0.0.1" in msg
    assert "choose another --port or omit --port for a free one" in msg


def test_no_port_asked_takes_the_next_free_one(taken: int,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(live, "DEFAULT_PORT", taken)  # the default port is the taken one
    server = live.open_server("127.0.0.1", None)
    try:
        assert server.get_port() not in (taken, 0)
    finally:
        live.stop_server(server)


def test_port_zero_is_any_free_port() -> None:
    server = live.open_server("127.0.0.1", 0)
    try:
        assert server.get_port() > 0
    finally:
        live.stop_server(server)


def test_viser_banner_is_not_printed(capsys: pytest.CaptureFixture[str]) -> None:
    """The URL is printed once, by the station when the page is ready (READY view ...): not in
    viser's own banner at start, nor its "Server stopped" at the end."""
    server = live.open_server("127.0.0.1", 0)
    live.stop_server(server)
    out = capsys.readouterr().out
    assert "http://" not in out and "viser" not in out, out


def test_demo_view_port_in_use_fails_before_anything_starts(taken: int,
                                                            tmp_path: Path) -> None:
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-m", "teleopnet.cli", "demo", "--view",
                          "--view-port", str(taken), "--duration", "1", "--no-dash",
                          "--session", f"vp{os.getpid()}"],
                         capture_output=True, text=True, timeout=120, env=env,
                         stdin=subprocess.DEVNULL)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert f"--view-port {taken}: port {taken} is in use" in lines[0]
    assert "omit --view-port for a free one" in lines[0]
    assert "remote listening" not in out.stdout  # no process was started
    assert not list(tmp_path.glob("teleop-demo-*"))
